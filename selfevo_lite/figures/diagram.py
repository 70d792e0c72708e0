"""The method's architecture (the paper's Fig. 1, redrawn) as a matplotlib figure.

``draw_architecture()`` returns a ``matplotlib.figure.Figure``; ``python -m selfevo_lite architecture
--out FILE.png`` saves it. Boxes name the package module that implements each block.
"""

from __future__ import annotations

import matplotlib

matplotlib.use(matplotlib.get_backend() if matplotlib.get_backend().lower() != "macosx" else "Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import FancyArrowPatch, FancyBboxPatch  # noqa: E402

from selfevo_lite import manifest  # noqa: E402
from selfevo_lite.config import ArgumentParser, output_file  # noqa: E402

#: block name -> (x, y, width, height, face colour, text); axes units 0..16 × 0..9
BLOCKS: dict[str, tuple[float, float, float, float, str, str]] = {
    "env": (0.3, 3.4, 2.6, 1.8, "#dbe9f6", "environment\nhighway-env, 0.1 s\n(env.py)"),
    "state": (3.6, 6.6, 2.8, 1.6, "#eef5e1", "state s ∈ R²⁵⁹\nego 9 | navi 10 | lidar 240\n(state.py)"),
    "basic": (7.2, 6.6, 3.0, 1.6, "#fde9d9", "basic model (frozen)\ntransformer encoder, BC\nã = [v_f, d_f]  (basic_model.py)"),
    "actor": (7.2, 3.8, 3.0, 1.9, "#fff2cc", "SAC actor (MLP)\nraw ∈ [-1,1]⁴ → a, λ, η\n(agents.py)"),
    "critic": (7.2, 1.1, 3.0, 1.4, "#f2f2f2", "SAC critics Q(s, raw)\n(stable-baselines3)"),
    "mix": (10.9, 6.6, 2.4, 1.6, "#fff2cc", "policy mixing\na_mix = ã(1−λ) + aλ\n(mixing.py)"),
    "disc": (10.9, 3.9, 2.4, 1.7, "#e4dff0", "η discretisation\nn = ⌊κη+σ⌋, snap d_f\n(discretise.py)"),
    "rho": (14.0, 3.5, 1.9, 2.3, "#dbe9f6", "receding-horizon\noptimiser\nbicycle, quintic,\nobstacle bands\nIPOPT (rho/)"),
}

#: arrows: (from block, from side, to block, to side, label, connection style); sides are N/S/E/W or
#: corners NE/SE/SW/NW of a block's bounding box
ARROWS = [
    ("env", "N", "state", "W", "observe s", "arc3,rad=-0.3"),
    ("state", "E", "basic", "W", "s", "arc3,rad=0"),
    ("state", "S", "actor", "W", "s", "arc3,rad=0.3"),
    ("basic", "E", "mix", "W", "ã", "arc3,rad=0"),
    ("actor", "NE", "mix", "SW", "a, λ", "arc3,rad=0"),
    ("actor", "E", "disc", "W", "η", "arc3,rad=0"),
    ("mix", "S", "disc", "N", "a_mix", "arc3,rad=0"),
    ("disc", "E", "rho", "W", "[v_f,\nδf_closest]", "arc3,rad=0"),
    ("rho", "S", "env", "S", "u = [v, δ_f] for the decision period", "arc3,rad=-0.45"),
    ("env", "E", "critic", "W", "reward r", "arc3,rad=0.2"),
    ("critic", "N", "actor", "S", "policy gradient", "arc3,rad=0"),
]


def _anchor(name: str, side: str) -> tuple[float, float]:
    x, y, w, h = BLOCKS[name][:4]
    fx = {"W": 0.0, "E": 1.0}.get(side[-1], 0.5) if side not in ("N", "S") else 0.5
    fy = {"N": 1.0, "S": 0.0}.get(side[0], 0.5) if side not in ("E", "W") else 0.5
    return x + fx * w, y + fy * h


def draw_architecture(figsize: tuple[float, float] = (12.0, 6.8)):
    """Draw the closed loop of one decision step; returns the Figure."""
    fig, ax = plt.subplots(figsize=figsize)
    ax.set_xlim(0, 16.1)
    ax.set_ylim(-0.4, 9)
    ax.axis("off")
    for x, y, w, h, face, text in BLOCKS.values():
        ax.add_patch(FancyBboxPatch((x, y), w, h, boxstyle="round,pad=0.05,rounding_size=0.15",
                                    fc=face, ec="#333333", lw=1.2))
        ax.text(x + w / 2, y + h / 2, text, ha="center", va="center", fontsize=8.5)
    for a, sa, b, sb, label, style in ARROWS:
        (x0, y0), (x1, y1) = _anchor(a, sa), _anchor(b, sb)
        ax.add_patch(FancyArrowPatch((x0, y0), (x1, y1), connectionstyle=style, arrowstyle="-|>",
                                     mutation_scale=14, lw=1.3, color="#444444", shrinkA=2, shrinkB=2))
        if label:
            lx, ly = (x0 + x1) / 2, (y0 + y1) / 2
            if a == "rho":
                lx, ly = 8.5, 0.15
            elif a == "disc":
                ly += 0.75
            ax.text(lx, ly, label, ha="center", va="center", fontsize=8, color="#7a2e00",
                    bbox=dict(fc="white", ec="none", alpha=0.85, pad=0.5))
    ax.add_patch(FancyBboxPatch((6.9, 0.7), 9.1, 7.8, boxstyle="round,pad=0.05", fc="none",
                                ec="#999999", ls="--", lw=1))
    ax.text(11.4, 8.65, "actor approximator: SAC networks + frozen basic model + mixing + η + RHO (the RHO part is the SAC's environment wrapper)",
            ha="center", fontsize=8.5, color="#555555")
    ax.set_title("Safety-oriented self-learning: one decision step (after Yang et al., Fig. 1)", fontsize=11)
    fig.tight_layout()
    return fig


def cli_architecture(argv: list[str]) -> int:
    """Save the architecture diagram as a PNG."""
    p = ArgumentParser(prog="python -m selfevo_lite architecture", description=cli_architecture.__doc__)
    p.add_argument("--out", default="architecture.png", type=output_file, help="output PNG path (default: %(default)s)")
    p.add_argument("--force", action="store_true", help=manifest.FORCE_HELP)
    ns = p.parse_args(argv)
    manifest.refuse_unforced(ns.out, ns.force, "--out", "e.g. --out runs_local/architecture.png")
    fig = draw_architecture()
    ns.out.parent.mkdir(parents=True, exist_ok=True)
    with manifest.atomic_path(ns.out) as tmp:
        fig.savefig(tmp, dpi=120)
    print(ns.out)
    return 0
