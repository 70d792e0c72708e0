"""The table's and the learning-curve figure's computations on hand-built evaluation records and runs."""

import matplotlib.colors
import matplotlib.pyplot

from selfevo_lite.agents import LABELS
from selfevo_lite.figures import plots, results_table
from selfevo_lite.figures.figstyle import COLORS
from selfevo_lite.study.stats import summarise


def _episode(train_seed: int, i: int, ttc_lead, ttc_ped) -> dict:
    return {"seed": 1000 + i, "train_seed": train_seed, "return": 600.0, "avg_speed": 8.0, "crashed": False,
            "arrived": True, "decisions": 80, "wall_s": 1.0, "min_ttc_lead_s": ttc_lead, "min_ttc_pedestrian_s": ttc_ped}


def _ttc_results() -> dict:
    """rl_rho's records: training seed 0 with 35 episodes (6 never closing on a lead, one barely closing at
    5000 s, 23 at 2.5 s, then 5 at 4.0 s), seed 1 with 20 episodes at 4.0 s; no pedestrian TTC anywhere."""
    lead = [None] * 6 + [5000.0] + [2.5] * 23 + [4.0] * 5
    recs = [_episode(0, i, v, None) for i, v in enumerate(lead)] + [_episode(1, i, 4.0, None) for i in range(20)]
    return {"rl_rho": dict(summarise("rl_rho", recs), episode_records=recs)}


def _row(md: str, view: str, name: str) -> str:
    """The cell of the one method in row ``name`` of the table under the heading starting with ``view``."""
    section = md.split("## " + view, 1)[1].split("\n## ", 1)[0]
    line = next(ln for ln in section.splitlines() if ln.startswith(f"| {name}"))
    return line.split(" | ")[-1].rstrip(" |")


def test_ttc_rows_are_medians_over_the_views_episodes_with_the_share_defined():
    res = _ttc_results()
    md, data = results_table.results_table(res, {}, refs={})
    lead = "Min. TTC to the lead vehicle (s, median of episode minima; episodes with one)"
    ped = "Min. TTC to crossing pedestrians (s, median of episode minima; episodes with one)"
    # 30-run view: the first 30 episodes of seed 0: 24 with a lead TTC (23 × 2.5 s and one 5000 s); the mean
    # would be 210.73 s
    assert _row(md, "30-run view", lead) == "2.50 (80 %)"
    # full view: 49 of 55 episodes with one, 23 × 2.5 s, 25 × 4.0 s and the 5000 s: the median is 4.0 s
    assert _row(md, "Full view", lead) == "4.00 (89 %)"
    assert _row(md, "30-run view", ped) == "– (0 %)"
    t30 = data["views"]["first30"]["rl_rho"]["ttc_median"]["min_ttc_lead_s"]
    assert t30 == {"median": 2.5, "defined": 24, "episodes": 30, "share": 0.8}
    assert data["views"]["full"]["rl_rho"]["metrics"]["min_ttc_lead_s"]["mean"] > 100  # what the rows replaced


def test_median_of_minima_counts_only_episodes_that_recorded_the_field():
    eps = [{"min_ttc_lead_s": 3.0}, {"min_ttc_lead_s": None}, {"min_ttc_lead_s": 1.0}, {"min_ttc_lead_s": 1e4}, {}]
    assert results_table.median_of_minima(eps, "min_ttc_lead_s") == {"median": 3.0, "defined": 3, "episodes": 4, "share": 0.75}
    assert results_table.median_of_minima([{}, {}], "min_ttc_lead_s") == {"median": None, "defined": 0, "episodes": 0,
                                                                   "share": None}
    bare = [{k: v for k, v in _episode(0, 0, 1.0, 2.0).items() if not k.startswith("min_ttc")}]
    md, _ = results_table.results_table({"rule": dict(summarise("rule", bare), episode_records=bare)}, {}, refs={})
    assert _row(md, "Full view", "Min. TTC to the lead vehicle") == "–"  # evaluated before the field existed


def _runs(curves: dict[str, list[list[float]]], steps: list[int]) -> dict:
    """``load_runs``' shape: ``{method: {seed: {"curve": rows, "episodes": [], "run": {}}}}``, one list of
    evaluation returns per seed at ``steps`` (a seed's list may be longer when ``steps`` is)."""
    return {m: {s: {"curve": [{"step": st, "eval_return_mean": v} for st, v in zip(steps, vals)], "episodes": [],
                    "run": {}} for s, vals in enumerate(seeds)} for m, seeds in curves.items()}


def test_first_reach_step_compares_seed_means_with_the_references_last_common_step():
    steps = [0, 100, 200, 300]
    # rl_rho's seeds end at 600 and 620 at step 200 (their last common step; seed 1's 900 at 300 is alone)
    ref = [[500.0, 550.0, 600.0], [500.0, 560.0, 620.0, 900.0]]
    # proposed's seed means: 595, 605 (one seed above, the mean below 610), 610, 640
    runs = _runs({"rl_rho": ref, "proposed": [[590.0, 600.0, 620.0, 640.0], [600.0, 610.0, 600.0, 640.0]]}, steps)
    assert plots.first_reach_step(runs, "proposed", "rl_rho") == 200  # mean 610.0 ≥ 610.0 first at step 200
    never = _runs({"rl_rho": ref, "proposed": [[590.0, 600.0, 609.0, 609.5]]}, steps)
    assert plots.first_reach_step(never, "proposed", "rl_rho") is None
    assert plots.first_reach_step(_runs({"rl_rho": ref}, steps), "proposed", "rl_rho") is None
    assert plots.first_reach_step(_runs({"proposed": ref}, steps), "proposed", "rl_rho") is None


def test_first_reach_step_averages_a_window_of_evaluations_on_both_sides():
    steps = list(range(0, 800, 100))
    # rl_rho ends on one low evaluation (a collision in 5 episodes): its last point alone is 595, the mean
    # of its last 3 evaluations is 630
    ref = [[500.0, 550.0, 600.0, 620.0, 640.0, 650.0, 645.0, 595.0]]
    prop = [[642.0, 566.0, 642.0, 595.0, 642.0, 642.0, 642.0, 642.0]]
    runs = _runs({"rl_rho": ref, "proposed": prop}, steps)
    assert plots.first_reach_step(runs, "proposed", "rl_rho") == 0  # 642 ≥ 595 at the first evaluation
    # trailing means of 3: 616.7, 601, 626.3, 626.3, 642 (ending at step 600) ≥ 630 first at step 600
    assert plots.first_reach_step(runs, "proposed", "rl_rho", window=3) == 600
    # a window longer than the curves is cut to their 8 evaluations: 626.6 ≥ 600 once, at the last step
    assert plots.first_reach_step(runs, "proposed", "rl_rho", window=50) == 700


def test_learning_curve_marks_the_first_reach_on_both_panels_and_nothing_without_one():
    steps = [0, 100, 200, 300]
    runs = _runs({"rl_rho": [[500.0, 550.0, 600.0]], "proposed": [[590.0, 599.0, 620.0]]}, steps)

    def marks(r):
        fig = plots.fig_learning_curve(r, {}, refs={}, reach_window=1)
        out = [[ln for ln in a.get_lines() if ln.get_linestyle() == ":"] for a in fig.axes]
        labels = [ln.get_label() for lines in out for ln in lines]
        matplotlib.pyplot.close(fig)
        return out, labels

    out, labels = marks(runs)
    assert [len(lines) for lines in out] == [1, 1]
    for lines in out:
        assert list(lines[0].get_xdata()) == [200, 200]
        assert matplotlib.colors.same_color(lines[0].get_color(), COLORS["proposed"])
    assert labels[0].startswith(f"{LABELS['proposed']} reaches {LABELS['rl_rho']}'s final return at 200 decisions")
    assert "says nothing of learning efficiency" in labels[0]  # the legend says what the mark means here
    fig = plots.fig_learning_curve(runs, {}, refs={})  # the headline figure: no mark
    assert not [ln for a in fig.axes for ln in a.get_lines() if ln.get_linestyle() == ":"]
    matplotlib.pyplot.close(fig)
    never = _runs({"rl_rho": [[500.0, 550.0, 600.0]], "proposed": [[590.0, 595.0, 599.0]]}, steps)
    assert marks(never)[0] == [[], []]
    assert marks(_runs({"proposed": [[590.0, 605.0, 620.0]]}, steps))[0] == [[], []]


def test_agreement_separates_only_intervals_that_do_not_overlap_and_refuses_other_episodes():
    import copy
    import json

    import pytest

    from selfevo_lite import paths

    a = json.loads((paths.RESULTS / "eval_calibrated_proposed_fast.json").read_text())
    same = results_table.agreement(a, a)
    assert same["same"] and {r["key"] for r in same["rows"]} == {k for k, *_ in results_table.AGREEMENT_METRICS}
    b = copy.deepcopy(a)
    b["collision_rate"], b["collision_ci95"] = 0.4, [0.31, 0.5]  # wholly above a's 2.2–11.2 %
    b["avg_speed"]["mean"] = a["avg_speed"]["mean"] + 0.1  # inside a's interval
    rows = {r["key"]: r for r in results_table.agreement(a, b)["rows"]}
    assert rows["collision_rate"]["separation"] == -1 and rows["avg_speed"]["separation"] == 0
    assert not results_table.agreement(a, b)["same"]
    with pytest.raises(ValueError, match="not the same episodes"):
        results_table.agreement(a, dict(b, seed=2000))


def test_rolling_episodes_is_a_moving_mean_ending_at_each_windows_last_episode():
    eps = [{"end_step": 10 * (i + 1), "crashed": int(i % 2 == 0)} for i in range(6)]  # 1 0 1 0 1 0
    x, y = plots.rolling_episodes(eps, "crashed", window=2)
    assert list(x) == [20.0, 30.0, 40.0, 50.0, 60.0] and list(y) == [0.5] * 5
    x, y = plots.rolling_episodes(eps, "crashed", window=3)
    assert list(x) == [30.0, 40.0, 50.0, 60.0] and [round(v, 6) for v in y] == [0.666667, 0.333333, 0.666667, 0.333333]
    assert [len(v) for v in plots.rolling_episodes(eps, "crashed", window=7)] == [0, 0]


def test_run_pairs_draw_only_the_runs_present_in_both_roots():
    eps = [{"end_step": 10 * (i + 1), "crashed": 0, "avg_speed": 8.0} for i in range(5)]
    run = {"episodes": eps, "curve": [], "run": {}}
    fast = {"rl": {0: run, 1: run}, "proposed": {0: run}}
    default = {"rl": {0: run}, "rl_rho": {0: run}}
    fig = plots.fig_run_pairs(fast, default, window=2)
    for ax in fig.axes:
        lines = ax.get_lines()
        assert [ln.get_linestyle() for ln in lines] == ["--", "-"]  # rl seed 0 only: fast dashed, default solid
        assert all(matplotlib.colors.same_color(ln.get_color(), COLORS["rl"]) for ln in lines)
    matplotlib.pyplot.close(fig)
    fig = plots.fig_run_pairs({"proposed": {0: run}}, default, window=2)
    assert [len(ax.get_lines()) for ax in fig.axes] == [0, 0]
    matplotlib.pyplot.close(fig)


def test_training_paths_draw_one_line_per_run_in_its_style():
    eps = [{"end_step": 10 * (i + 1), "crashed": i % 2, "avg_speed": 8.0 + i} for i in range(5)]
    fig = plots.fig_training_paths([("seed 0", eps, "-", "C0"), ("seed 1", eps[:3], ":", "C1")], window=2)
    for ax in fig.axes:
        lines = ax.get_lines()
        assert [ln.get_linestyle() for ln in lines] == ["-", ":"]
        assert [len(ln.get_xdata()) for ln in lines] == [4, 2]  # len(episodes) − window + 1
    assert list(fig.axes[1].get_lines()[0].get_ydata()) == [8.5, 9.5, 10.5, 11.5]
    assert [t.get_text() for t in fig.axes[0].get_legend().get_texts()] == ["seed 0", "seed 1"]
    matplotlib.pyplot.close(fig)
    fig = plots.fig_training_paths([], empty="nothing here")
    assert [t.get_text() for t in fig.axes[0].texts] == ["nothing here"]
    matplotlib.pyplot.close(fig)


def test_learning_curve_reference_lines_are_the_tables_means():
    """BC+RHO's and the rule driver's lines sit at their mean return over the table's episodes."""
    steps = [0, 100]
    runs = _runs({"proposed": [[600.0, 620.0]]}, steps)
    ref = {"bc_rho": {"cumulative_reward": {"mean": 642.3}, "episodes_total": 300},
           "rule": {"cumulative_reward": {"mean": 631.9}, "episodes_total": 300}}
    fig = plots.fig_learning_curve(runs, {}, refs=ref)
    lines = {ln.get_label(): ln.get_ydata()[0] for ln in fig.axes[0].get_lines() if ln.get_linestyle() == "--"}
    matplotlib.pyplot.close(fig)
    assert lines == {f"{LABELS['bc_rho']} (mean of the table's 300 episodes)": 642.3,
                     f"{LABELS['rule']} (mean of the table's 300 episodes)": 631.9}
