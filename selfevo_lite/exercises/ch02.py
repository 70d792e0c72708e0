"""Chapter 2 exercises: label slicing, scaled dot-product attention, early stopping (overfitting).

| exercise | the student writes | checked against |
|---|---|---|
| ``ch02.label_slicing`` | ``slice_labels(t_s, speed_mps, y_m, episode, horizon_s) -> (index, labels)`` | :func:`selfevo_lite.bc.demos.make_labels` on hand-made trajectories |
| ``ch02.attention`` | ``attention(q, k, v) -> Θ`` (torch tensors, softmax(QKᵀ/√d_k)V) | ``torch.nn.functional.scaled_dot_product_attention`` |
| ``ch02.early_stopping`` | ``early_stopping(val_losses, patience) -> (best, stop)`` | hand-made validation curves |
"""

from __future__ import annotations

import numpy as np

from selfevo_lite.exercises.grader import Case, GradeError, answer, case_rng, exercise, expect_close, expect_equal


# ------------------------------------------------------------------------------------ label slicing
def _traj(lengths, dt=0.1, seed=0):
    """Hand-made trajectories: episodes of given lengths, speed and y changing every record."""
    rng = case_rng(seed)
    t, v, y, ep = [], [], [], []
    for e, n in enumerate(lengths):
        t.append(np.arange(n) * dt)
        v.append(10.0 + e + np.cumsum(rng.normal(0, 0.1, n)))
        y.append(4.0 * e + np.arange(n) * 0.01)
        ep.append(np.full(n, e))
    return [np.concatenate(a) for a in (t, v, y, ep)]


def _check_slicing(student, lengths, horizon_s, what, dt=0.1):
    from selfevo_lite.bc.demos import make_labels

    t, v, y, ep = _traj(lengths, dt)
    out = student(t, v, y, ep, horizon_s)
    if not (isinstance(out, tuple) and len(out) == 2):
        raise GradeError(f"{what}: return a tuple (index, labels), got {type(out).__name__}")
    idx, lab = np.asarray(out[0]), np.asarray(out[1])
    want_idx, want_lab = make_labels(t, v, y, ep, horizon_s)
    if dt != 0.1 and (idx.shape != want_idx.shape or not np.array_equal(idx, want_idx)):
        fixed_idx, _ = make_labels(t * (0.1 / dt), v, y, ep, horizon_s)
        if idx.shape == fixed_idx.shape and np.array_equal(idx, fixed_idx):
            raise GradeError(f"{what}: these records are {dt:g} s apart: take Δt from the time stamps t_s "
                             "(T_c in records = T_c / Δt), not a fixed 0.1 s")
    if idx.shape != want_idx.shape:
        raise GradeError(f"{what}: expected {want_idx.size} labelled records (records whose window "
                         f"[t, t+T_c] runs past their episode's end are dropped), got {idx.size}")
    expect_equal(idx.astype(np.int64).tolist(), want_idx.tolist(), f"{what}: indices of the labelled records")
    expect_close(lab, want_lab, f"{what}: labels [v_f, d_f] (speed and y T_c later)", atol=1e-5)


@exercise("ch02.label_slicing", doc="slice trajectories over T_c into labels [v_f, d_f]",
          objective="build behaviour-cloning labels from logged trajectories without crossing episode "
                    "boundaries, with the record period taken from the time stamps",
          difficulty=2, minutes=20,
          forbidden=("selfevo_lite.bc.demos:make_labels", "selfevo_lite.bc.demos:labels_for"))
def _label_cases():
    def single(f):
        # one episode of 5 records, T_c = 0.2 s = 2 steps: labels are records 2, 3, 4
        t = np.array([0.0, 0.1, 0.2, 0.3, 0.4])
        v = np.array([10.0, 11.0, 12.0, 13.0, 14.0])
        y = np.array([0.0, 0.5, 1.0, 1.5, 2.0])
        out = f(t, v, y, np.zeros(5, int), 0.2)
        if not (isinstance(out, tuple) and len(out) == 2):
            raise GradeError(f"return a tuple (index, labels), got {type(out).__name__}")
        expect_equal(np.asarray(out[0]).tolist(), [0, 1, 2], "indices of the labelled records (0.2 s, 5 records)")
        expect_close(out[1], [[12.0, 1.0], [13.0, 1.5], [14.0, 2.0]], "labels of a 5-record episode with T_c = 0.2 s")

    return [
        Case("one short episode, T_c = 2 steps", single),
        Case("T_c = 2 s on a 60-record episode", lambda f: _check_slicing(f, [60], 2.0, "T_c = 2 s")),
        Case("episode boundaries are never crossed",
             lambda f: _check_slicing(f, [30, 25, 40], 2.0, "three episodes")),
        Case("an episode shorter than T_c yields no labels",
             lambda f: _check_slicing(f, [30, 12, 40], 2.0, "a 1.2 s episode in the middle")),
        Case("horizon other than 2 s", lambda f: _check_slicing(f, [50, 50], 0.5, "T_c = 0.5 s")),
        Case("records 0.05 s apart: Δt from the time stamps",
             lambda f: _check_slicing(f, [45, 30], 1.0, "Δt = 0.05 s, T_c = 1 s", dt=0.05)),
    ]


# ----------------------------------------------------------------------------------------- attention
def _check_attention(student, shape_q, shape_k, d_v, seed, what, scale=1.0):
    import torch
    from torch.nn.functional import scaled_dot_product_attention

    g = torch.Generator().manual_seed(seed)
    q = torch.randn(*shape_q, generator=g) * scale
    k = torch.randn(*shape_k, generator=g) * scale
    v = torch.randn(*shape_k[:-1], d_v, generator=g)
    got = student(q, k, v)
    if isinstance(got, tuple):  # allow (Θ, weights)
        got = got[0]
    if not isinstance(got, torch.Tensor):
        raise GradeError(f"{what}: return a torch.Tensor Θ, got {type(got).__name__}")
    want = scaled_dot_product_attention(q, k, v)
    if tuple(got.shape) != tuple(want.shape):
        raise GradeError(f"{what}: expected Θ of shape {tuple(want.shape)}, got {tuple(got.shape)}")
    g = got.detach().double()
    if not torch.isfinite(g).all():
        raise GradeError(f"{what}: Θ has non-finite values (inf/nan): does your softmax overflow?")
    err = (g - want.double()).abs()
    if not torch.allclose(g, want.double(), atol=1e-5, rtol=1e-4):
        i = np.unravel_index(int(err.argmax()), tuple(err.shape))
        raise GradeError(f"{what}: Θ" + answer(" = softmax(QKᵀ/√d_k)V") + " differs from torch's scaled_dot_product_attention"
                         + answer(f" by up to {float(err.max()):.3g} (at index {tuple(int(x) for x in i)}: expected "
                                  f"{float(want[i]):.4f}, got {float(got[i]):.4f})")
                         + "; check the scaling and the softmax axis")


@exercise("ch02.attention", doc="scaled dot-product attention, compared with torch's",
          objective="write scaled dot-product attention from its equation: the √d_k scaling, the softmax "
                    "axis, batched shapes and numerical stability",
          difficulty=2, minutes=15,
          forbidden=("torch.nn.functional:scaled_dot_product_attention",
                     "torch.nn.functional:multi_head_attention_forward", "torch.nn:MultiheadAttention",
                     "selfevo_lite.bc.basic_model:scaled_dot_product_attention",
                     "selfevo_lite.bc.basic_model:MultiHeadSelfAttention"))
def _attention_cases():
    return [
        Case("one head, 3 tokens", lambda f: _check_attention(f, (3, 4), (3, 4), 4, 0, "(3, 4) inputs")),
        Case("batch × heads × 28 tokens (the basic model's shape)",
             lambda f: _check_attention(f, (2, 4, 28, 16), (2, 4, 28, 16), 16, 1, "(2, 4, 28, 16) inputs")),
        Case("scaling by √d_k matters (d_k = 64)",
             lambda f: _check_attention(f, (1, 5, 64), (1, 5, 64), 8, 2, "d_k = 64", scale=1.0)),
        Case("fewer queries than keys", lambda f: _check_attention(f, (2, 1, 8), (2, 6, 8), 3, 3, "1 query, 6 keys")),
        Case("numerically stable for large scores",
             lambda f: _check_attention(f, (2, 7, 8), (2, 7, 8), 5, 4, "scores ~ ±1000", scale=30.0)),
    ]


# ------------------------------------------------------------------------------------- early stopping
def early_stopping_reference(val_losses, patience: int) -> tuple[int, int]:
    """(best, stop): index of the lowest validation loss seen before stopping, and the index of the pass
    at which training stops = the first pass that makes ``patience`` passes in a row without a strict
    improvement on the best so far (or the last index if that never happens)."""
    best, best_i, bad = float("inf"), -1, 0
    for i, v in enumerate(val_losses):
        if v < best:
            best, best_i, bad = v, i, 0
        else:
            bad += 1
            if bad >= patience:
                return best_i, i
    return best_i, len(val_losses) - 1


def _check_es(student, losses, patience, what):
    got = student(list(losses), patience)
    if not (isinstance(got, tuple) and len(got) == 2):
        raise GradeError(f"{what}: return a tuple (best, stop), got {got!r}")
    want = early_stopping_reference(losses, patience)
    got = (int(got[0]), int(got[1]))
    if got != want:
        raise GradeError(f"{what}: with patience {patience} on val losses {np.round(losses, 3).tolist()} expected "
                         f"(best, stop) = {want}, got {got}")


@exercise("ch02.early_stopping", doc="early stopping on a validation curve (the overfitting exercise)",
          objective="recognise overfitting on a validation curve and state early stopping's rule exactly "
                    "(strict improvement, patience, which weights to keep)",
          difficulty=1, minutes=10,
          forbidden=("selfevo_lite.exercises.ch02:early_stopping_reference",))
def _es_cases():
    u = [1.0, 0.6, 0.4, 0.35, 0.37, 0.41, 0.48, 0.55, 0.63, 0.7]  # the few-demonstrations U shape
    return [
        Case("a U-shaped curve (overfitting)", lambda f: _check_es(f, u, 3, "U curve")),
        Case("still improving: never stops early", lambda f: _check_es(f, [1, 0.9, 0.8, 0.7, 0.6], 2, "monotone")),
        Case("a plateau is not an improvement", lambda f: _check_es(f, [1.0, 0.5, 0.5, 0.5, 0.4], 3, "plateau")),
        Case("a late recovery within patience", lambda f: _check_es(f, [1.0, 0.5, 0.6, 0.7, 0.45, 0.6, 0.7, 0.8], 3,
                                                                    "late recovery")),
        Case("patience 1", lambda f: _check_es(f, [0.9, 0.8, 0.85, 0.7], 1, "patience 1")),
    ]
