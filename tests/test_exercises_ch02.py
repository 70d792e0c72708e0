"""Chapter-2 graders: pass on the reference solutions, fail with a helpful message on wrong ones."""

import math

import numpy as np
import torch

from selfevo_lite.exercises.grader import check
from _solutions import load_solutions  # noqa: E402

sol = load_solutions("ch02")


def _failures(v):
    return [(n, m) for n, ok, m in v.results if not ok]


def test_reference_solutions_pass():
    for name, fn in [("ch02.label_slicing", sol.slice_labels), ("ch02.attention", sol.attention),
                     ("ch02.early_stopping", sol.early_stopping)]:
        v = check(name, fn, verbose=False)
        assert v.passed, v.report()


def test_label_slicing_crossing_episodes_fails():
    def wrong(t, v, y, ep, h):  # ignores episode boundaries
        k = int(round(h / 0.1))
        idx = np.arange(len(t) - k)
        return idx, np.stack([v[idx + k], y[idx + k]], 1)

    v = check("ch02.label_slicing", wrong, verbose=False)
    assert not v.passed
    msgs = " ".join(m for _, m in _failures(v))
    assert "labelled records" in msgs


def test_label_slicing_template_fails_cleanly():
    def template(t, v, y, ep, h):
        raise NotImplementedError("slice the trajectory")

    v = check("ch02.label_slicing", template, verbose=False)
    assert v.score == 0 and "NotImplementedError" in v.report()


def test_attention_without_scaling_fails():
    def unscaled(q, k, v):
        return torch.softmax(q @ k.transpose(-2, -1), -1) @ v

    v = check("ch02.attention", unscaled, verbose=False)
    assert not v.passed
    assert "softmax(QKᵀ/√d_k)V" in v.report()


def test_attention_wrong_softmax_axis_fails():
    def wrong_axis(q, k, v):
        return torch.softmax(q @ k.transpose(-2, -1) / math.sqrt(q.shape[-1]), -2) @ v

    assert not check("ch02.attention", wrong_axis, verbose=False).passed


def test_early_stopping_off_by_one_fails():
    def wrong(losses, patience):  # returns the last pass, not the best one
        best, bad = float("inf"), 0
        for i, x in enumerate(losses):
            if x < best:
                best, bad = x, 0
            else:
                bad += 1
                if bad >= patience:
                    return i, i
        return len(losses) - 1, len(losses) - 1

    v = check("ch02.early_stopping", wrong, verbose=False)
    assert not v.passed and "expected (best, stop)" in v.report()
