"""Chapter 6: the training configuration of the learned methods, the book's seeds and run length.

:class:`TrainConfig` is the single source of every training setting; ``selfevo_lite/configs/<method>.yaml``
holds only what differs per method (see ``configs/common.md``).

**Steps** are SAC decisions (transitions in the replay buffer). One decision = the env's
``decision_steps`` simulation steps, identical for every method, so "200k steps" means the same
simulated time for rl, rl_rho and proposed.

**Seeds.** Training run ``S`` seeds SB3 with ``S`` and resets training episode ``i`` with
``train_episode_seed(S, i) = 10_000_000·(S+1) + i``; evaluation episodes use seeds below 10 000 000
(periodic evaluation: ``eval_seed + i``, default 500 000; ``evaluate --seed`` default 1000), so the two
never overlap (checked).

**Presets** (``train/train-all/sweep --preset``): :data:`PRESETS` are named sets of TrainConfig
overrides laid over the method's YAML (and under ``--set``). ``default`` is the book's configuration
(the shipped runs); ``fast`` trades per-decision learning for wall time on a reader's laptop (see
:data:`PRESETS` for each value's reason). A preset applies to the runs started with it; every run records its full
config and RHO in run.json / policy.json, so a shipped policy keeps the RHO it was trained with.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from selfevo_lite import agents, paths
from selfevo_lite.bc.basic_model import DEFAULT_PATHS
from selfevo_lite.config import UserError, check, finite, from_dict
from selfevo_lite.config import asdict as config_asdict
from selfevo_lite.rho import RHOConfig, rho_from_record
from selfevo_lite.sim.env_config import BOOK_VARIANT, env_option_help, env_variant

CONFIG_DIR = Path(__file__).resolve().parent / "configs"
EVAL_SEED_LIMIT = 10_000_000
BOOK_SEEDS = (0, 1, 2)
BOOK_STEPS = 200_000
PAPER_STEPS = 800_000
STAGES = (5_000, 10_000, 25_000, 50_000, 100_000, BOOK_STEPS)


def train_episode_seed(seed: int, episode: int) -> int:
    """Reset seed of training episode ``episode`` of run ``seed`` (disjoint from evaluation seeds)."""
    return EVAL_SEED_LIMIT * (int(seed) + 1) + int(episode)


# --------------------------------------------------------------------------------------------------
# configuration
# --------------------------------------------------------------------------------------------------
def _book_env() -> dict:
    return {"decision_steps": 5, **env_variant(BOOK_VARIANT)}


@dataclass(frozen=True)
class TrainConfig:
    """SAC training of one method: the single source of every training setting.

    ``selfevo_lite/configs/<method>.yaml`` holds only what differs per method (see ``configs/common.md``);
    ``train --set key=value`` overrides any field. Each field's docstring gives its unit.
    """

    method: str = "proposed"
    """'rl', 'rl_rho' or 'proposed' (the learned methods of :mod:`selfevo_lite.agents`)."""
    total_steps: int = BOOK_STEPS
    """SAC decisions (environment steps; one decision = the env's ``decision_steps`` sim steps)."""
    learning_rate: float = 3e-4
    """Adam step size of actor, critics and entropy coefficient."""
    buffer_size: int = 200_000
    """Replay buffer capacity, transitions (the book's run length; the paper's 800k run: 1 000 000)."""
    batch_size: int = 256
    """Minibatch per gradient step, transitions."""
    tau: float = 0.005
    """Polyak factor of the target critics."""
    gamma: float = 0.99
    """Discount per decision (0.5 s: an effective horizon of about 100 decisions, one episode)."""
    learning_starts: int = 1000
    """Decisions of uniformly random actions before the first update."""
    train_freq: int = 1
    """Decisions between updates."""
    gradient_steps: int = 1
    """Gradient steps per update."""
    ent_coef: Any = "auto"
    """Entropy coefficient: 'auto' (learned, target entropy −dim A), 'auto_<init>' or a number > 0."""
    net_arch: tuple = (256, 256)
    """Hidden layer widths (units) of actor and critics."""
    eval_every: int = 2500
    """Decisions between periodic deterministic evaluations (also one at step 0)."""
    eval_episodes: int = 5
    """Episodes per periodic evaluation, seeds ``eval_seed + i``."""
    eval_seed: int = 500_000
    """First periodic-evaluation seed (< 10 000 000, below every training seed)."""
    checkpoint_every: int = 2500
    """Decisions between checkpoints (taken at the first episode end after each multiple)."""
    init_lambda: float | None = None
    """proposed only: start the actor at λ ≈ init_lambda (None: SB3's default initialisation)."""
    init_eta: float | None = None
    """proposed only: start at this η (None: bc_rho's η + 0.5/κ, the middle of the band giving bc_rho's n)."""
    init_weight_scale: float = 0.01
    """Scale of the μ-layer rows that :func:`~selfevo_lite.agents.init_actor_towards` sets."""
    env: dict = field(default_factory=_book_env)
    """Env config overrides: ``decision_steps`` 5 (one decision = 0.5 s for every method) and the keys of
    the ``calibrated`` scenario (:data:`~selfevo_lite.sim.env_config.ENV_VARIANTS`); a YAML or ``--set``
    ``env`` block is laid over this default key by key (:func:`load_train_config`)."""
    wrapper: dict = field(default_factory=dict)
    """:class:`~selfevo_lite.mixing.WrapperConfig` overrides (rl_rho, proposed)."""
    rho: dict = field(default_factory=dict)
    """:class:`~selfevo_lite.rho.RHOConfig` overrides (rl_rho, proposed)."""
    torch_threads: int = 1
    """``torch.set_num_threads`` while training."""
    basic_model: str = ""
    """proposed only: the basic model's checkpoint (a ``.pt`` path, relative to the repository root or
    absolute; ``""``: the shipped ``data/models/basic_model.pt``). The policy records its sha256."""

    def __post_init__(self) -> None:
        n = "TrainConfig"
        check(self.method in agents.LEARNED, n, "method", self.method, f"one of {list(agents.LEARNED)}")
        for f in ("total_steps", "buffer_size", "batch_size", "train_freq", "eval_every", "eval_episodes",
                  "checkpoint_every", "torch_threads"):
            v = getattr(self, f)
            check(isinstance(v, int) and not isinstance(v, bool) and v >= 1, n, f, v, "an int >= 1")
        for f in ("learning_starts", "gradient_steps", "eval_seed"):
            v = getattr(self, f)
            check(isinstance(v, int) and not isinstance(v, bool) and v >= 0, n, f, v, "an int >= 0")
        check(self.eval_seed + self.eval_episodes <= EVAL_SEED_LIMIT, n, "eval_seed", self.eval_seed,
                f"eval_seed + eval_episodes <= {EVAL_SEED_LIMIT} (training seeds start there)")
        check(finite(self.learning_rate) and self.learning_rate > 0, n, "learning_rate", self.learning_rate, "> 0")
        check(finite(self.tau) and 0 < self.tau <= 1, n, "tau", self.tau, "in (0, 1]")
        check(finite(self.gamma) and 0 < self.gamma < 1, n, "gamma", self.gamma, "in (0, 1)")
        check(self.ent_coef == "auto" or str(self.ent_coef).startswith("auto_") or
                (finite(self.ent_coef) and self.ent_coef > 0), n, "ent_coef", self.ent_coef, "'auto' or a number > 0")
        arch = tuple(self.net_arch)
        check(len(arch) >= 1 and all(isinstance(h, int) and h >= 1 for h in arch), n, "net_arch", self.net_arch,
                "a non-empty list of positive ints")
        object.__setattr__(self, "net_arch", arch)
        if self.init_lambda is not None:
            check(finite(self.init_lambda) and 0 < self.init_lambda < 1, n, "init_lambda", self.init_lambda,
                    "None or in (0, 1)")
        for f in ("env", "wrapper", "rho"):
            check(isinstance(getattr(self, f), dict), n, f, getattr(self, f), "a mapping")
        check(isinstance(self.basic_model, str), n, "basic_model", self.basic_model, "a path to a .pt file, or ''")


#: Named TrainConfig overrides. ``default``: the book's configuration. ``fast`` (chosen with
#: ``bench/train_bench.py``, which times both in one run):
#:
#: | field | value | why |
#: |---|---|---|
#: | ``batch_size`` | 128 | a cheaper SAC update (actor + 2 critics, 256×256 nets, one core; ``train_bench`` prints both presets' ``sac_update_mean_ms``); a batch of 64 saves little more, as the fixed cost of a gradient step dominates there |
#: | ``train_freq`` | 2 | one gradient step every 2 decisions instead of every decision: half the updates, each on a fresh minibatch of a buffer that grows at the same rate |
#:
#: The RHO stays the book's: :data:`selfevo_lite.rho.FAST` (soft safety rows + IPOPT's adaptive barrier)
#: shortens the tail of slow solves but not the median solve, and in the training loop it cost more RHO
#: time per decision than the default (``train_bench`` times ``fast`` with it as a variant); a reader who
#: wants it passes ``--set 'rho={soft_constraints: true, ipopt_options: {mu_strategy: adaptive}}'``.
#:
#: Fewer and smaller updates per decision are not free: whether a fast run reaches the default run's
#: final evaluation at the same decision count takes full-length runs to tell (chapter 6).
PRESETS: dict[str, dict[str, Any]] = {
    "default": {},
    "fast": {"batch_size": 128, "train_freq": 2},
}


#: ``--env`` help of ``train`` and ``sweep``.
ENV_HELP = env_option_help("train in this env variant: its keys laid over the env block, under --set env=...")

#: ``--preset`` help of ``train``, ``train-all`` and ``sweep``.
PRESET_HELP = ("TrainConfig preset laid over the method's config, under --set: 'default' (the book's runs) or "
               "'fast' (batch 128, one update every 2 decisions; chapter 6 times both)")


def check_preset(name: str) -> str:
    """``name`` if it is one of :data:`PRESETS`, else :class:`UserError` naming it and the choices."""
    if name not in PRESETS:
        raise UserError(f"--preset {name!r}: expected one of {', '.join(PRESETS)}")
    return name


def preset_overrides(name: str, method: str) -> dict[str, Any]:
    """The preset's TrainConfig overrides for ``method`` (a ``rho`` block only for methods with an RHO)."""
    vals = {k: (dict(v) if isinstance(v, dict) else v) for k, v in PRESETS[check_preset(name)].items()}
    if method not in agents.WRAPPED:
        vals.pop("rho", None)
    return vals


def load_train_config(method: str, path: str | Path | None = None, preset: str = "default",
                      **overrides: Any) -> TrainConfig:
    """The method's YAML config (``selfevo_lite/configs/<method>.yaml`` unless ``path``), then the preset's
    values (:data:`PRESETS`; its ``rho`` keys laid over the YAML's ``rho`` block), then ``overrides``.
    ``env`` blocks are laid key by key over the book's env (:attr:`TrainConfig.env`'s default): a YAML
    or ``--set env={...}`` names only the keys it changes."""
    agents.check_method(method, agents.LEARNED)
    check_preset(preset)
    path = Path(path) if path else CONFIG_DIR / f"{method}.yaml"
    if not path.exists():
        raise UserError(f"{path}: training config not found")
    try:
        vals = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise UserError(f"{path}: not valid YAML ({exc})") from None
    if not isinstance(vals, dict):
        raise UserError(f"{path}: expected a mapping of TrainConfig fields, got {type(vals).__name__}")
    vals["method"] = method
    for k, v in preset_overrides(preset, method).items():
        vals[k] = {**(vals.get(k) or {}), **v} if isinstance(v, dict) else v
    env = {**_book_env(), **_mapping(vals.get("env"), path, "env")}
    vals.update(overrides)
    vals["env"] = {**env, **_mapping(overrides.get("env"), "--set", "env")}
    try:
        return from_dict(TrainConfig, vals)
    except ValueError as exc:
        raise UserError(f"{path}: {exc}") from None


def with_env_variant(overrides: dict, variant: str | None) -> dict:
    """TrainConfig ``overrides`` (``--set``) with env variant ``variant``'s keys under their ``env`` block
    (``train/sweep --env VARIANT``; None: unchanged). An unknown name raises UserError listing the variants."""
    if variant is None:
        return overrides
    return {**overrides, "env": {**env_variant(variant), **(overrides.get("env") or {})}}


def recorded_config(cfg: dict) -> dict:
    """A TrainConfig as a run or checkpoint recorded it (``asdict``), with every field it predates at its
    default: a field added later ran at its default in a run that has no record of it."""
    return {**config_asdict(TrainConfig(method=cfg.get("method", "proposed"))), **cfg}


def _mapping(v: Any, where: Any, name: str) -> dict:
    if v is None:
        return {}
    if not isinstance(v, dict):
        raise UserError(f"{where}: {name} = {v!r}: expected a mapping of env config keys")
    return v


def book_env_config() -> dict:
    """The env config every method is trained and evaluated in (the ``env`` block of the configs)."""
    return dict(load_train_config("proposed").env)


def book_basic_model() -> Path:
    """The basic model the book's BC+RHO drives and its proposed method mixes with: the ``basic_model`` of
    the proposed config (``configs/proposed.yaml``), else the shipped ``data/models/basic_model.pt``."""
    name = load_train_config("proposed").basic_model
    return paths.ROOT / name if name else DEFAULT_PATHS["transformer"]


def book_rho() -> RHOConfig:
    """The RHO the book's BC+RHO drives with: the one the shipped proposed policies were trained with (the
    ``rho`` block of ``data/runs/proposed/0/policy.json``, read by :func:`~selfevo_lite.rho.rho_from_record`), so
    that BC+RHO (λ ≡ 0) and the proposed method in the table drive through one safety layer; without a shipped
    proposed policy, the proposed config's ``rho`` block on the defaults."""
    js = paths.RUNS / "proposed" / "0" / "policy.json"
    if js.exists():
        return rho_from_record(json.loads(js.read_text()).get("rho") or {})
    return from_dict(RHOConfig, dict(load_train_config("proposed").rho))


def method_rho(method: str, trained: RHOConfig | None) -> RHOConfig | None:
    """The RHO an episode of ``method`` drives with when nothing overrides it: a policy's own (``trained``),
    for bc_rho the book's (:func:`book_rho`), None for methods without an RHO."""
    if method not in agents.WRAPPED:
        return None
    if trained is not None:
        return trained
    return book_rho() if method == "bc_rho" else RHOConfig()


def method_basic_model(method: str, meta: dict, path: str | Path | None = None) -> Any:
    """The frozen basic model an episode of ``method`` drives with (None for methods without one): ``path``
    if given (``--basic-model``); else a proposed policy's own, by the sha256 its JSON (``meta``) records;
    else, for bc_rho, the book's (:func:`book_basic_model`). See :func:`agents.policy_basic_model`."""
    if path is None and method == "bc_rho":
        path = book_basic_model()
    return agents.policy_basic_model(method, meta, path)


def variant_env_config(variant: str = BOOK_VARIANT) -> dict:
    """:func:`book_env_config` with the keys of env variant ``variant`` on top
    (:data:`selfevo_lite.sim.env_config.ENV_VARIANTS`: ``calibrated``, the book's own, or ``gated``); an unknown name
    raises UserError."""
    return {**book_env_config(), **env_variant(variant)}


def quick_overrides() -> dict[str, Any]:
    """Tiny sizes for quick mode (same code path): a few hundred decisions, small nets."""
    return dict(total_steps=120, learning_starts=30, batch_size=32, buffer_size=2000, net_arch=(32, 32),
                eval_every=60, eval_episodes=1, checkpoint_every=60)



def parse_set(items: list[str], option: str = "--set") -> dict:
    """``["k=v", ...]`` → ``{k: v}`` with each value parsed as YAML (the ``--set`` / ``--rho`` options;
    ``option`` names the option in the error)."""
    out = {}
    for it in items or []:
        k, eq, v = it.partition("=")
        if not eq or not k.strip():
            raise UserError(f"{option} {it!r}: expected key=value (value parsed as YAML)")
        try:
            out[k.strip()] = yaml.safe_load(v)
        except yaml.YAMLError as exc:
            raise UserError(f"{option} {it!r}: the value is not valid YAML ({exc})") from None
    return out
