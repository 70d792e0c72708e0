"""Chapter 6's mechanism figure before and after the safety layer, on hand-built evaluations."""

from __future__ import annotations

import json

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import pytest

from selfevo_lite.figures import plots_ch6
from selfevo_lite.study.claims import SAFETY_LAYER_FILES


def _ev(method, hits_fast, n_fast=4, n_slow=3):
    """One episode with ``n_slow`` close step-outs at 6 m/s (never hit) and ``n_fast`` at 15 m/s, ``hits_fast`` hit."""
    so = [{"speed_mps": 6.0, "gap_m": 20.0, "close": True, "hit": False}] * n_slow + [
        {"speed_mps": 15.0, "gap_m": 20.0, "close": True, "hit": i < hits_fast} for i in range(n_fast)]
    return {"method": method, "episode_records": [{"seed": 1000, "train_seed": 0, "step_outs": so}]}


def test_labels_name_a_method_and_its_phase():
    assert plots_ch6.split_label("proposed_after") == ("proposed", "after")
    assert plots_ch6.split_label("rl_rho_before") == ("rl_rho", "before")
    assert plots_ch6.split_label("bc_rho") == ("bc_rho", None)


def test_before_and_after_are_read_in_pairs_and_a_missing_file_is_named(tmp_path):
    for m in plots_ch6.LAYERED:
        for rel, hits in ((f"traced/eval_{m}.json", 2), (SAFETY_LAYER_FILES[m], 0)):
            (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
            (tmp_path / rel).write_text(json.dumps(_ev(m, hits)))
    got = plots_ch6.load_before_after(tmp_path)
    assert list(got) == [f"{m}_{ph}" for m in plots_ch6.LAYERED for ph in ("before", "after")]
    fig = plots_ch6.fig_step_outs(got)
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert "Proposed, with the safety layer (0/7)" in legend and "Proposed, constant-velocity pedestrians (2/7)" in legend
    plt.close(fig)
    (tmp_path / SAFETY_LAYER_FILES["rl_rho"]).unlink()
    with pytest.raises(FileNotFoundError, match="rl_rho_200k_reachable"):
        plots_ch6.load_before_after(tmp_path)
