"""The Ray sweep: trains method × seed runs as Ray tasks, resumes after an interruption, refuses bad addresses.

Every test that starts Ray shuts it down and checks that no process it started is left behind, alive or
defunct (:func:`no_stray_ray`). A local Ray instance that does not start on a busy machine (Ray's own wait is a
fixed 30 s; :func:`~selfevo_lite.study.raytasks.connect` tries twice) skips the test with what Ray said.
"""

from __future__ import annotations

import ctypes
import hashlib
import json
import os
import shlex
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from selfevo_lite.cli import main
from selfevo_lite.config import UserError
from selfevo_lite.sim.env_config import env_variant
from selfevo_lite.study.raytasks import START_TRIES, RayStartError, check_address, connect, map_tasks
from selfevo_lite.train.sweep import plan, progress_line, run_state, summary_table, sweep
from selfevo_lite.train.training import SHIPPED_FILES
from selfevo_lite.train_config import parse_set, with_env_variant

ROOT = Path(__file__).resolve().parent.parent
STEPS = 60  # quick mode: a checkpoint and evaluations at 0 and 60 decisions (quick_overrides)
#: s the processes of a stopped Ray instance may take to exit on a busy machine
EXIT_WAIT_S = 60
#: a subprocess's stderr names this when its local Ray instance did not start (RayStartError)
RAY_DID_NOT_START = "a local Ray instance did not start"
PR_SET_CHILD_SUBREAPER = 36  # prctl(2): orphans of this process's descendants are re-parented to it


def descendants(pid: int) -> list[str]:
    """``pid stat command`` of every process below ``pid`` (defunct ones included), ``ps`` itself left out."""
    rows = subprocess.run(["ps", "-eo", "pid=,ppid=,stat=,args="], capture_output=True, text=True).stdout.splitlines()
    children: dict[int, list[tuple[int, str]]] = {}
    for row in rows:
        cpid, ppid, stat, *args = row.split(None, 3)
        children.setdefault(int(ppid), []).append((int(cpid), f"{cpid} {stat} {' '.join(args)[:120]}"))
    out, todo = [], [pid]
    while todo:
        for cpid, line in children.get(todo.pop(), []):
            if "ps -eo" not in line:
                out.append(line)
                todo.append(cpid)
    return out


def reap_defunct_children() -> None:
    """Wait for this process's children that have exited (adopted orphans of Ray's processes among them)."""
    for line in descendants(os.getpid()):
        pid, stat = line.split()[:2]
        if stat.startswith("Z"):
            try:
                os.waitpid(int(pid), os.WNOHANG)
            except ChildProcessError:  # a grandchild: its own parent reaps it
                pass


def subreaper(on: bool) -> bool:
    """Make this process adopt the orphans of its descendants (Linux); False where that is not possible."""
    if not sys.platform.startswith("linux"):
        return False
    libc = ctypes.CDLL(None, use_errno=True)
    return libc.prctl(PR_SET_CHILD_SUBREAPER, int(on), 0, 0, 0) == 0


@pytest.fixture()
def no_stray_ray():
    """Every process the test starts (Ray's daemons and workers too) ends with it and is reaped.

    The test process adopts the orphans of its descendants (a child subreaper), so a raylet or worker
    whose parent exited is still counted and still reaped here; without that it would be re-parented to
    PID 1, which in a container may never reap it (a ``<defunct>`` raylet).
    """
    before = {line.split()[0] for line in descendants(os.getpid())}
    adopting = subreaper(True)
    try:
        yield
    finally:
        deadline = time.monotonic() + EXIT_WAIT_S
        while True:
            reap_defunct_children()
            left = [p for p in descendants(os.getpid()) if p.split()[0] not in before]
            if not left or time.monotonic() > deadline:
                break
            time.sleep(0.5)
        if adopting:
            subreaper(False)
    assert not left, f"processes left behind: {left}"


def skip_unless_started(res: subprocess.CompletedProcess) -> None:
    """Skip (with Ray's words) when the command's local Ray instance did not start on this busy machine."""
    if res.returncode == 2 and RAY_DID_NOT_START in res.stderr:
        pytest.skip(res.stderr.strip().splitlines()[-1])


def digest(run_dir: Path) -> dict[str, str]:
    return {n: hashlib.sha256((run_dir / n).read_bytes()).hexdigest() for n in SHIPPED_FILES}


def test_plan_orders_seeds_outermost_and_names_the_train_command(tmp_path):
    specs = plan(["rl", "proposed"], [0, 1], 500, tmp_path / "runs", tmp_path / "ckpt", {"batch_size": 64})
    assert [(s.method, s.seed) for s in specs] == [("rl", 0), ("proposed", 0), ("rl", 1), ("proposed", 1)]
    assert specs[1].run_dir == tmp_path / "runs" / "proposed" / "0"
    assert specs[1].ckpt_dir == tmp_path / "ckpt" / "proposed" / "0" / "ckpt"
    assert specs[1].command == ("python -m selfevo_lite train --method proposed --steps 500 --seed 0 --resume "
                                "--set batch_size=64")
    with pytest.raises(UserError, match="bc_rho"):
        plan(["bc_rho"], [0], 10)
    # an env block (sweep --env calibrated) is written so that the shell and --set read it back
    cal = plan(["rl"], [0], 500, tmp_path / "runs", tmp_path / "ckpt", with_env_variant({}, "calibrated"))[0]
    argv = shlex.split(cal.command)
    assert parse_set(argv[argv.index("--set") + 1:]) == {"env": env_variant("calibrated")}
    fast = plan(["proposed"], [0], 500, tmp_path / "runs", tmp_path / "ckpt", preset="fast")
    assert fast[0].preset == "fast"
    assert fast[0].command == "python -m selfevo_lite train --method proposed --steps 500 --seed 0 --resume --preset fast"
    with pytest.raises(UserError, match="--preset 'quick'"):
        plan(["rl"], [0], 10, preset="quick")


def test_run_state_of_a_fresh_run_and_its_progress_line(tmp_path):
    spec = plan(["rl"], [3], 1000, tmp_path / "runs", tmp_path / "ckpt")[0]
    st = run_state(spec)
    assert (st.decisions, st.shipped_decisions, st.rate, st.finished) == (0, None, None, False)
    assert progress_line(spec, st) == "rl seed 3:       0/1000 decisions  - decisions/s  - left"
    table = summary_table([{"method": "rl", "seed": 3, "status": "trained", "decisions": 1000,
                            "decisions_per_s": 12.345, "last_eval_return": 600.0}])
    assert "| rl | 3 | trained | 1000 | 12.3 | 600.00 |" in table


def test_a_shipped_run_without_its_checkpoint_is_not_retrained_from_zero(tmp_path):
    spec = plan(["rl"], [0], 1000, tmp_path / "runs", tmp_path / "ckpt")[0]
    spec.run_dir.mkdir(parents=True)
    (spec.run_dir / "run.json").write_text(json.dumps({"num_timesteps": 500}))
    with pytest.raises(UserError, match="no checkpoint"):
        sweep([spec])
    (spec.run_dir / "run.json").write_text(json.dumps({"num_timesteps": 1000}))
    assert sweep([spec])[0]["status"] == "finished before"  # nothing to train: Ray is not even started


def test_ctrl_c_in_a_sweep_shuts_ray_down_and_exits_130(tmp_path, monkeypatch, capsys):
    """Ctrl-C while the sweep waits on its tasks: Ray is shut down, the command prints one line and exits 130."""
    from selfevo_lite.train import sweep as sweep_module

    calls = []

    class Interrupted:
        """Ray as far as the sweep sees it, until Ctrl-C arrives in ray.wait."""
        exceptions = None

        def remote(self, **_kw):
            return lambda fn: type("Task", (), {"remote": staticmethod(lambda spec: spec.key)})

        def cluster_resources(self):
            return {"CPU": 1}

        def wait(self, *_a, **_kw):
            raise KeyboardInterrupt

    monkeypatch.setattr(sweep_module, "connect", lambda *_a: calls.append("connect") or Interrupted())
    monkeypatch.setattr(sweep_module, "shutdown", lambda: calls.append("shutdown"))
    rc = main(["sweep", "--methods", "rl", "--seeds", "0", "--steps", "10", "--allow-dirty",
               "--runs-root", str(tmp_path / "runs"), "--ckpt-root", str(tmp_path / "ckpt")])
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert rc == 130 and calls == ["connect", "shutdown"], (rc, calls)
    assert len(err) == 1 and err[0].startswith("interrupted: sweep stopped"), err
    assert not (tmp_path / "runs").exists()


@pytest.mark.parametrize("address, message", [
    ("nonsense", "expected 'auto' or HOST:PORT"),
    ("127.0.0.1:1", "no Ray head node answers there"),
    ("ray://127.0.0.1:10001", "ray\\[client\\]"),
])
def test_a_bad_address_is_one_clear_line(address, message, capsys, tmp_path, no_stray_ray):
    with pytest.raises(UserError, match=message):
        check_address(address)
    rc = main(["sweep", "--methods", "rl", "--seeds", "0", "--steps", "10", "--address", address, "--allow-dirty",
               "--runs-root", str(tmp_path / "runs"), "--ckpt-root", str(tmp_path / "ckpt")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and err[0].startswith("error: --address"), err


@pytest.mark.slow
def test_tasks_of_a_local_instance_run_at_the_priority_of_the_command(no_stray_ray, monkeypatch):
    """Ray would start them at nice 15, where any other busy process on the machine starves a sweep."""
    monkeypatch.delenv("RAY_worker_niceness", raising=False)
    try:
        niceness = map_tasks(lambda _: os.nice(0), [None], cpus=1)
    except RayStartError as exc:
        pytest.skip(str(exc))
    assert niceness == [os.nice(0)]


@pytest.mark.slow
def test_a_local_instance_that_does_not_start_is_stopped_and_tried_once_more(monkeypatch, no_stray_ray):
    """Ray's node start times out (here after its processes started, as on a busy machine): the half-started
    processes are stopped and reaped, the start is tried once more, and a second failure quotes Ray."""
    from ray._private.node import Node

    real, starts = Node.start_ray_processes, []

    def times_out(self, fail_first: int):
        real(self)
        starts.append(self)
        if len(starts) <= fail_first:
            raise Exception("The current node timed out during startup. This could happen because some of the "
                            "raylet failed to startup or the GCS has become overloaded.")

    monkeypatch.setattr(Node, "start_ray_processes", lambda self: times_out(self, fail_first=START_TRIES))
    with pytest.raises(RayStartError, match=f"did not start in {START_TRIES} tries .*'The current node timed out"):
        connect(None, 1)
    assert len(starts) == START_TRIES
    assert not [p for n in starts for _, p in n.live_processes()]
    starts.clear()
    monkeypatch.setattr(Node, "start_ray_processes", lambda self: times_out(self, fail_first=1))
    try:
        doubled = map_tasks(lambda x: 2 * x, [1, 2], cpus=1)  # the second try starts
    except RayStartError as exc:  # ... unless this machine is too busy for it to start in Ray's 30 s
        assert len(starts) == START_TRIES
        pytest.skip(f"the second, real start did not start either: {exc}")
    assert doubled == [2, 4] and len(starts) == 2


@pytest.mark.slow
@pytest.mark.timeout(1800)  # three commands of quick training on two possibly busy cores
def test_sweep_trains_two_runs_and_resumes_after_a_kill(tmp_path, no_stray_ray):
    """RL × 2 seeds on a local Ray instance of 1 CPU (one run at a time, so the kill lands after the first run
    finished and before the last); started again with 2 CPUs it trains only what is unfinished. (The order of
    a method × seed grid is :func:`plan`'s, tested above.)"""
    runs, ckpt = tmp_path / "runs", tmp_path / "ckpt"
    args = [sys.executable, "-m", "selfevo_lite", "sweep", "--methods", "rl", "--seeds", "0", "1",
            "--steps", str(STEPS), "--runs-root", str(runs), "--ckpt-root", str(ckpt), "--poll", "1",
            "--allow-dirty"]
    env = dict(os.environ, SELFEVO_QUICK="1", PYTHONPATH=str(ROOT))
    log = (tmp_path / "first.log").open("w")
    # SIGINT at its default, as a terminal's process has it (a background job of a shell starts with it ignored)
    proc = subprocess.Popen(args + ["--cpus", "1"], cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT,
                            start_new_session=True, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    first = runs / "rl" / "0"
    try:
        deadline = time.monotonic() + 600  # a guard against a hang, sized for two busy cores
        while not (first / "run.json").exists() or not json.loads((first / "run.json").read_text()).get("num_timesteps", 0) >= STEPS:
            if proc.poll() is not None:
                log = (tmp_path / "first.log").read_text()
                skip_unless_started(subprocess.CompletedProcess(args, proc.returncode, "", log))
                pytest.fail(log)
            assert time.monotonic() < deadline, "the first run did not finish in 600 s"
            time.sleep(0.5)
        time.sleep(1.0)  # let the driver land the first run's files
    finally:
        os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C: the sweep shuts Ray down, checkpoints stay
        rc = proc.wait(timeout=EXIT_WAIT_S)
    said = (tmp_path / "first.log").read_text().splitlines()
    assert rc == 130 and any(line.startswith("interrupted: sweep stopped") for line in said), (rc, said[-20:])
    before = digest(first)
    mtimes = {n: (first / n).stat().st_mtime_ns for n in SHIPPED_FILES}
    last = runs / "rl" / "1"
    assert not (last / "run.json").exists() or json.loads((last / "run.json").read_text())["num_timesteps"] < STEPS

    res = subprocess.run(args + ["--cpus", "2"], cwd=ROOT, env=env, capture_output=True, text=True, timeout=900)
    skip_unless_started(res)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "| rl | 0 | finished before |" in res.stdout, res.stdout
    for m in ("rl",):
        for s in (0, 1):
            info = json.loads((runs / m / str(s) / "run.json").read_text())
            assert info["num_timesteps"] >= STEPS and info["method"] == m and info["seed"] == s
            assert (ckpt / m / str(s) / "ckpt" / "state.json").exists()
    assert digest(first) == before
    assert {n: (first / n).stat().st_mtime_ns for n in SHIPPED_FILES} == mtimes
    # a sweep's run is the plain trainer's run: the same actor and episodes as `train` with the same settings
    alone = tmp_path / "alone"
    res = subprocess.run([sys.executable, "-m", "selfevo_lite", "train", "--method", "rl", "--seed", "0", "--steps",
                          str(STEPS), "--run-dir", str(alone / "run"), "--ckpt-dir", str(alone / "ckpt"),
                          "--no-progress"], cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    for name in ("policy.pt", "train_episodes.csv"):
        assert (alone / "run" / name).read_bytes() == (first / name).read_bytes(), name


def _without_timing(obj):
    """An evaluation JSON without what depends on the machine's speed or the folder it ran in."""
    if isinstance(obj, dict):
        return {k: _without_timing(v) for k, v in obj.items()
                if k not in ("wall_s", "eval_wall_s", "decisions_per_s", "policy")}
    if isinstance(obj, list):
        return [_without_timing(v) for v in obj]
    return obj


@pytest.mark.slow
def test_evaluate_all_as_ray_tasks_writes_what_one_process_writes(tmp_path, no_stray_ray):
    results = {}
    for how, extra in (("one", []), ("ray", ["--jobs", "2"])):
        data = tmp_path / how / "data"
        for s in ("0", "1"):
            shutil.copytree(ROOT / "data" / "runs" / "rl" / s, data / "runs" / "rl" / s)
        (data / "MANIFEST").write_text("")
        env = dict(os.environ, SELFEVO_QUICK="1", SELFEVO_DATA=str(data), PYTHONPATH=str(ROOT))
        res = subprocess.run([sys.executable, "-m", "selfevo_lite", "evaluate-all", "--methods", "rl", "--episodes",
                              "1", "--trace", "0"] + extra, cwd=tmp_path / how, env=env, capture_output=True,
                             text=True, timeout=600)
        skip_unless_started(res)
        assert res.returncode == 0, res.stderr
        results[how] = {p.relative_to(data).as_posix(): _without_timing(json.loads(p.read_text()))
                        for p in sorted((data / "results").rglob("*.json"))}
        manifest_lines = [x for x in (data / "MANIFEST").read_text().splitlines() if x and not x.startswith("#")]
        assert sorted(line.split()[1] for line in manifest_lines) == sorted(results[how])
    assert sorted(results["one"]) == ["results/eval_rl.json", "results/parts/eval_rl_s0.json",
                                      "results/parts/eval_rl_s1.json"]
    assert results["ray"] == results["one"]
