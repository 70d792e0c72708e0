"""Chapter 6: the paper's claims as a reproducibility report tests them, one numbered row each.

| name | what |
|---|---|
| :class:`Claim` | one row: the claim as the paper states it, where, our test, the sample, the result, the verdict and why |
| :class:`Sample` | one method's evaluation on the common episodes, per training seed |
| :func:`load_samples` | the samples the claims use: every method on the same 300 episodes from seed 1000 |
| :func:`reproduction_claims` | the numbered claims, each tested |
| :func:`load_safety_layer_evaluations`, :func:`safety_layer_claims` | the same claims with the RHO methods driving through the safety layer (reachable sets, verified brake), claim 2 with the adversarial variant |
| :class:`PaperRow`, :func:`paper_rows` | the paper's own Table I rates with Wilson intervals, and whether its data separate its ranking |
| :func:`claims_markdown` | the claims and the paper's rows as markdown (``results.md``) |

**The rule.** A comparison of two methods is tested twice: on the shipped policies (every training seed's
episodes pooled; rates with Fisher's exact test and Newcombe's interval of the difference, means with
Welch's t over episodes) and on the methods, with the training seed as the unit (a method is a
distribution over seeds): between two learned methods Welch's t on the per-seed values; between a
learned method and one without training seeds (the rule driver, BC+RHO) every seed's policy must
separate on its own (an intersection–union test). A claim **holds** when both separate (p < 0.05,
two-sided) in the claimed direction, **does not hold** when both separate the other way, and is **not
separable at this sample** otherwise, with the seeds a separation would need. A claim the setup cannot
test is **untestable here**, with the reason; it never reads "does not hold" for a reason of the
setup's making.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from selfevo_lite import paths
from selfevo_lite.agents import LABELS, LEARNED
from selfevo_lite.study.significance import fisher_p, seeds_needed, welch
from selfevo_lite.study.stats import newcombe, wilson

HOLDS, FAILS, NOT_SEPARABLE, UNTESTABLE = ("holds", "does not hold", "not separable at this sample",
                                           "untestable here")
VERDICTS = (HOLDS, FAILS, NOT_SEPARABLE, UNTESTABLE)
ALPHA = 0.05
#: where each method's 300-episode evaluation lives under data/results (learned methods: their seed parts)
SAMPLE_FILES = {"bc_rho": "ablation/calibrated_bc_rho_nohistory.json", "rule": "traced/eval_rule.json"}
#: the RHO methods on the table's episodes with the safety layer (RHOConfig's defaults: pedestrians by their
#: reachable sets, the verified emergency brake), the shipped policies as trained: ``rho-ablation --tag
#: reachable`` (100 episodes per training seed) and BC+RHO's 300 episodes
SAFETY_LAYER_FILES = {"proposed": "ablation/proposed_200k_reachable.json",
                      "rl_rho": "ablation/rl_rho_200k_reachable.json",
                      "bc_rho": "ablation/bc_rho_reachable.json"}
#: the same, in the adversarial env variant (every pedestrian steps out at the worst moment the RHO's
#: pedestrian model allows): the test of claim 2 with the safety layer
ADVERSARIAL_FILES = {"proposed": "adversarial/proposed_reachable.json",
                     "rl_rho": "adversarial/rl_rho_reachable.json",
                     "bc_rho": "adversarial/bc_rho_reachable.json"}
#: the paper's Table I collision rates over its 30 runs, as counts (0 %, 3.3 %, 6.6 %, 10 % of 30)
PAPER_COLLISIONS_OF_30 = {"proposed": 0, "rule": 1, "bc_rho": 2, "rl": 3}
#: the equivalence margin of claim 8 (m/s): the step-0 actor drives "like the basic model" when the 90 %
#: interval of the speed difference lies within ± this
EQUIVALENCE_MARGIN_MPS = 0.5


@dataclass(frozen=True)
class Claim:
    """One numbered claim of the paper, tested.

    | field | what |
    |---|---|
    | number | "1a", "2", ... (a compound claim is split into lettered parts) |
    | statement | the claim in the paper's words |
    | section | where the paper states it, with its number |
    | test | our test, in words |
    | sample | seeds × episodes on each side |
    | result | the test's numbers: p-values, intervals (rates in %, speeds in m/s) |
    | verdict | one of :data:`VERDICTS` |
    | reason | why this verdict, in one sentence |
    """

    number: str
    statement: str
    section: str
    test: str
    sample: str
    result: str
    verdict: str
    reason: str

    def __post_init__(self) -> None:
        if self.verdict not in VERDICTS:
            raise ValueError(f"Claim {self.number}: verdict {self.verdict!r} not one of {VERDICTS}")

    @property
    def holds(self) -> bool | None:
        """True / False for a verdict that decides, None otherwise."""
        return {HOLDS: True, FAILS: False}.get(self.verdict)


@dataclass(frozen=True)
class Sample:
    """One method's evaluation, per training seed (one entry, seed None, for a method without any).

    ``collisions``/``arrivals``: counts per seed over ``episodes`` episodes each; ``speeds``/``returns``:
    per seed, the per-episode average speed (m/s) and return; ``lambda_pedestrian``: per seed, the mean λ
    of the decisions in the pedestrian context (None without a λ); ``source``: the file, under data/results.
    """

    method: str
    seeds: tuple
    episodes: int
    collisions: tuple[int, ...]
    arrivals: tuple[int, ...]
    speeds: tuple[tuple[float, ...], ...]
    returns: tuple[tuple[float, ...], ...]
    lambda_pedestrian: tuple
    source: str

    @classmethod
    def from_evaluation(cls, ev: dict, source: str) -> "Sample":
        """From an evaluation JSON (``evaluate``'s output, with ``episode_records``)."""
        seeds = tuple(ev.get("train_seeds") or [None])
        by = {s: [r for r in ev["episode_records"] if r.get("train_seed") == s] for s in seeds}
        sizes = {len(v) for v in by.values()}
        if len(sizes) != 1:
            raise ValueError(f"{source}: the training seeds have different numbers of episodes: {sorted(sizes)}")
        lam = []
        for s in seeds:
            ps = next((p for p in ev.get("per_seed", []) if p.get("train_seed") == s), {})
            ctx = (ps.get("lambda_by_context") or {}).get("pedestrian")
            lam.append(ctx["mean"] if ctx and ps.get("lambda_mean") is not None else None)
        return cls(method=ev["method"], seeds=seeds, episodes=sizes.pop(),
                   collisions=tuple(sum(r["crashed"] for r in by[s]) for s in seeds),
                   arrivals=tuple(sum(r["arrived"] for r in by[s]) for s in seeds),
                   speeds=tuple(tuple(r["avg_speed"] for r in by[s]) for s in seeds),
                   returns=tuple(tuple(r["return"] for r in by[s]) for s in seeds),
                   lambda_pedestrian=tuple(lam), source=source)

    @property
    def learned(self) -> bool:
        return self.seeds != (None,)

    @property
    def n(self) -> int:
        return self.episodes * len(self.seeds)

    @property
    def k(self) -> int:
        return sum(self.collisions)

    def per_seed(self, field: str) -> list[float]:
        """Per seed: the collision rate (``"collision"``) or the mean of ``"speed"`` / ``"return"``."""
        if field == "collision":
            return [c / self.episodes for c in self.collisions]
        vals = self.speeds if field == "speed" else self.returns
        return [sum(v) / len(v) for v in vals]

    def pooled(self, field: str) -> list[float]:
        return [x for v in (self.speeds if field == "speed" else self.returns) for x in v]

    def size(self) -> str:
        n = len(self.seeds)
        return f"{n} seed{'s' * (n != 1)} × {self.episodes}" if self.learned else f"{self.episodes} episodes"


def load_evaluations(results_dir: Path | None = None) -> dict[str, tuple[dict, str]]:
    """``{method: (evaluation JSON, its file under data/results)}``: every method on the same 300 episodes
    from seed 1000: the learned methods' seed parts (300 per training seed, merged:
    :func:`~selfevo_lite.study.evaluation.seed_parts`), BC+RHO with the book's basic model and the rule driver
    (:data:`SAMPLE_FILES`). A method whose file is missing is left out."""
    from selfevo_lite.study.evaluation import seed_parts  # the evaluation module imports the env stack

    root = Path(results_dir or paths.RESULTS)
    out: dict[str, tuple[dict, str]] = {}
    for m in LEARNED:
        ev = seed_parts(m, root)
        if ev is not None:
            out[m] = (ev, f"parts/eval_{m}_s*.json")
    for m, rel in SAMPLE_FILES.items():
        f = root / rel
        if f.exists():
            out[m] = (json.loads(f.read_text()), rel)
    return out


def _read(root: Path, rel: str) -> dict:
    f = root / rel
    if not f.exists():
        raise FileNotFoundError(f"{f}: no such evaluation")
    return json.loads(f.read_text())


def load_safety_layer_evaluations(results_dir: Path | None = None) -> dict[str, tuple[dict, str]]:
    """:func:`load_evaluations` with the RHO methods' evaluations replaced by their drives through the
    safety layer (:data:`SAFETY_LAYER_FILES`); RL and the rule driver have no RHO and keep theirs.
    FileNotFoundError naming a missing file."""
    root = Path(results_dir or paths.RESULTS)
    return {**load_evaluations(root), **{m: (_read(root, rel), rel) for m, rel in SAFETY_LAYER_FILES.items()}}


def safety_layer_claims(results_dir: Path | None = None) -> list["Claim"]:
    """The claims that the evaluations test (1–5, 9), with the RHO methods driving through the safety layer
    (:func:`load_safety_layer_evaluations`) and claim 2 also tested in the adversarial variant
    (:data:`ADVERSARIAL_FILES`: the proposed method's)."""
    root = Path(results_dir or paths.RESULTS)
    samples = load_samples(evaluations=load_safety_layer_evaluations(root))
    rel = ADVERSARIAL_FILES["proposed"]
    return reproduction_claims(samples, adversarial=Sample.from_evaluation(_read(root, rel), rel))


def load_samples(results_dir: Path | None = None, evaluations: dict | None = None) -> dict[str, Sample]:
    """:class:`Sample` of each of :func:`load_evaluations` (or of ``evaluations``, its output)."""
    evs = load_evaluations(results_dir) if evaluations is None else evaluations
    return {m: Sample.from_evaluation(ev, src) for m, (ev, src) in evs.items()}


def _p(p: float) -> str:
    if not math.isfinite(p):
        return "–"
    if p < 1e-3:
        m, e = f"{p:.1e}".split("e")
        return f"{m}·10^{int(e)}"
    return f"{p:.3f}" if p < 0.1 else f"{p:.2f}"


def _sign(p: float, diff: float, claimed: int) -> int:
    """+1: separates in the claimed direction (``claimed`` +1: a above b, −1: below), −1: the other way."""
    if not (math.isfinite(p) and p < ALPHA) or diff == 0:
        return 0
    return 1 if (diff > 0) == (claimed > 0) else -1


def _decide(episode: int, method: int, need: str) -> tuple[str, str]:
    if episode == method == 1:
        return HOLDS, "the policies and the training seeds both separate in the claimed direction"
    if episode == method == -1:
        return FAILS, "the policies and the training seeds both separate against the claim"
    if episode and not method:
        side = "the claimed direction" if episode > 0 else "against the claim"
        return NOT_SEPARABLE, f"the pooled episodes separate ({side}), the training seeds do not{need}"
    return NOT_SEPARABLE, f"no separation at these sizes{need}"


def compare_rates(a: Sample, b: Sample, claimed: int) -> tuple[str, str, str]:
    """Collision rates of ``a`` against ``b``; ``claimed`` −1: "a collides less", +1: "more".
    Returns (result, verdict, reason)."""
    pa, pb = a.k / a.n, b.k / b.n
    p = fisher_p(a.k, a.n, b.k, b.n)
    lo, hi = newcombe(a.k, a.n, b.k, b.n)
    res = (f"{a.k}/{a.n} ({100 * pa:.1f} %) vs {b.k}/{b.n} ({100 * pb:.1f} %): Fisher p = {_p(p)}, "
           f"difference {100 * (pa - pb):+.1f} % [Newcombe {100 * lo:+.1f}, {100 * hi:+.1f}]")
    ep = _sign(p, pa - pb, claimed)
    need = ""
    if a.learned and b.learned:
        w = welch(a.per_seed("collision"), b.per_seed("collision"))
        res += f"; per-seed rates, Welch p = {_p(w.p)}"
        meth = _sign(w.p, w.diff, claimed)
        if meth == 0 and w.diff != 0:
            sd = [_sd(s.per_seed("collision")) for s in (a, b)]
            n = seeds_needed(w.diff, *sd)
            need = f"; about {n} seeds per method would separate this difference" if n else ""
    else:
        learned = a if a.learned else b
        other = b if a.learned else a
        ps = [fisher_p(c, learned.episodes, other.k, other.n) for c in learned.collisions]
        signs = [_sign(q, (c / learned.episodes - other.k / other.n) * (1 if learned is a else -1), claimed)
                 for q, c in zip(ps, learned.collisions)]
        if learned.learned:
            res += "; each seed on its own: " + ", ".join(f"{c}/{learned.episodes} p = {_p(q)}"
                                                          for c, q in zip(learned.collisions, ps))
            meth = signs[0] if len(set(signs)) == 1 else 0
        else:
            meth = ep
    v, why = _decide(ep, meth, need)
    return res, v, why


def _sd(x: list[float]) -> float:
    m = sum(x) / len(x)
    return math.sqrt(sum((v - m) ** 2 for v in x) / (len(x) - 1)) if len(x) > 1 else 0.0


def compare_means(a: Sample, b: Sample, field: str, claimed: int, unit: str = "m/s") -> tuple[str, str, str]:
    """Means of ``field`` ('speed' or 'return') of ``a`` against ``b``; ``claimed`` +1: "a higher"."""
    we = welch(a.pooled(field), b.pooled(field))
    res = (f"{sum(a.pooled(field)) / a.n:.2f} vs {sum(b.pooled(field)) / b.n:.2f}{' ' * bool(unit)}{unit}: over episodes "
           f"Welch p = {_p(we.p)}, difference {we.diff:+.2f} [{we.ci95[0]:+.2f}, {we.ci95[1]:+.2f}]")
    ep = _sign(we.p, we.diff, claimed)
    need = ""
    if a.learned and b.learned:
        ws = welch(a.per_seed(field), b.per_seed(field))
        res += (f"; per-seed means {', '.join(f'{v:.1f}' for v in a.per_seed(field))} vs "
                f"{', '.join(f'{v:.1f}' for v in b.per_seed(field))}: Welch t = {ws.t:.1f}, df = {ws.df:.1f}, "
                f"p = {_p(ws.p)}")
        meth = _sign(ws.p, ws.diff, claimed)
        if meth == 0:
            n = seeds_needed(ws.diff, _sd(a.per_seed(field)), _sd(b.per_seed(field)))
            need = f"; about {n} seeds per method would separate this difference" if n else ""
    else:
        learned, other = (a, b) if a.learned else (b, a)
        sgn = 1 if learned is a else -1
        signs = []
        for v in (learned.speeds if field == "speed" else learned.returns):
            w = welch(list(v), other.pooled(field))
            signs.append(_sign(w.p, sgn * w.diff, claimed))
        meth = signs[0] if learned.learned and len(set(signs)) == 1 else (0 if learned.learned else ep)
    v, why = _decide(ep, meth, need)
    return res, v, why


def _row(number, statement, section, test, a: Sample, b: Sample | None, result, verdict, reason) -> Claim:
    size = a.size() + ("" if b is None else f" vs {b.size()}")
    return Claim(number, statement, section, test, size, result, verdict, reason)


def _curve_claims(runs: dict, S: dict[str, Sample]) -> list[Claim]:
    """Claims 6 and 7 (Fig. 6), on the learning curves ``runs``: both untestable here, with the numbers."""
    claims: list[Claim] = []
    first = {m: _curve_point(runs, m, 0) for m in ("proposed", "rl_rho") if runs.get(m)}
    last = {m: _curve_point(runs, m, -1) for m in ("proposed", "rl_rho") if runs.get(m)}
    if len(first) == 2 and "proposed" in S:
        steps = max(int(rec["curve"][-1]["step"]) for rec in runs["proposed"].values() if rec["curve"])
        claims.append(Claim("6", "after 800k training steps the average return of the proposed algorithm steadily "
                            "increases, surpassing all baseline algorithms", "VI.A, Fig. 6",
                            "—", f"{len(runs['proposed'])} seeds × {steps:,} decisions",
                            f"periodic-evaluation return, first → last: proposed {first['proposed']:.1f} → "
                            f"{last['proposed']:.1f}, RL+RHO {first['rl_rho']:.1f} → {last['rl_rho']:.1f}",
                            UNTESTABLE, "the runs are 200k decisions, a quarter of the paper's, and the RHO "
                            "methods' return starts at an arrival's ≈ 642, the most an episode scores, so it has no "
                            "room to increase"))
        claims.append(Claim("7", "the proposed method avoids the early-stage low performance seen in RL+RHO",
                            "VI.A, Fig. 6", "—", f"{len(runs['rl_rho'])} seeds × 5 episodes per evaluation",
                            f"first periodic evaluation: RL+RHO {first['rl_rho']:.1f}, proposed "
                            f"{first['proposed']:.1f}", UNTESTABLE,
                            "the premise does not reproduce: the RHO makes even RL+RHO's random initial actor "
                            "arrive, so there is no low phase to avoid"))
    return claims


def _evolution_claim(step0: dict, bc_first: dict) -> Claim:
    """Claim 8: the proposed actor before any gradient step (``step0``) drives as BC+RHO (``bc_first``, the
    same episodes) does: a test of equivalence (TOST) of the speed and no collision on either side."""
    a = Sample.from_evaluation(step0, "eval_calibrated_proposed_step0.json")
    b = Sample.from_evaluation(bc_first, SAMPLE_FILES["bc_rho"] + f" (first {a.episodes})")
    w = welch(a.pooled("speed"), b.pooled("speed"))
    q = w.diff, _ci90(a.pooled("speed"), b.pooled("speed"))
    inside = -EQUIVALENCE_MARGIN_MPS < q[1][0] and q[1][1] < EQUIVALENCE_MARGIN_MPS
    same = a.k == b.k == 0
    return _row("8", "achieving evolution from the basic model (the method starts from it)", "VI.A",
                f"equivalence (TOST): the 90 % interval of the speed difference within ±"
                f"{EQUIVALENCE_MARGIN_MPS} m/s, and no collision on either side", a, b,
                f"speed {w.diff:+.2f} m/s [90 %: {q[1][0]:+.2f}, {q[1][1]:+.2f}]; collisions {a.k}/{a.n} vs "
                f"{b.k}/{b.n}", HOLDS if (inside and same) else NOT_SEPARABLE,
                "before its first gradient step the proposed actor drives as BC+RHO does" if inside and same
                else "the interval leaves the margin, or a side collides")


def reproduction_claims(samples: dict[str, Sample], runs: dict | None = None, step0: dict | None = None,
                        bc_first: dict | None = None, eta: dict | None = None,
                        adversarial: Sample | None = None) -> list[Claim]:
    """The paper's claims, numbered, each tested on ``samples`` (:func:`load_samples`).

    ``runs``: the learning curves (:func:`selfevo_lite.figures.plots.load_runs`), for the curve claims; ``step0``:
    the evaluation of the proposed actor before any gradient step and ``bc_first``: BC+RHO on the same
    episodes (claim 8); ``eta``: chapter 6's lateral-consistency summary (:func:`selfevo_lite.study.consistency.eta_summary`),
    for claim 10; ``adversarial``: the proposed method in the adversarial env variant, for claim 2 (see
    :func:`safety_claim`). A claim whose inputs are missing is left out.
    """
    S = samples
    out: list[Claim] = []
    col = "collision rate, exact test"
    sec1 = "VI.A, Table I (0 % against 3.3–10 %)"
    if "proposed" in S:
        for letter, other, sec in (("a", "rl", sec1), ("b", "rule", sec1), ("c", "bc_rho", sec1),
                                   ("d", "rl_rho", "VI.A (RL+RHO is the ablation baseline of Fig. 6; no Table I row)")):
            if other in S:
                r, v, why = compare_rates(S["proposed"], S[other], -1)
                out.append(_row(f"1{letter}", f"the proposed method has significant advantages in terms of collision "
                                f"rate — against {LABELS[other]}", sec, col, S["proposed"], S[other], r, v, why))
        p = S["proposed"]
        out.append(safety_claim(p, adversarial))
        if "bc_rho" in S:
            r, _, _ = compare_means(p, S["bc_rho"], "return", 1, unit="")
            out.append(_row("3", "the proposed method has significant advantages in terms of cumulative reward",
                            "VI.A, Table I (415.04 against 337.78–378.91)", "—", p, S["bc_rho"], r, UNTESTABLE,
                            "every arrival scores ≈ 642 whatever its speed (exercise 1), so the return only restates "
                            "the collision and time-out rates of claim 1"))
    if {"rl", "proposed"} <= S.keys():
        r, v, why = compare_means(S["rl"], S["proposed"], "speed", 1)
        out.append(_row("4", "although the average speed [of the proposed method] is lower than that of RL",
                        "VI.A, Table I (12.94 against 9.33 m/s)", "average speed, Welch", S["rl"], S["proposed"],
                        r, v, why))
    for letter, other in (("a", "rule"), ("b", "bc_rho")):
        if {"rl", other} <= S.keys():
            r, v, why = compare_rates(S["rl"], S[other], 1)
            out.append(_row(f"5{letter}", f"the higher speed of RL comes at the expense of safety — RL collides more "
                            f"than {LABELS[other]}", "VI.A, Table I (10 % against 3.3 %, 6.6 %)", col, S["rl"],
                            S[other], r, v, why))
    if runs:
        out += _curve_claims(runs, S)
    if step0 is not None and bc_first is not None:
        out.append(_evolution_claim(step0, bc_first))
    if "proposed" in S and all(v is not None for v in S["proposed"].lambda_pedestrian):
        lam = list(S["proposed"].lambda_pedestrian)
        w = welch(lam, [0.5])
        bc = S.get("bc_rho")
        out.append(_row("9", "λ → 0 where the basic model performs well", "IV.C (a)",
                        "mean λ per seed in the pedestrian context against ½ (t-test), beside the basic model "
                        "alone (BC+RHO)", S["proposed"], None,
                        f"λ = {', '.join(f'{v:.2f}' for v in lam)}: t = {w.t:.1f}, p = {_p(w.p)}"
                        + (f"; BC+RHO {bc.k}/{bc.n} collisions, proposed {S['proposed'].k}/{S['proposed'].n}"
                           if bc else ""),
                        *_lambda_verdict(_sign(w.p, w.diff, -1), lam,
                                         bc is not None and bc.k / bc.n < S["proposed"].k / S["proposed"].n)))
    if eta:
        out.append(Claim("10", "the discretisation of the terminal target improves the consistency of the planned "
                         "trajectories", "I (contribution 2), IV.E", "—", eta["sample"], eta["result"], UNTESTABLE,
                         "every RHO method of the book discretises, and no run with a continuous target is shipped; "
                         "the measurements are the η section's"))
    return out


def safety_claim(p: Sample, adversarial: Sample | None = None) -> Claim:
    """Claim 2 on the proposed method's ``p`` (and its ``adversarial`` sample, if given). A guarantee is
    refuted by one collision, so any collision in either sample: **does not hold**. None: **holds** only
    where the adversarial variant, in which every pedestrian steps out at the worst moment the RHO's model
    allows, was driven too (a sample of ordinary episodes cannot show a guarantee: then **not separable at
    this sample**, with the Wilson bound of the rate)."""
    lo, hi = wilson(p.k, p.n)
    res = f"{p.k}/{p.n} collisions, {100 * p.k / p.n:.1f} % [Wilson {100 * lo:.1f}, {100 * hi:.1f}]"
    hit_seeds = sum(1 for c in p.collisions if c)
    if p.k:
        res += (f"; {hit_seeds} of {len(p.collisions)} seeds collide ({', '.join(map(str, p.collisions))}); at this "
                f"rate 0 in 30 runs has probability {(1 - p.k / p.n) ** 30:.2f}")
    if adversarial is not None:
        alo, ahi = wilson(adversarial.k, adversarial.n)
        res += (f"; adversarial variant: {adversarial.k}/{adversarial.n} collisions "
                f"[Wilson {100 * alo:.1f}, {100 * ahi:.1f}] %")
    size = p.size() + ("" if adversarial is None else f" + {adversarial.size()} adversarial")
    if p.k:
        seeds = "every training seed's policy collides" if hit_seeds == len(p.collisions) else \
            f"{hit_seeds} of {len(p.collisions)} training seeds' policies collide"
        k0 = PAPER_COLLISIONS_OF_30["proposed"]
        fits = fisher_p(k0, 30, p.k, p.n) >= ALPHA
        verdict, why = FAILS, (f"{seeds}; " + ("the paper's 0/30 is compatible with our rate (Fisher p ≥ 0.05), so "
                                                "it is the guarantee, not the paper's measurement, that fails"
                                                if fits else "the paper's 0/30 is not compatible with our rate"))
    elif adversarial is not None and adversarial.k:
        verdict, why = FAILS, ("no collision in the ordinary episodes, but collisions where every pedestrian "
                               "steps out at the worst moment the RHO's pedestrian model allows")
    elif adversarial is not None:
        verdict, why = HOLDS, ("no collision in the ordinary episodes, nor where every pedestrian steps out at "
                               "the worst moment the RHO's pedestrian model allows: safe inside that model, "
                               "which the guarantee states as its assumption")
    else:
        verdict, why = NOT_SEPARABLE, (f"no collision, but {p.n} ordinary episodes bound the rate only below "
                                       f"{100 * hi:.1f} %; a guarantee needs the adversarial variant")
    return Claim("2", "an actor approximator based on RHO ensures the system's safety", "Abstract, II, VII",
                 "any collision refutes a guarantee; Wilson interval of the rate", size, res, verdict, why)


def _lambda_verdict(sign: int, lam: list[float], basic_safer: bool) -> tuple[str, str]:
    """Claim 9's verdict and reason from the sign of λ − ½ (:func:`_sign`, claimed −1: below ½)."""
    where = " where the basic model alone is the safer driver" if basic_safer else " near pedestrians"
    if sign == -1:
        return FAILS, f"every seed leans on its own action (λ > ½){where}"
    if sign == 1:
        return HOLDS, f"every seed leans on the basic model (λ < ½){where}"
    return NOT_SEPARABLE, f"the seeds' mean λ ({min(lam):.2f}–{max(lam):.2f}) does not separate from ½"


def _ci90(x: list[float], y: list[float]) -> tuple[float, float]:
    from scipy import stats as sp

    w = welch(x, y)
    h = float(sp.t.ppf(0.95, w.df)) * abs(w.diff / w.t) if w.t and math.isfinite(w.t) else math.nan
    return (w.diff - h, w.diff + h)


def _curve_point(runs: dict, method: str, i: int) -> float:
    """The seeds' mean periodic-evaluation return at their ``i``-th common evaluation."""
    vals = [float(rec["curve"][i]["eval_return_mean"]) for rec in runs[method].values() if rec["curve"]]
    return sum(vals) / len(vals)


@dataclass(frozen=True)
class PaperRow:
    """One method's collisions in the paper's Table I: ``k`` of ``n`` runs, the Wilson 95 % interval
    ``ci95`` and Fisher's two-sided p against the proposed method's 0/30 (None for that row)."""

    method: str
    k: int
    n: int
    ci95: tuple[float, float]
    p_vs_proposed: float | None


def paper_rows(n: int = 30) -> list[PaperRow]:
    """The paper's Table I collision rates as counts of its ``n`` runs, with their intervals."""
    k0 = PAPER_COLLISIONS_OF_30["proposed"]
    return [PaperRow(m, k, n, tuple(wilson(k, n)), None if m == "proposed" else fisher_p(k0, n, k, n))
            for m, k in PAPER_COLLISIONS_OF_30.items()]


def claims_markdown(claims: list[Claim], rows: list[PaperRow] | None = None, paper: bool = True) -> list[str]:
    """The numbered claims table and (``paper``) the paper's own intervals, as markdown lines."""
    lines = ["| # | the paper's claim | section | our test | sample (seeds × episodes) | result | verdict |",
             "|---|---|---|---|---|---|---|"]
    for c in claims:
        lines.append(f"| {c.number} | {c.statement} | {c.section} | {c.test} | {c.sample} | {c.result} | "
                     f"**{c.verdict}**: {c.reason} |")
    if not paper:
        return lines
    rows = paper_rows() if rows is None else rows
    lines += ["", "The paper's own collision rates (Table I, 30 runs each) with Wilson 95 % intervals, and Fisher's "
              "two-sided test of each against the proposed method's 0/30:", "",
              "| method | collisions | Wilson 95 % | Fisher p against 0/30 |", "|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {LABELS[r.method]} | {r.k}/{r.n} | [{100 * r.ci95[0]:.1f}, {100 * r.ci95[1]:.1f}] % | "
                     + ("–" if r.p_vs_proposed is None else _p(r.p_vs_proposed)) + " |")
    return lines
