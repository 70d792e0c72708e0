"""Where the shipped data lives and quick mode (selfevo_lite.paths)."""

from pathlib import Path

import pytest

from selfevo_lite import paths

ROOT = Path(__file__).resolve().parent.parent


def test_quick_mode(monkeypatch):
    monkeypatch.setenv("SELFEVO_QUICK", "1")
    assert paths.quick() and paths.scale(1000, 10) == 10
    monkeypatch.setenv("SELFEVO_QUICK", "0")
    assert not paths.quick() and paths.scale(1000, 10) == 1000
    with pytest.raises(ValueError):
        paths.scale(-1, 1)


def test_paths_point_into_repo():
    assert paths.DATA == (ROOT / "data").resolve()
    assert paths.MANIFEST.parent == paths.DATA
