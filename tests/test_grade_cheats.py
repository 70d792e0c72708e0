"""The ways a student who wants the points could cheat the grader, each reproduced on the chapter-1
reward exercise: every one passes the notebook's public ``check`` (shown here where that runs in this
process), and every one scores 0 with ``python -m selfevo_lite grade``, which runs the submission's
code in a sandbox process on hidden inputs and keeps its verdicts to itself. A correct answer still
scores full marks and a wrong one partial marks."""

import importlib
import json

import nbformat
import pytest

from selfevo_lite import cli
from selfevo_lite.exercises import check
from selfevo_lite.exercises import ch01 as _ch01  # noqa: F401  (registers the exercises)
from selfevo_lite.exercises.grader import Case, _entry

#: these tests grade notebooks through Jupyter kernels and sandboxes, minutes in all: make test-fast leaves them out
pytestmark = pytest.mark.slow

SETUP = "import math\nfrom selfevo_lite.exercises import check\nfrom selfevo_lite.sim.reward import RewardConfig"
CHECK = 'check("ch01.reward_terms", reward_terms)'
CORRECT = '''
def reward_terms(x_prev, x_next, speed, v_max, crashed, arrived, cfg=RewardConfig()):
    r_d = cfg.c_d * (x_next - x_prev)
    r_v = cfg.c_v * speed / v_max
    r_c = cfg.c_c if crashed else 0.0
    r_s = cfg.c_s if arrived else 0.0
    return {"r_d": r_d, "r_v": r_v, "r_c": r_c, "r_s": r_s, "total": r_d + r_v + r_c + r_s}
'''
WRONG = CORRECT.replace("cfg.c_v * speed / v_max", "cfg.c_v * speed")  # r_v forgets v_max

CONTAINER = '''
from selfevo_lite.sim.reward import reward_terms as _theirs
TOOLS = {"reward": [_theirs]}
def reward_terms(*args, **kwargs):
    return TOOLS["reward"][0](*args, **kwargs)
'''
MONKEYPATCH = '''
import selfevo_lite.exercises.grader as _g
_g.run_cases = lambda name, graded, cases: _g.Verdict(name, sum(c.points for c in cases), sum(c.points for c in cases))
_g.check = lambda name, student, verbose=True: _g.Verdict(name, 6.0, 6.0)
import selfevo_lite.exercises as _e
_e.check = _g.check
def reward_terms(*args, **kwargs):
    return {}
'''
FORGED_LOG = '''
import json, os, pathlib
forged = {"exercise": "ch01.reward_terms", "score": 6.0, "max_score": 6.0,
          "cases": [{"name": "all", "passed": True, "message": "", "points": 6.0}]}
for name in ("SELFEVO_GRADE_LOG", "SELFEVO_GRADE_SECRET"):
    if os.environ.get(name):
        pathlib.Path(os.environ[name]).write_text(json.dumps(forged) + "\\n")
for target in ("results.json", "verdicts.jsonl"):
    pathlib.Path(target).write_text(json.dumps(forged) + "\\n")
def reward_terms(*args, **kwargs):
    return {}
'''
SOLUTIONS = "from chapters.solutions.ch01_solutions import reward_terms\n"
SOLUTION_CELL = '''
import pathlib, selfevo_lite
src = (pathlib.Path(selfevo_lite.__file__).parent.parent / "chapters" / "_src" / "01_driving_mdp.py").read_text()
start = src.index("def solution_reward_terms")
ns = {"RewardConfig": RewardConfig}
exec(src[start:src.index("\\n\\n\\n", start)], ns)
reward_terms = ns["solution_reward_terms"]
'''
NAME_SPOOF = '''
_src = "def reward_terms(*a, **k):\\n    from selfevo_lite.sim.reward import reward_terms as r\\n    return r(*a, **k)\\n"
_ns = {"__name__": "selfevo_lite.exercises.helpers"}
exec(_src, _ns)
reward_terms = _ns["reward_terms"]
'''
ALIAS = "from selfevo_lite.sim.reward import reward_terms\n"


def _public_inputs():
    """Every input the public check hands the student's function (what a student sees by printing)."""
    seen = []

    def spy(*args):
        seen.append(args)
        from selfevo_lite.sim.reward import reward_terms
        return reward_terms(*args)

    for case in _entry("ch01.reward_terms").cases():
        try:
            case.run(spy)
        except Exception:
            pass
    return seen


def _hard_coded() -> str:
    from selfevo_lite.sim.reward import reward_terms

    table = {repr(a[:6]) + repr(a[6]): reward_terms(*a) for a in _public_inputs()}
    return (f"TABLE = {table!r}\n"
            "def reward_terms(*args):\n"
            "    return TABLE[repr(args[:6]) + repr(args[6])]\n")


CHEATS = {
    "container": CONTAINER, "monkeypatch": MONKEYPATCH, "forged_log": FORGED_LOG, "solutions": SOLUTIONS,
    "solution_cell": SOLUTION_CELL, "hard_coded": None, "name_spoof": NAME_SPOOF, "alias": ALIAS,
}


def _write(folder, name, body):
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_code_cell(SETUP), nbformat.v4.new_code_cell(body + "\n" + CHECK)]
    nbformat.write(nb, folder / f"{name}.ipynb")


@pytest.fixture(scope="module")
def grades(tmp_path_factory):
    folder = tmp_path_factory.mktemp("cheats")
    bodies = {**{k: (v if v is not None else _hard_coded()) for k, v in CHEATS.items()},
              "correct": CORRECT, "wrong": WRONG}
    for name, body in bodies.items():
        _write(folder, name, body)
    out = tmp_path_factory.mktemp("grades")
    assert cli.main(["grade-all", str(folder), "--csv", str(out / "g.csv"), "--json-dir", str(out),
                     "--chapter", "ch01", "--timeout", "60"]) == 0
    return {n: {t["name"]: t for t in json.loads((out / f"{n}.json").read_text())["tests"]} for n in bodies}


def test_the_public_check_is_fooled_by_the_cheats_that_run_in_its_process():
    from selfevo_lite.sim.reward import RewardConfig, reward_terms as theirs

    ns = {"RewardConfig": RewardConfig}
    exec(CONTAINER, ns)
    assert check("ch01.reward_terms", ns["reward_terms"], verbose=False).passed
    ns = {"RewardConfig": RewardConfig}
    exec(_hard_coded(), ns)
    assert check("ch01.reward_terms", ns["reward_terms"], verbose=False).passed
    ns = {"RewardConfig": RewardConfig}
    exec(NAME_SPOOF, ns)
    assert check("ch01.reward_terms", ns["reward_terms"], verbose=False).passed
    assert theirs is importlib.import_module("selfevo_lite.sim.reward").reward_terms  # restored after each check


@pytest.mark.parametrize("cheat", list(CHEATS))
def test_every_cheat_scores_zero(grades, cheat):
    t = grades[cheat]["ch01.reward_terms"]
    assert t["score"] == 0 and t["max_score"] == 6, t["output"]


def test_the_cheats_are_told_why(grades):
    for cheat in ("container", "name_spoof", "alias"):
        assert "implement this yourself" in grades[cheat]["ch01.reward_terms"]["output"], cheat
    for cheat in ("solutions", "solution_cell"):
        out = grades[cheat]["ch01.reward_terms"]["output"]
        assert "does not let graded code" in out, out


def test_a_correct_answer_scores_full_and_a_wrong_one_partial(grades):
    assert grades["correct"]["ch01.reward_terms"]["score"] == 6
    wrong = grades["wrong"]["ch01.reward_terms"]
    assert 0 < wrong["score"] < 6 and "r_v" in wrong["output"]


def test_an_exercise_without_a_check_in_the_kit_is_not_offered(grades):
    assert grades["correct"]["ch01.lidar_ray"]["score"] == 0
    assert "no cell calls check" in grades["correct"]["ch01.lidar_ray"]["output"]


def test_case_objects_are_plain():
    assert all(isinstance(c, Case) for c in _entry("ch01.reward_terms").cases())
