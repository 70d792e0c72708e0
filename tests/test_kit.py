"""The course kit: ``student-pack`` writes what students get (no solutions, no chapter sources, no answer
keys), ``autograder`` writes a Gradescope zip that grades from the zip alone. The zip is unpacked in a
clean folder and its ``run_autograder`` grades a correct, a wrong and a blank notebook there (with this
machine's Python standing in for the virtual environment ``setup.sh`` would install from the package
index)."""

import json
import os
import re
import stat
import subprocess
import sys
import zipfile
from pathlib import Path

import nbformat
import pytest

from selfevo_lite import cli
from selfevo_lite.exercises import kit
from selfevo_lite.exercises.grader import list_exercises

ROOT = Path(__file__).resolve().parent.parent
SETUP = "import math\nfrom selfevo_lite.exercises import check"
SOLUTIONS = (ROOT / "chapters" / "solutions" / "ch01_solutions.py").read_text()
CHECKS = 'check("ch01.reward_terms", reward_terms)\ncheck("ch01.lidar_ray", ray_index)'
NOTEBOOKS = {
    "correct": [SETUP, SOLUTIONS, CHECKS],
    "wrong": [SETUP, SOLUTIONS.replace("cfg.c_v * speed / v_max", "cfg.c_v * speed")
              .replace("- ego_heading", "+ ego_heading"), CHECKS],
    "blank": [],
}
POINTS = {n: info.points for n, info in list_exercises("ch01").items()}


@pytest.fixture(scope="module")
def pack(tmp_path_factory):
    out = tmp_path_factory.mktemp("pack") / "student"
    assert cli.main(["student-pack", str(out)]) == 0
    return out


def test_the_pack_holds_the_student_notebooks_the_package_and_the_data(pack):
    assert sorted(p.name for p in (pack / "chapters").glob("*.ipynb")) == sorted(
        p.name for p in (ROOT / "chapters").glob("[0-9][0-9]_*.ipynb"))
    assert (pack / "selfevo_lite" / "exercises" / "grader.py").is_file()
    assert (pack / "data" / "MANIFEST").is_file() and (pack / "pyproject.toml").is_file()
    env = {**os.environ, "PYTHONPATH": str(pack), "SELFEVO_DATA": str(pack / "data")}
    done = subprocess.run([sys.executable, "-m", "selfevo_lite", "verify-data"], cwd=pack, env=env,
                          capture_output=True, text=True)
    assert done.returncode == 0 and "data/MANIFEST: ok" in done.stdout, done.stdout + done.stderr


def test_no_solution_travels_with_the_pack(pack):
    assert not (pack / "chapters" / "solutions").exists() and not (pack / "chapters" / "_src").exists()
    assert not (pack / kit.ANSWER_KEY).exists()
    assert kit.leaks(pack) == []
    for p in pack.rglob("*"):
        if p.is_file() and p.suffix in (".py", ".ipynb", ".md"):
            text = p.read_text(encoding="utf-8")
            assert not re.search(r"def solution_\w+", text), p
            assert '"solution"' not in text or p.suffix != ".ipynb", p
    env = {**os.environ, "PYTHONPATH": str(pack)}
    done = subprocess.run([sys.executable, "-c", "import chapters.solutions.ch01_solutions"], cwd=pack, env=env,
                          capture_output=True, text=True)
    assert done.returncode != 0


def test_in_the_pack_an_open_exercise_practises_without_its_answer_key(pack):
    code = ("from selfevo_lite.exercises import check\n"
            "v = check('ch08.kerb_rule', lambda v, dx, dy: v, verbose=False)\n"
            "print(v.score, v.max_score)\nprint(v.report())\n")
    env = {**os.environ, "PYTHONPATH": str(pack), "SELFEVO_DATA": str(pack / "data")}
    done = subprocess.run([sys.executable, "-c", code], cwd=pack, env=env, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines()[0] == "2.0 5.0" and "checked when graded" in done.stdout, done.stdout


def test_a_solution_cell_in_a_pack_is_found(tmp_path):
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_code_cell("def solution_mix(a, b, lam):\n    return a")]
    tagged = nbformat.v4.new_code_cell("x = 1")
    tagged.metadata["tags"] = ["solution"]
    nb.cells.append(tagged)
    (tmp_path / "chapters").mkdir()
    nbformat.write(nb, tmp_path / "chapters" / "03_mixed_sac.ipynb")
    problems = kit.leaks(tmp_path)
    assert len(problems) == 2 and "solution_" in problems[0] and "tagged" in problems[1], problems


def test_an_existing_output_is_not_overwritten_without_force(tmp_path, capsys):
    out = tmp_path / "pack"
    out.mkdir()
    (out / "mine.txt").write_text("keep")
    assert cli.main(["student-pack", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:") and "--force" in err[0]
    assert [p.name for p in out.iterdir()] == ["mine.txt"]
    zipped = tmp_path / "kit.zip"
    zipped.write_text("not mine to replace")
    assert cli.main(["autograder", str(zipped)]) == 2
    assert zipped.read_text() == "not mine to replace"
    assert "--force" in capsys.readouterr().err


@pytest.mark.parametrize("argv", [["autograder", "kit.tar"], ["autograder", "k.zip", "--chapter", "ch99"],
                                  ["autograder", "k.zip", "--chapter", "one"],
                                  ["autograder", "no/such/folder/k.zip"], ["student-pack"]])
def test_bad_input_is_one_error_line_and_nothing_written(tmp_path, capsys, monkeypatch, argv):
    monkeypatch.chdir(tmp_path)
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:"), err
    assert list(tmp_path.iterdir()) == []


@pytest.fixture(scope="module")
def kit_dir(tmp_path_factory):
    """The autograder zip, unpacked where Gradescope puts it (``source/``) in a clean folder."""
    zipped = tmp_path_factory.mktemp("zip") / "autograder.zip"
    assert cli.main(["autograder", str(zipped), "--chapter", "ch01"]) == 0
    source = tmp_path_factory.mktemp("clean") / "source"
    with zipfile.ZipFile(zipped) as z:
        z.extractall(source)
        modes = {i.filename: i.external_attr >> 16 for i in z.infolist()}
    for name in ("setup.sh", "run_autograder"):
        assert modes[name] & stat.S_IXUSR, name
        (source / name).chmod(0o755)
    return source


def test_the_zip_holds_the_scripts_references_and_hidden_checks(kit_dir):
    setup = (kit_dir / "setup.sh").read_text()
    assert "requirements.lock" in setup and "python3.11 -m venv" in setup and "pip install" in setup
    assert (kit_dir / "selfevo_lite" / "exercises" / "ch01.py").is_file()  # the hidden checks
    assert (kit_dir / "selfevo_lite" / "sim" / "reward.py").is_file()  # a reference
    assert (kit_dir / kit.ANSWER_KEY / "ch08.py").is_file()  # the open exercises' answer key
    assert len((kit_dir / "grade_secret").read_text().strip()) == 64
    assert not (kit_dir / "chapters").exists()
    assert "--chapter ch01" in (kit_dir / "run_autograder").read_text()
    for script in ("setup.sh", "run_autograder"):  # both parse as bash (setup.sh needs the package index to run)
        done = subprocess.run(["bash", "-n", str(kit_dir / script)], capture_output=True, text=True)
        assert done.returncode == 0, done.stderr


def _grade_with_the_kit(kit_dir: Path, tmp: Path, cells: list[str]) -> dict:
    home = tmp / "autograder"
    (home / "submission").mkdir(parents=True)
    (home / "source").symlink_to(kit_dir)
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_code_cell(c) for c in cells]
    nbformat.write(nb, home / "submission" / "homework.ipynb")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "SELFEVO_DATA", "SELFEVO_GRADE_SECRET")}
    env.update(AUTOGRADER=str(home), SELFEVO_PYTHON=sys.executable)
    done = subprocess.run(["bash", str(home / "source" / "run_autograder")], cwd=tmp, env=env,
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stdout + done.stderr
    return json.loads((home / "results" / "results.json").read_text())


@pytest.mark.parametrize("which", list(NOTEBOOKS))
def test_the_unpacked_kit_grades_a_notebook(kit_dir, tmp_path, which):
    res = _grade_with_the_kit(kit_dir, tmp_path, NOTEBOOKS[which])
    tests = {t["name"]: t for t in res["tests"]}
    assert set(tests) == set(POINTS) and res["extra_data"]["max_score"] == sum(POINTS.values())
    if which == "correct":
        assert res["score"] == sum(POINTS.values()), res
    elif which == "wrong":
        assert 0 < tests["ch01.reward_terms"]["score"] < POINTS["ch01.reward_terms"], tests
        assert tests["ch01.lidar_ray"]["score"] < POINTS["ch01.lidar_ray"], tests
        assert "r_v" in tests["ch01.reward_terms"]["output"]
    else:
        assert res["score"] == 0 and all("no cell calls check" in t["output"] for t in tests.values()), res


def test_ctrl_c_leaves_no_pack_and_no_zip(tmp_path, monkeypatch, capsys):
    copied = []

    def interrupted_copy(src, dst):
        copied.append(src)
        if len(copied) > 3:
            raise KeyboardInterrupt
        return kit.shutil.copyfile(src, dst)

    monkeypatch.setattr(kit.shutil, "copy2", interrupted_copy)
    assert cli.main(["student-pack", str(tmp_path / "pack")]) == 130
    monkeypatch.setattr(kit.zipfile.ZipFile, "write", lambda self, *a, **k: (_ for _ in ()).throw(KeyboardInterrupt()))
    assert cli.main(["autograder", str(tmp_path / "kit.zip")]) == 130
    assert list(tmp_path.iterdir()) == []
    assert "interrupted" in capsys.readouterr().err
