"""Reference solutions of the chapter-2 exercises (instructors; the notebook's templates are incomplete).

    from selfevo_lite.exercises.grader import check
    from chapters.solutions.ch02_solutions import slice_labels, attention, early_stopping
    check("ch02.label_slicing", slice_labels); check("ch02.attention", attention)
    check("ch02.early_stopping", early_stopping)
"""

from __future__ import annotations

import math

import numpy as np
import torch


def slice_labels(t_s, speed_mps, y_m, episode, horizon_s):
    """Label of record i = [speed, y] of the record T_c later in the same episode; drop the rest.

    Returns (index (M,) int, labels (M, 2) [v_f m/s, d_f m]).
    """
    t = np.asarray(t_s, float)
    v = np.asarray(speed_mps, float)
    y = np.asarray(y_m, float)
    ep = np.asarray(episode)
    dt = np.median(np.diff(t)[np.diff(ep) == 0])
    k = int(round(horizon_s / dt))  # T_c in records
    idx, lab = [], []
    for i in range(len(t)):
        j = i + k
        if j < len(t) and ep[j] == ep[i]:  # window stays inside episode ep[i]
            idx.append(i)
            lab.append([v[j], y[j]])
    return np.array(idx, dtype=np.int64), np.array(lab, dtype=np.float32).reshape(-1, 2)


def attention(q: torch.Tensor, k: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Θ = softmax(Q Kᵀ / √d_k) V (paper Eq. QKA); softmax subtracts the row max internally."""
    scores = q @ k.transpose(-2, -1) / math.sqrt(q.shape[-1])
    return torch.softmax(scores, dim=-1) @ v


def early_stopping(val_losses, patience):
    """(best, stop) indices: stop at the first pass completing `patience` passes without a strict improvement."""
    best, best_i, bad = float("inf"), -1, 0
    for i, loss in enumerate(val_losses):
        if loss < best:
            best, best_i, bad = loss, i, 0
        else:
            bad += 1
            if bad >= patience:
                return best_i, i
    return best_i, len(val_losses) - 1
