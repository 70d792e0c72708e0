"""The config helpers (selfevo_lite.config): dataclasses from dicts, output path types."""

import argparse
import dataclasses

import pytest

from selfevo_lite import config


@dataclasses.dataclass
class _Cfg:
    a: float = 1.0

    def __post_init__(self):
        config.check(config.finite(self.a) and self.a > 0, "_Cfg", "a", self.a, "a positive number")


def test_config_from_dict_rejects_unknown_and_bad():
    assert config.from_dict(_Cfg, {"a": 2.0}).a == 2.0
    with pytest.raises(ValueError, match="unknown config key"):
        config.from_dict(_Cfg, {"b": 1})
    with pytest.raises(ValueError, match=r"_Cfg.a = -1.*positive"):
        config.from_dict(_Cfg, {"a": -1})


def test_output_path_types_check_the_folder_and_leave_nothing_behind(tmp_path):
    out = config.output_file(str(tmp_path / "new" / "deeper" / "x.json"))
    assert out == tmp_path / "new" / "deeper" / "x.json" and list(tmp_path.iterdir()) == []  # made, written, removed
    with pytest.raises(argparse.ArgumentTypeError, match="is a folder"):
        config.output_file(str(tmp_path))
    assert config.output_folder(str(tmp_path / "figs")) == tmp_path / "figs" and list(tmp_path.iterdir()) == []
    (tmp_path / "kept").mkdir()
    config.output_folder(str(tmp_path / "kept"))
    assert (tmp_path / "kept").is_dir() and list((tmp_path / "kept").iterdir()) == []  # a folder that was there stays
    (tmp_path / "file").write_text("x")
    with pytest.raises(argparse.ArgumentTypeError, match="cannot write into this folder"):
        config.output_folder(str(tmp_path / "file" / "below"))
