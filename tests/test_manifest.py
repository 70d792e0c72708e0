"""data/MANIFEST and provenance (selfevo_lite.manifest)."""

import subprocess
import sys
from pathlib import Path

import pytest

from selfevo_lite import config, manifest, paths

ROOT = Path(__file__).resolve().parent.parent


def test_manifest_roundtrip(tmp_path):
    man = tmp_path / "MANIFEST"
    f = tmp_path / "x" / "file.bin"
    f.parent.mkdir()
    f.write_bytes(b"hello")
    digest = manifest.record(f, "python -m selfevo_lite something --seed 0", manifest=man)
    assert manifest.read(man)["x/file.bin"]["sha256"] == digest
    assert manifest.verify(man) == []
    f.write_bytes(b"changed")
    assert any("sha256 differs" in p for p in manifest.verify(man))
    (tmp_path / "y.bin").write_bytes(b"?")
    assert any("not listed" in p for p in manifest.verify(man))


def test_shipped_data_matches_manifest():
    problems = manifest.verify()
    assert not problems, "data/ and data/MANIFEST disagree:\n" + "\n".join(problems)


def test_provenance_has_versions():
    p = manifest.provenance("cmd", seed=3)
    assert p["seed"] == 3 and p["versions"]["torch"].startswith("2.13.0")


def test_git_revision_is_dirty_for_code_changes_not_for_data_outputs(tmp_path, monkeypatch):
    git = ["git", "-c", "user.name=t", "-c", "user.email=t@t", "-C", str(tmp_path)]
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "run.json").write_text("{}")
    (tmp_path / "code.py").write_text("x = 1\n")
    subprocess.run(git + ["init", "-q"], check=True)
    subprocess.run(git + ["add", "."], check=True)
    subprocess.run(git + ["commit", "-qm", "init"], check=True)
    monkeypatch.setattr(paths, "ROOT", tmp_path)
    clean = manifest.git_revision()
    assert len(clean) == 40 and not clean.endswith("-dirty")
    (tmp_path / "data" / "run.json").write_text('{"step": 1}')  # a training run rewriting its outputs
    assert manifest.git_revision() == clean
    (tmp_path / "code.py").write_text("x = 2\n")
    assert manifest.git_revision() == clean + "-dirty"


def test_manifest_record_keeps_every_line_when_processes_write_at_once(tmp_path):
    """Parallel evaluations each add a line: the lock must keep all of them (no lost update)."""
    (tmp_path / "data").mkdir()
    files = []
    for i in range(24):
        f = tmp_path / "data" / f"f{i}.json"
        f.write_text(str(i))
        files.append(str(f))
    code = ("import sys; from pathlib import Path; from selfevo_lite import manifest\n"
            "for f in sys.argv[2:]: manifest.record(f, 'cmd ' + Path(f).name, Path(sys.argv[1]))\n")
    man = str(tmp_path / "data" / "MANIFEST")
    procs = [subprocess.Popen([sys.executable, "-c", code, man] + files[k::4]) for k in range(4)]
    assert all(p.wait() == 0 for p in procs)
    entries = manifest.read(Path(man))
    assert sorted(entries) == sorted(f"f{i}.json" for i in range(24))
    assert entries["f7.json"]["command"] == "cmd f7.json"


def test_a_damaged_manifest_or_result_file_is_a_one_line_error(tmp_path, monkeypatch, capsys):
    """verify-data on a garbled MANIFEST line and figures on a damaged evaluation JSON: exit 2, one line
    naming the file."""
    from selfevo_lite.cli import main
    from selfevo_lite.figures import plots

    man = tmp_path / "MANIFEST"
    man.write_text("garbage line\n")
    monkeypatch.setattr(paths, "MANIFEST", man)
    assert main(["verify-data"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "MANIFEST:1" in err[0], err
    bad = tmp_path / "eval_rule.json"
    bad.write_text("{")
    with pytest.raises(config.UserError, match="eval_rule.json: unreadable evaluation JSON"):
        manifest.read_json(bad, "evaluation JSON")
    with pytest.raises(config.UserError, match="eval_rule.json"):
        plots.load_results(tmp_path)
