"""``make lab`` starts JupyterLab on the chapters, also as root (a container), and serves every notebook.

The test runs the Makefile's lab target itself (``make -o bootstrap lab``: the venv is this one) without a
browser, on a free port with a token, asks the Jupyter server's contents API for the folder it opened
and stops the whole process group again.
"""

import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
START_TIMEOUT_S = 90


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _contents(port: int, token: str) -> dict | None:
    """The contents API's listing of the server's root folder (the chapters/ it was started on), or
    None while the server is not answering yet."""
    req = urllib.request.Request(f"http://127.0.0.1:{port}/api/contents?content=1",
                                 headers={"Authorization": f"token {token}"})
    try:
        with urllib.request.urlopen(req, timeout=5) as r:
            return json.loads(r.read())
    except (urllib.error.URLError, ConnectionError, TimeoutError):
        return None


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("make") is None, reason="needs make")
def test_make_lab_serves_the_chapters(tmp_path):
    port, token = _free_port(), secrets.token_hex(16)
    lab_args = f"--no-browser --port={port} --ServerApp.ip=127.0.0.1 --IdentityProvider.token={token}"
    env = dict(os.environ, JUPYTER_CONFIG_DIR=str(tmp_path / "config"), JUPYTER_DATA_DIR=str(tmp_path / "data"),
               JUPYTER_RUNTIME_DIR=str(tmp_path / "runtime"), JUPYTERLAB_WORKSPACES_DIR=str(tmp_path / "ws"))
    log = tmp_path / "lab.log"
    with open(log, "w") as out:
        proc = subprocess.Popen(["make", "-s", "-o", "bootstrap", "lab", f"BIN={Path(sys.executable).parent}",
                                 f"LAB_ARGS={lab_args}"], cwd=ROOT, env=env, stdout=out, stderr=subprocess.STDOUT,
                                start_new_session=True)
    try:
        listing, t0 = None, time.monotonic()
        while listing is None and time.monotonic() - t0 < START_TIMEOUT_S:
            if proc.poll() is not None:
                pytest.fail(f"make lab exited with {proc.returncode} before serving:\n{log.read_text()[-3000:]}")
            time.sleep(0.5)
            listing = _contents(port, token)
        assert listing is not None, f"no answer on port {port} in {START_TIMEOUT_S} s:\n{log.read_text()[-3000:]}"
        served = {item["name"] for item in listing["content"] if item["type"] == "notebook"}
        shipped = {p.name for p in (ROOT / "chapters").glob("[0-9][0-9]_*.ipynb")}
        assert shipped and shipped <= served, f"served {sorted(served)}, expected every chapter {sorted(shipped)}"
        forbidden = urllib.request.Request(f"http://127.0.0.1:{port}/api/contents")
        with pytest.raises(urllib.error.HTTPError, match="403"):
            urllib.request.urlopen(forbidden, timeout=5)  # the token is required
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:
        try:
            os.killpg(proc.pid, 0)  # still a process in the group (jupyter shutting down its kernels)?
        except ProcessLookupError:
            break
        time.sleep(0.2)
    else:
        os.killpg(proc.pid, signal.SIGKILL)
        pytest.fail("a process of make lab was still running 20 s after SIGTERM")
