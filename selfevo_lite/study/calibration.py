"""Chapter 1's scenario variants measured: how often the rule driver, and a cautious one, collide in each.

The ``calibrated`` variant (:data:`selfevo_lite.sim.env_config.ENV_VARIANTS`) is meant to be as hard as the paper's
scenario for a driver who goes too fast — the paper's rule baseline collides in 3.3 % of its episodes
(Table I) — and fair: a driver who keeps to the cautious speed ``pedestrian_cautious_speed_mps`` never
has to collide. ``python -m selfevo_lite calibrate-env`` checks both claims on seeded episodes:

| driver | what it is |
|---|---|
| ``rule`` | the rule baseline exactly as the table evaluates it (:class:`~selfevo_lite.sim.rule_driver.RuleDriver` defaults, target speed 12 m/s) |
| ``rule_cautious`` | the same IDM + MOBIL with its target speed at the variant's ``pedestrian_cautious_speed_mps`` |

Every episode runs in the book's env config with the variant's keys on top
(:func:`~selfevo_lite.train_config.variant_env_config`: a 0.5 s decision period, as every method of the table), seeds
``seed + i`` like ``evaluate``. The JSON (``data/results/calibration.json``) holds, per variant, its
env config, d_min (:attr:`~selfevo_lite.sim.env_config.EnvConfig.close_step_out_min_m`) and per driver the
summary of :func:`~selfevo_lite.study.stats.summarise` (collision rate with its Wilson 95 % interval,
success rate, mean speed) plus the seeds and kinds of its collisions and its close step-outs.
"""

from __future__ import annotations

import time
from pathlib import Path

from selfevo_lite import agents, manifest, paths
from selfevo_lite.config import ArgumentParser, non_negative_int, output_file, positive_int
from selfevo_lite.method_setup import MethodSetup
from selfevo_lite.sim.env_config import ENV_VARIANTS, EnvConfig, env_variant
from selfevo_lite.sim.rule_driver import RuleDriverConfig
from selfevo_lite.study.evaluation import run_episode
from selfevo_lite.study.raytasks import map_tasks
from selfevo_lite.study.stats import summarise
from selfevo_lite.train_config import EVAL_SEED_LIMIT, variant_env_config

DRIVERS = ("rule", "rule_cautious")


def driver_config(driver: str, variant: str) -> RuleDriverConfig:
    """The rule driver ``driver`` (one of :data:`DRIVERS`) in ``variant``: the defaults, or (cautious)
    the target speed at the variant's ``pedestrian_cautious_speed_mps``."""
    if driver == "rule":
        return RuleDriverConfig()
    v_c = EnvConfig(**env_variant(variant)).pedestrian_cautious_speed_mps
    return RuleDriverConfig(target_speed_mps=v_c)


def _drive(variant: str, driver: str, episodes: int, seed: int) -> tuple[list[dict], list[dict], int]:
    """(episode records, crashes [{seed, collided_with, close_step_out, ego_speed_mps}], close step-outs) of ``episodes``
    seeded episodes (seeds seed + i) of ``variant`` driven by ``driver``."""
    env = MethodSetup.book("rule", variant).make_env()
    agent = agents.RuleAgent(driver_config(driver, variant))
    eps, crashes, close = [], [], 0
    for i in range(episodes):
        ep = run_episode(env, agent, seed + i)
        base = env.unwrapped
        close += sum(p.close and p.state != "waiting" for p in base.pedestrians())
        if ep["crashed"]:
            crashes.append({"seed": seed + i, "collided_with": base.vehicle.collided_with,
                            "close_step_out": bool(base.vehicle.collided_close_step_out),
                            "ego_speed_mps": float(base.vehicle.speed)})
        eps.append(ep)
    return eps, crashes, close


def _summary(variant: str, driver: str, parts: list[tuple[list[dict], list[dict], int]]) -> dict:
    eps = [e for p in parts for e in p[0]]
    out = summarise(driver, eps)
    out.update(driver=driver, target_speed_mps=driver_config(driver, variant).target_speed_mps,
               crashes=[c for p in parts for c in p[1]], close_step_outs=sum(p[2] for p in parts))
    return out


def _drive_task(job: tuple[str, str, int, int]) -> tuple[list[dict], list[dict], int]:
    """One Ray task of ``calibrate-env --jobs``: :func:`_drive` of (variant, driver, episodes, seed)."""
    return _drive(*job)


def calibrate(variants: list[str], episodes: int, seed: int = 1000, jobs: int = 1, command: str = "",
              chunk: int | None = None) -> dict:
    """Both drivers of :data:`DRIVERS` in each of ``variants`` (the JSON of ``calibrate-env``).

    ``jobs`` > 1: the drives run as Ray tasks of ``chunk`` episodes each (default: all ``episodes``);
    the numbers are the same as in one process (each episode depends only on its seed).
    """
    for v in variants:
        env_variant(v)  # validates the name
    chunk = chunk or episodes
    work = [(v, d, min(chunk, episodes - k), seed + k) for v in variants for d in DRIVERS
            for k in range(0, episodes, chunk)]
    t0 = time.perf_counter()
    if jobs > 1:
        results = map_tasks(_drive_task, work, cpus=jobs)
    else:
        results = [_drive(*w) for w in work]
    out: dict = {"episodes": episodes, "seed": seed, "variants": {}}
    for v in variants:
        entry = {"env": variant_env_config(v), "close_step_out_min_m": EnvConfig(**env_variant(v)).close_step_out_min_m}
        for d in DRIVERS:
            entry[d] = _summary(v, d, [r for w, r in zip(work, results) if w[:2] == (v, d)])
        out["variants"][v] = entry
    out["wall_s"] = time.perf_counter() - t0
    out["provenance"] = manifest.provenance(command or "python -m selfevo_lite calibrate-env", seed)
    return out


def cli_calibrate_env(argv: list[str]) -> int:
    """Measure the rule driver and the cautious rule driver in each env variant; write the calibration JSON."""
    p = ArgumentParser(prog="python -m selfevo_lite calibrate-env", description=cli_calibrate_env.__doc__)
    p.add_argument("--variants", nargs="+", default=sorted(ENV_VARIANTS), choices=sorted(ENV_VARIANTS),
                   help="env variants to measure (default: all)")
    p.add_argument("--episodes", type=positive_int, default=paths.scale(300, 2), help="episodes per driver and variant")
    p.add_argument("--seed", type=non_negative_int, default=1000, help="episode i uses seed + i (as evaluate)")
    p.add_argument("--jobs", type=positive_int, default=1, help="measurements at once, as Ray tasks (default 1: in this process)")
    p.add_argument("--chunk", type=positive_int, default=None, metavar="N",
                   help="with --jobs: episodes per task (default: all episodes of one driver and variant)")
    p.add_argument("--out", "--json", dest="out", default=str(paths.RESULTS / "calibration.json"), type=output_file,
                   metavar="JSON", help="output path (--json is the same option: the spelling of the shipped file's "
                                        "recorded command)")
    p.add_argument("--force", action="store_true", help=manifest.FORCE_HELP)
    a = p.parse_args(argv)
    manifest.refuse_unforced(a.out, a.force, "--out", "e.g. --out runs_local/calibration.json")
    if a.seed + a.episodes > EVAL_SEED_LIMIT:
        p.error(f"--seed {a.seed}: evaluation seeds must lie below {EVAL_SEED_LIMIT}")
    cmd = "python -m selfevo_lite calibrate-env " + " ".join(argv)
    res = calibrate(list(a.variants), a.episodes, a.seed, a.jobs, cmd, chunk=a.chunk)
    out = Path(a.out)
    manifest.dump_json(res, out)
    manifest.record_if_shipped(out, cmd)
    for v, entry in res["variants"].items():
        for d in DRIVERS:
            r = entry[d]
            print(f"{v:11s} {d:14s} collisions {r['collisions']}/{r['episodes_total']} "
                  f"({100 * r['collision_rate']:.1f} %), success {100 * r['success_rate']:.1f} %, "
                  f"speed {r['avg_speed']['mean']:.2f} m/s")
    print(f"-> {out}")
    return 0
