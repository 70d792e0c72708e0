"""Chapter-2 graders: pass on the reference solutions, fail with a helpful message on wrong ones."""

import math

import numpy as np
import torch

from selfevo_lite.exercises.grader import check
from _solutions import failure_messages as _msgs, load_solutions  # noqa: E402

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


def test_label_slicing_fixed_record_period_fails_with_a_hint():
    def fixed_dt(t, v, y, ep, h):  # right but for a hard-coded 0.1 s record period
        k = int(round(h / 0.1))
        idx = np.array([i for i in range(len(t)) if i + k < len(t) and ep[i + k] == ep[i]], dtype=np.int64)
        return idx, np.stack([v[idx + k], y[idx + k]], 1)

    v = check("ch02.label_slicing", fixed_dt, verbose=False)
    assert _failures(v) == [("records 0.05 s apart: Δt from the time stamps", _failures(v)[0][1])]
    assert "not a fixed 0.1 s" in _msgs(v)


def test_package_answers_are_refused():
    from selfevo_lite.bc import basic_model, demos
    from selfevo_lite.exercises.ch02 import early_stopping_reference

    real_mha, real_sdpa = torch.nn.MultiheadAttention, torch.nn.functional.scaled_dot_product_attention
    def label_shortcut(t, v, y, ep, h):
        return demos.make_labels(t, v, y, ep, h)

    v = check("ch02.label_slicing", label_shortcut, verbose=False)
    assert v.score == 0 and "selfevo_lite.bc.demos.make_labels" in _msgs(v)

    def torch_sdpa(q, k, v):
        return torch.nn.functional.scaled_dot_product_attention(q, k, v)

    def torch_mha(q, k, v):
        mha = torch.nn.MultiheadAttention(q.shape[-1], 1, batch_first=True)
        return mha(q, k, v)[0]

    def package_sdpa(q, k, v):
        return basic_model.scaled_dot_product_attention(q, k, v)[0]

    for shortcut in (torch_sdpa, torch.nn.functional.scaled_dot_product_attention, torch_mha, package_sdpa):
        v = check("ch02.attention", shortcut, verbose=False)
        assert v.score == 0 and "implement this yourself" in _msgs(v), v.report()
    assert "torch.nn.functional.scaled_dot_product_attention" in _msgs(check("ch02.attention", torch_sdpa,
                                                                           verbose=False))
    v = check("ch02.early_stopping", early_stopping_reference, verbose=False)
    assert v.score == 0 and "implement this yourself" in _msgs(v)
    assert torch.nn.MultiheadAttention is real_mha and torch.nn.functional.scaled_dot_product_attention is real_sdpa
    assert check("ch02.attention", sol.attention, verbose=False).passed  # the grader still works after
