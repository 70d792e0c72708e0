"""The env the gymnasium way: registered by ``import selfevo_lite`` (and by its ``gymnasium.envs`` entry point),
made by id alone, and passing gymnasium's and SB3's environment checkers as made that way."""

from __future__ import annotations

import json
import subprocess
import sys
import tomllib
import warnings
from importlib import metadata
from pathlib import Path

import gymnasium
from gymnasium.utils.env_checker import check_env as gymnasium_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import selfevo_lite
import selfevo_lite.sim.env

ROOT = Path(__file__).resolve().parent.parent


def fresh_python(code: str) -> str:
    """stdout of ``code`` run in a new interpreter from the repository root (nothing imported before)."""
    res = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    return res.stdout.strip()


def entry_point() -> metadata.EntryPoint:
    """The ``gymnasium.envs`` entry point pyproject.toml declares (exactly one)."""
    eps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["entry-points"]["gymnasium.envs"]
    assert len(eps) == 1, eps
    (name, value), = eps.items()
    return metadata.EntryPoint(name=name, value=value, group="gymnasium.envs")


def test_the_package_import_registers_the_env_without_loading_it():
    out = fresh_python("import sys, gymnasium, selfevo_lite\n"
                       "print([m for m in ('highway_env', 'torch', 'selfevo_lite.sim.env') if m in sys.modules])\n"
                       "env = gymnasium.make('selfevo_lite/MixedTraffic-v0')\n"
                       "print(type(env.unwrapped).__module__, type(env.unwrapped).__name__, env.observation_space.shape)")
    assert out.splitlines() == ["[]", "selfevo_lite.sim.env MixedTrafficEnv (259,)"]
    assert selfevo_lite.ENV_ID == selfevo_lite.sim.env.ENV_ID == "selfevo_lite/MixedTraffic-v0"


def test_make_with_the_module_prefix_needs_no_import():
    out = fresh_python("import gymnasium\n"
                       "env = gymnasium.make('selfevo_lite:selfevo_lite/MixedTraffic-v0')\n"
                       "print(env.spec.id, type(env.unwrapped).__name__)")
    assert out == "selfevo_lite/MixedTraffic-v0 MixedTrafficEnv"


def test_the_entry_point_registers_the_env_and_is_installed_with_the_package():
    ep = entry_point()
    assert (ep.name, ep.value) == ("__root__", "selfevo_lite:register_envs")
    out = fresh_python(f"import gymnasium\nfrom importlib import metadata\n"
                       f"before = {selfevo_lite.ENV_ID!r} in gymnasium.registry\n"
                       f"metadata.EntryPoint({ep.name!r}, {ep.value!r}, {ep.group!r}).load()()\n"
                       f"print(before, {selfevo_lite.ENV_ID!r} in gymnasium.registry)")
    assert out == "False True"  # before: this gymnasium does not load plugins itself
    selfevo_lite.register_envs()  # a second registration changes nothing (no duplicate-id warning)
    dist = metadata.distribution("selfevo-lite")
    url = json.loads(dist.read_text("direct_url.json") or "{}").get("url", "")
    if url.removeprefix("file://") == str(ROOT):  # installed from this tree (make's bootstrap): the metadata has it
        assert ep in dist.entry_points.select(group="gymnasium.envs"), list(dist.entry_points)


def test_gymnasium_and_sb3_check_the_env_made_by_id():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gymnasium_check_env(gymnasium.make(selfevo_lite.ENV_ID).unwrapped)
        sb3_check_env(gymnasium.make(selfevo_lite.ENV_ID))
    assert [str(w.message) for w in caught] == []
