#!/usr/bin/env python
"""Convert first-session training checkpoints (SB3 ``model.zip`` + ``state.pkl``) to the pickle-free layout.

The first session's checkpoints stored SB3's zip (which embeds cloudpickled objects) and a ``state.pkl``.
:class:`selfevo_lite.experiments.Trainer` now reads only ``sac.pt`` (state_dicts, ``weights_only=True``),
``buffer.npz``, ``rng.npz`` and ``state.json``. This one-off converter unpickles YOUR OWN legacy files
(never run it on files from elsewhere: unpickling runs code), writes the new files beside them and renames
the legacy ones to ``*.legacy``. The replay buffer's ``buffer.npz`` is kept as it is.

    python scripts/migrate_legacy_ckpt.py /work/selfevo_ckpt/*/*/ckpt

Checks after converting: the rebuilt model's actor, critics and entropy coefficient equal the legacy ones.
"""

from __future__ import annotations

import pickle
import sys
from pathlib import Path

import torch

from selfevo_lite import training as E  # Trainer, TrainConfig, CKPT_FILES and _load_buffer live in training


def migrate(ckpt: Path) -> str:
    from stable_baselines3 import SAC

    legacy = ckpt / "state.pkl"
    if not legacy.exists():
        return "no legacy state.pkl (already converted?)"
    with open(legacy, "rb") as f:
        st = pickle.load(f)  # noqa: S301 - our own file, see the module docstring
    cfg = E.TrainConfig(**{k: (tuple(v) if k == "net_arch" else v) for k, v in st["cfg"].items()})
    tr = E.Trainer(cfg, st["seed"], run_dir=ckpt.parent / "migrate_tmp_run", ckpt_dir=ckpt, progress=False)
    env, tr.seeder, tr.stats = tr._make_train_env()
    old = SAC.load(ckpt / "model.zip", env=env, device="cpu", force_reset=False)
    E._load_buffer(old.replay_buffer, ckpt / "buffer.npz")
    tr.model = old
    tr.seeder.next_index = st["next_index"]
    tr.stats.rows, tr.stats.steps = list(st["stats_rows"]), st["stats_steps"]
    tr.curve, tr.segments = list(st["curve"]), list(st["segments"])
    old._last_obs = st["last_obs"]
    torch.set_rng_state(st["torch_rng"])
    import numpy as np
    import random

    np.random.set_state(st["np_rng"])
    random.setstate(st["py_rng"])
    old.action_space.np_random.bit_generator.state = st["space_rng"]
    # write the new layout into a temporary folder, then move the files in (keeping the legacy ones)
    new_dir = ckpt.with_name(ckpt.name + ".new")
    tr.ckpt_dir = new_dir
    tr._update_segment = lambda: None  # the segments are the legacy run's, unchanged
    tr.write_shipped = lambda: None  # shipped files are not touched by a conversion
    tr.save_checkpoint()
    for name in E.CKPT_FILES:
        (new_dir / name).replace(ckpt / name)
    new_dir.rmdir()
    # check: the model rebuilt from the new files equals the legacy model
    chk = E.Trainer(cfg, st["seed"], run_dir=ckpt.parent / "migrate_tmp_run", ckpt_dir=ckpt, progress=False)
    (ckpt / "state.pkl").replace(ckpt / "state.pkl.legacy")
    (ckpt / "model.zip").replace(ckpt / "model.zip.legacy")
    chk.load_checkpoint()
    a = torch.cat([p.detach().flatten() for p in old.policy.parameters()])
    b = torch.cat([p.detach().flatten() for p in chk.model.policy.parameters()])
    if not torch.equal(a, b) or not torch.equal(old.log_ent_coef.detach(), chk.model.log_ent_coef.detach()):
        raise SystemExit(f"{ckpt}: the rebuilt model differs from the legacy one")
    return f"converted at {st['num_timesteps']} decisions"


def main(argv: list[str]) -> int:
    if not argv:
        print(__doc__)
        return 2
    for d in argv:
        print(f"{d}: {migrate(Path(d))}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
