"""The config as the CLI (selfevo_lite.train.config_options): every TrainConfig and RHOConfig field is an option of
``train`` with its own documentation as help, read as YAML, laid over --set."""

from __future__ import annotations

import argparse
import dataclasses
from dataclasses import dataclass

import pytest

from selfevo_lite.cli import main
from selfevo_lite.rho import RHOConfig
from selfevo_lite.train import training_cli
from selfevo_lite.train.config_options import add_field_options, field_docs, field_values
from selfevo_lite.train_config import TrainConfig


@dataclass(frozen=True)
class Example:
    """An example config.

    | field | default | unit | meaning |
    |---|---|---|---|
    | speed_mps | 1.0 | m/s | how fast |
    | bound_rad | 0.5 | rad | |φ| bound |
    """

    speed_mps: float = 1.0
    bound_rad: float = 0.5
    widths: tuple = (64, 64)
    """Hidden widths, units."""


def test_every_field_of_the_training_and_rho_configs_is_documented():
    for cls in (TrainConfig, RHOConfig):
        docs = field_docs(cls)
        missing = [f.name for f in dataclasses.fields(cls) if not docs.get(f.name)]
        assert not missing, f"{cls.__name__}: fields without documentation: {missing}"


def test_field_docs_read_the_docstring_under_a_field_and_the_table_with_its_unit():
    docs = field_docs(Example)
    assert docs == {"widths": "Hidden widths, units.", "speed_mps": "how fast [m/s]", "bound_rad": "|φ| bound [rad]"}


def test_options_are_read_as_yaml_and_only_given_ones_count():
    p = argparse.ArgumentParser()
    dests = add_field_options(p, Example, dest_prefix="ex.")
    assert field_values(p.parse_args([]), dests) == {}
    got = field_values(p.parse_args(["--speed-mps", "2.5", "--widths", "[32, 32]"]), dests)
    assert got == {"speed_mps": 2.5, "widths": [32, 32]}
    dotted = add_field_options(argparse.ArgumentParser(), Example, prefix="--ex.", dest_prefix="d.")
    assert set(dotted) == {"d.speed_mps", "d.bound_rad", "d.widths"}


def _capture(monkeypatch) -> list:
    seen = []
    monkeypatch.setattr(training_cli, "train", lambda *a, overrides=None, **kw: seen.append(overrides) or
                        {"timing": {"decisions": 0, "wall_s": 0, "decisions_per_s": 0}, "num_timesteps": 0, "episodes": 0})
    return seen


def test_train_takes_each_field_as_an_option_over_set(monkeypatch):
    seen = _capture(monkeypatch)
    assert main(["train", "--method", "proposed", "--no-progress", "--set", "batch_size=64", "rho={static_detour: true}",
                 "--learning-rate", "1e-4", "--batch-size", "128", "--rho.static_detour", "false",
                 "--rho.pedestrian_speed_max_mps", "2.5"]) == 0
    assert seen == [{"batch_size": 128, "learning_rate": 1e-4,
                     "rho": {"static_detour": False, "pedestrian_speed_max_mps": 2.5}}]


@pytest.mark.parametrize("argv,message", [
    (["--method", "rl", "--rho.static_detour", "false"], "has no RHO"),
    (["--method", "proposed", "--rho.horizon_steps", "-1"], "horizon_steps"),
    (["--method", "rl", "--learning-rate", "-3"], "learning_rate"),
    (["--method", "rl", "--learning-rate", "[1"], "not valid YAML"),
    (["--method", "rl", "--rho.nonsense", "1"], "unrecognized arguments"),
])
def test_a_bad_field_value_is_one_error_line_before_training(argv, message, monkeypatch, capsys):
    seen = _capture(monkeypatch)
    assert main(["train", *argv, "--no-progress"]) == 2
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1 and err[0].startswith("error: ") and message in err[0], err
    assert seen == []


def test_train_help_lists_the_fields_with_their_docs(capsys):
    with pytest.raises(SystemExit):
        main(["train", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert "--learning-rate VALUE Adam step size of actor, critics and entropy coefficient. (default: 0.0003)" in out
    assert "--rho.pedestrian_speed_max_mps VALUE" in out and "--rho.horizon_steps" in out
    assert "--total-steps" not in out and "--rho.VALUE" not in out  # --steps says it; no option for a block
