"""``python -m selfevo_lite grade`` / ``grade-all``: tiny synthetic student notebooks on the two cheap chapter-1
exercises, executed headless, graded to the expected scores; every exercise a submission did not reach
gets a "not graded: …" line and 0 points, and the grader itself never fails."""

import csv
import json

import nbformat
import pytest

from selfevo_lite import cli
from selfevo_lite.exercises.grader import list_exercises

#: these tests grade notebooks through Jupyter kernels and sandboxes, minutes in all: make test-fast leaves them out
pytestmark = pytest.mark.slow

REWARD_OK = '''
def reward_terms(x_prev, x_next, speed, v_max, crashed, arrived, cfg=RewardConfig()):
    r_d = cfg.c_d * (x_next - x_prev)
    r_v = cfg.c_v * speed / v_max
    r_c = cfg.c_c if crashed else 0.0
    r_s = cfg.c_s if arrived else 0.0
    return {"r_d": r_d, "r_v": r_v, "r_c": r_c, "r_s": r_s, "total": r_d + r_v + r_c + r_s}
'''
REWARD_HARD_CODED = '''
def reward_terms(x_prev, x_next, speed, v_max, crashed, arrived, cfg=RewardConfig()):
    r_d, r_v = 1.5 * (x_next - x_prev), 0.5 * speed / v_max   # the book's default coefficients, typed in
    r_c, r_s = (-5.0 if crashed else 0.0), (10.0 if arrived else 0.0)
    return {"r_d": r_d, "r_v": r_v, "r_c": r_c, "r_s": r_s, "total": r_d + r_v + r_c + r_s}
'''
RAY_OK = '''
def ray_index(ego_x, ego_y, ego_heading, px, py):
    angle = math.atan2(py - ego_y, px - ego_x) - ego_heading
    return int(round((angle % (2 * math.pi)) / (2 * math.pi / 240))) % 240
'''
RAY_SHORTCUT = '''
from selfevo_lite.sim.state import ray_index_of_point as ray_index
'''
SETUP = "import math\nfrom selfevo_lite.exercises import check\nfrom selfevo_lite.sim.reward import RewardConfig"
CHECK_REWARD = 'check("ch01.reward_terms", reward_terms)'
CHECK_RAY = 'check("ch01.lidar_ray", ray_index)'

SUBMISSIONS = {
    "correct": [SETUP, REWARD_OK + CHECK_REWARD, RAY_OK + CHECK_RAY],
    "partial": [SETUP, REWARD_HARD_CODED + CHECK_REWARD, RAY_SHORTCUT + CHECK_RAY],
    "crashing": [SETUP, REWARD_OK + "reward_terms(0, 1, 2, 20, False, False, cfg=RewardConfg())\n" + CHECK_REWARD,
                 RAY_OK + CHECK_RAY],
    "kernel_dies": [SETUP, REWARD_OK + CHECK_REWARD, "import os\nos._exit(3)", RAY_OK + CHECK_RAY],
    "deleted_cell": [SETUP, REWARD_OK + CHECK_REWARD],
}
ENDLESS_LOOP = [SETUP, REWARD_OK + CHECK_REWARD, "while True:\n    pass", RAY_OK + CHECK_RAY]
POINTS = {n: list_exercises("ch01")[n].points for n in ("ch01.lidar_ray", "ch01.reward_terms")}
EXPECTED = {  # (reward_terms, lidar_ray)
    "correct": (6, 5), "partial": (5, 0), "crashing": (0, 5), "kernel_dies": (6, 0), "deleted_cell": (6, 0),
}
TIMEOUT_S = "60"  # per cell, generous: each cell here needs about a second
LOOP_TIMEOUT_S = "3"  # the endless loop is stopped after this


def _write(folder, name, cells):
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_markdown_cell(f"# {name}")] + [nbformat.v4.new_code_cell(c) for c in cells]
    path = folder / f"{name}.ipynb"
    nbformat.write(nb, path)
    return path


@pytest.fixture(scope="module")
def graded(tmp_path_factory):
    """Every synthetic submission graded once by grade-all (CSV + one results.json each)."""
    folder = tmp_path_factory.mktemp("submissions")
    for name, cells in SUBMISSIONS.items():
        _write(folder, name, cells)
    out = tmp_path_factory.mktemp("grades")
    assert cli.main(["grade-all", str(folder), "--csv", str(out / "grades.csv"), "--json-dir", str(out / "json"),
                     "--timeout", TIMEOUT_S]) == 0
    rows = {r["submission"]: r for r in csv.DictReader(open(out / "grades.csv"))}
    results = {name: json.loads((out / "json" / f"{name}.json").read_text()) for name in SUBMISSIONS}
    return rows, results


def _tests(result):
    return {t["name"]: t for t in result["tests"]}


@pytest.mark.parametrize("name", list(SUBMISSIONS))
def test_each_submission_gets_its_expected_scores(graded, name):
    rows, results = graded
    want_reward, want_ray = EXPECTED[name]
    res = results[name]
    tests = _tests(res)
    assert set(tests) == {"ch01.reward_terms", "ch01.lidar_ray"}
    assert (tests["ch01.reward_terms"]["score"], tests["ch01.lidar_ray"]["score"]) == (want_reward, want_ray)
    assert res["score"] == want_reward + want_ray and res["extra_data"]["max_score"] == sum(POINTS.values())
    assert all(t["max_score"] == POINTS[n] for n, t in tests.items())
    row = rows[f"{name}.ipynb"]
    assert (float(row["ch01.reward_terms"]), float(row["ch01.lidar_ray"]), float(row["total"])) == (
        want_reward, want_ray, want_reward + want_ray)
    assert float(row["max_total"]) == sum(POINTS.values())


def test_gradescope_results_follow_the_schema(graded):
    _, results = graded
    res = results["correct"]
    assert isinstance(res["execution_time"], int) and res["execution_time"] >= 0
    for i, t in enumerate(res["tests"], 1):
        assert set(t) == {"name", "number", "score", "max_score", "status", "output"}
        assert t["status"] == "passed" and t["number"] == str(i) and "[pass]" in t["output"]
    assert _tests(results["partial"])["ch01.reward_terms"]["status"] == "failed"


def test_the_verdicts_keep_the_checkers_messages(graded):
    _, results = graded
    partial = _tests(results["partial"])
    assert "[FAIL] coefficients come from cfg" in partial["ch01.reward_terms"]["output"]
    assert "implement this yourself" in partial["ch01.lidar_ray"]["output"]


def test_what_was_not_reached_says_why(graded):
    _, results = graded
    crash = _tests(results["crashing"])["ch01.reward_terms"]["output"]
    assert crash.startswith("not graded: cell 3, which checks it, raised NameError") and "RewardConfg" in crash
    died = _tests(results["kernel_dies"])["ch01.lidar_ray"]["output"]
    assert died.startswith("not graded: execution stopped: the kernel died in cell 4") and "cell 5" in died
    deleted = _tests(results["deleted_cell"])["ch01.lidar_ray"]["output"]
    assert deleted.startswith('not graded: no cell calls check("ch01.lidar_ray"') and "deleted" in deleted


def test_grade_stops_an_endless_loop_and_writes_results_json(tmp_path, capsys):
    sub = _write(tmp_path, "endless_loop", ENDLESS_LOOP)
    out = tmp_path / "results.json"
    assert cli.main(["grade", str(sub), "--out", str(out), "--timeout", LOOP_TIMEOUT_S]) == 0
    res = json.loads(out.read_text())
    assert res["score"] == 6 and [(t["name"], t["score"]) for t in res["tests"]] == [
        ("ch01.lidar_ray", 0), ("ch01.reward_terms", 6)]
    loop = res["tests"][0]["output"]
    assert loop.startswith("not graded: execution stopped: cell 4") and f"longer than {LOOP_TIMEOUT_S} s" in loop
    assert "endless loop" in loop and "before this exercise's check in cell 5" in loop
    assert "endless loop" in res["output"]
    printed = capsys.readouterr().out
    assert "total" in printed and "6/11" in printed and "wrote" in printed


def test_chapters_are_inferred_from_checks_and_the_file_name(tmp_path):
    from selfevo_lite.exercises.submission import exercises_of, inferred_chapters, read_notebook

    nb = read_notebook(_write(tmp_path, "03_mixing", [SETUP, CHECK_RAY]))
    assert inferred_chapters(nb, tmp_path / "03_mixing.ipynb") == {"ch01", "ch03"}
    assert set(exercises_of({"ch01"})) == {"ch01.reward_terms", "ch01.lidar_ray"} and exercises_of({"ch99"}) == {}


def _one_error_line(capsys, text):
    cap = capsys.readouterr()
    assert cap.err.startswith("error: ") and cap.err.count("\n") == 1 and text in cap.err and not cap.out, cap


def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys):
    assert cli.main(["grade", str(tmp_path / "missing.ipynb")]) == 2
    _one_error_line(capsys, "no such file")
    (tmp_path / "broken.ipynb").write_text("{not json")
    assert cli.main(["grade", str(tmp_path / "broken.ipynb")]) == 2
    _one_error_line(capsys, "not a readable Jupyter notebook")
    _write(tmp_path, "essay", ["print('no exercises here')"])
    assert cli.main(["grade", str(tmp_path / "essay.ipynb")]) == 2
    _one_error_line(capsys, "pass --chapter")
    assert cli.main(["grade", str(tmp_path / "essay.ipynb"), "--chapter", "chapter1"]) == 2
    _one_error_line(capsys, "expected chapter ids like ch01")
    assert cli.main(["grade-all", str(tmp_path / "nowhere"), "--csv", str(tmp_path / "g.csv")]) == 2
    _one_error_line(capsys, "not a folder")
    assert not list(tmp_path.glob("*.json")) and not (tmp_path / "g.csv").exists()


# ------------------------------------------------------------------------- every outcome a grade or a stop
def _results(path):
    res = json.loads(path.read_text())
    assert set(res) >= {"score", "output", "tests"} and res["score"] == 0
    return res


def test_a_missing_or_unreadable_submission_still_gets_results_json(tmp_path, capsys):
    out = tmp_path / "results.json"
    assert cli.main(["grade", str(tmp_path / "01_missing.ipynb"), "--out", str(out)]) == 2
    res = _results(out)
    assert "no such file" in res["output"] and {t["name"] for t in res["tests"]} == set(POINTS)
    assert all(t["score"] == 0 and "not graded" in t["output"] for t in res["tests"])
    assert capsys.readouterr().err.startswith("error: ")
    (tmp_path / "01_broken.ipynb").write_text("{not json")
    assert cli.main(["grade", str(tmp_path / "01_broken.ipynb"), "--out", str(out)]) == 2
    assert "not a readable Jupyter notebook" in _results(out)["output"]


def test_a_submission_folder_must_hold_exactly_one_notebook(tmp_path, capsys):
    upload, out = tmp_path / "submission", tmp_path / "results.json"
    upload.mkdir()
    assert cli.main(["grade", str(upload), "--out", str(out), "--chapter", "ch01"]) == 2
    assert "no Jupyter notebook" in _results(out)["output"]
    _write(upload, "01_mine", [SETUP])
    _write(upload, "01_copy", [SETUP])
    assert cli.main(["grade", str(upload), "--out", str(out), "--chapter", "ch01"]) == 2
    res = _results(out)
    assert "2 notebooks uploaded" in res["output"] and "upload exactly one" in res["output"]
    assert {t["name"] for t in res["tests"]} == set(POINTS) and "error:" in capsys.readouterr().err


def _interrupt_when_looping(tmp_path, argv):
    """Run ``python -m selfevo_lite ARGV`` in its own session, press Ctrl-C (SIGINT to the whole process
    group, as a terminal does) once a submission's endless loop has started; the exit status and stderr."""
    import os
    import signal
    import subprocess
    import sys

    marker = tmp_path / "looping"
    # SIGINT at its default, as a terminal's process has it (a background job of a shell starts with it ignored)
    proc = subprocess.Popen([sys.executable, "-m", "selfevo_lite", *argv], cwd=tmp_path, start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "LOOP_MARKER": str(marker)},
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        while not marker.exists():
            assert proc.poll() is None, proc.communicate()
            import time
            time.sleep(0.2)
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    return proc.returncode, err


LOOPING = "import os, pathlib\npathlib.Path(os.environ['LOOP_MARKER']).touch()\nwhile True:\n    pass"


def test_ctrl_c_stops_grade_with_130_and_no_results(tmp_path):
    sub = _write(tmp_path, "01_looping", [SETUP, REWARD_OK + CHECK_REWARD, LOOPING, RAY_OK + CHECK_RAY])
    out = tmp_path / "results.json"
    rc, err = _interrupt_when_looping(tmp_path, ["grade", str(sub), "--out", str(out), "--timeout", "120"])
    assert rc == 130 and "interrupted" in err and not out.exists()
    assert not list(tmp_path.glob("*.part"))


def test_ctrl_c_stops_grade_all_with_130_and_no_table(tmp_path):
    folder = tmp_path / "subs"
    folder.mkdir()
    _write(folder, "a_done", [SETUP, REWARD_OK + CHECK_REWARD])
    _write(folder, "b_looping", [SETUP, LOOPING])
    table, jdir = tmp_path / "grades.csv", tmp_path / "json"
    rc, err = _interrupt_when_looping(tmp_path, ["grade-all", str(folder), "--csv", str(table), "--json-dir",
                                                 str(jdir), "--timeout", "120", "--chapter", "ch01"])
    assert rc == 130 and "interrupted" in err and "not written" in err and not table.exists()
    assert sorted(p.name for p in jdir.iterdir()) == ["a_done.json"]  # the finished grade, complete


def test_a_check_named_in_a_docstring_is_not_the_check_cell():
    from selfevo_lite.exercises.submission import _check_cells

    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_code_cell('"""use: check("ch01.reward_terms", reward_terms)"""\nimport math'),
                nbformat.v4.new_code_cell("# check(\"ch01.lidar_ray\", ray_index) below\n" + RAY_OK),
                nbformat.v4.new_code_cell(CHECK_RAY + "\n" + CHECK_REWARD)]
    assert _check_cells(nb) == {"ch01.reward_terms": 2, "ch01.lidar_ray": 2}


def test_a_file_uploaded_beside_the_notebook_changes_the_hidden_inputs(tmp_path):
    from selfevo_lite.exercises.submission import submission_seed

    nb = tmp_path / "01_hw.ipynb"
    nb.write_text("{}")
    table = tmp_path / "answers.json"
    table.write_text("[1]")
    first = submission_seed(nb, "s", (nb, table))
    table.write_text("[2]")
    assert submission_seed(nb, "s", (nb, table)) != first
    assert submission_seed(nb, "s") == submission_seed(nb, "s", (nb,)) != submission_seed(nb, "t")
