"""``mfgait learn --dashboard`` serves from its own low-priority process, which ends with the learner (a
normal end and Ctrl-C), and a port in use is a clear error (exit 2)."""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

pytest.importorskip("uvicorn")

from mfgait.experiment.toy import toy_config  # noqa: E402


def _default_sigint() -> None:  # a shell's background job ignores SIGINT, and its children inherit that
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _learn(tmp_path: Path, max_iter: int, port: int = 0) -> tuple[subprocess.Popen, Path]:
    cfg = tmp_path / "proc.toml"
    cfg.write_text(toy_config("proc", max_iter))
    out = tmp_path / "learn.txt"
    env = dict(os.environ, PYTHONUNBUFFERED="1", MFGAIT_DASHBOARD_TOKEN="")
    with out.open("w") as fh:
        proc = subprocess.Popen([sys.executable, "-m", "mfgait.cli", "learn", str(cfg), "--study",
                                 str(tmp_path / "proc.db"), "--dashboard", "--port", str(port)],
                                stdin=subprocess.DEVNULL, stdout=fh, stderr=subprocess.STDOUT, env=env, cwd=tmp_path,
                                preexec_fn=_default_sigint)
    return proc, out


def _dashboard(proc: subprocess.Popen, out: Path) -> tuple[str, int]:
    t0 = time.time()
    while time.time() - t0 < 120:
        m = re.search(r"dashboard: (http://127\.0\.0\.1:\d+/) \(process (\d+), nice", out.read_text())
        if m:
            return m.group(1), int(m.group(2))
        assert proc.poll() is None, out.read_text()
        time.sleep(0.1)
    raise AssertionError("no dashboard URL: " + out.read_text())


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def _check_child(proc: subprocess.Popen, out: Path) -> int:
    url, pid = _dashboard(proc, out)
    assert pid != proc.pid
    assert os.getpriority(os.PRIO_PROCESS, pid) > os.getpriority(os.PRIO_PROCESS, proc.pid)
    assert os.getpriority(os.PRIO_PROCESS, pid) == 19
    # its BLAS and OpenMP libraries start with one thread (mfgait.dashboard.priority)
    environ = dict(kv.split(b"=", 1) for kv in Path(f"/proc/{pid}/environ").read_bytes().split(b"\0") if b"=" in kv)
    assert environ[b"OPENBLAS_NUM_THREADS"] == b"1" and environ[b"OMP_NUM_THREADS"] == b"1"
    with urllib.request.urlopen(url, timeout=30) as r:  # the page (the API is 503 until learn makes the study)
        assert r.status == 200
    return pid


def test_dashboard_is_a_lower_priority_process_gone_after_a_normal_end(tmp_path):
    proc, out = _learn(tmp_path, max_iter=6)
    pid = _check_child(proc, out)
    assert proc.wait(300) == 0, out.read_text()
    assert not _alive(pid)
    assert not list(tmp_path.glob("proc.db-dashboard.*"))  # its presence file is gone too


def test_dashboard_process_is_gone_after_ctrl_c(tmp_path):
    proc, out = _learn(tmp_path, max_iter=500)
    pid = _check_child(proc, out)
    proc.send_signal(signal.SIGINT)
    assert proc.wait(120) != 0
    t0 = time.time()
    while _alive(pid) and time.time() - t0 < 10:
        time.sleep(0.1)
    assert not _alive(pid), out.read_text()
    assert "Traceback" not in out.read_text()


def test_port_in_use_is_a_clear_error(tmp_path):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        proc, out = _learn(tmp_path, max_iter=2, port=s.getsockname()[1])
        assert proc.wait(120) == 2, out.read_text()
    text = out.read_text()
    assert "Traceback" not in text
    assert "mfgait learn: error: the dashboard could not listen" in text and "port in use" in text, text
