"""The dashboard's server yields the CPU to the experiment (mfgait.dashboard.priority): ``mfgait dashboard``
serves at niceness 19 with one BLAS thread unless told otherwise; a bad niceness is exit 2 with its name."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mfgait.dashboard.priority import ServerPriority
from mfgait.errors import ConfigError
from mfgait.study import Study

pytest.importorskip("uvicorn")


@pytest.fixture
def db(tmp_path):
    path = tmp_path / "s.db"
    with Study.create(path, {"x": (0.0, 1.0), "y": (0.0, 1.0)}, {"sim": 1.0, "real": 3.0}, seed=1) as s:
        s.tell(s.ask({"x": 0.5, "y": 0.5}, "sim"), 1.0, user_attrs={"falls": 0})
    return path


def _env() -> dict[str, str]:
    return dict(os.environ, PYTHONUNBUFFERED="1", MFGAIT_DASHBOARD_TOKEN="",
                PYTHONPATH=os.pathsep.join(sys.path))


def _serving(db: Path, tmp_path: Path, *extra: str) -> tuple[int, str]:
    """Start ``mfgait dashboard`` and return its niceness once it serves and its first line; then stop it."""
    out = tmp_path / "dash.txt"
    with out.open("w") as fh:
        proc = subprocess.Popen([sys.executable, "-m", "mfgait.cli", "dashboard", str(db), "--port", "0", *extra],
                                stdout=fh, stderr=subprocess.STDOUT, env=_env())
    try:
        t0 = time.time()
        while "dashboard of" not in out.read_text():
            assert proc.poll() is None and time.time() - t0 < 120, out.read_text()
            time.sleep(0.1)
        return os.getpriority(os.PRIO_PROCESS, proc.pid), out.read_text().splitlines()[0]
    finally:
        proc.terminate()
        proc.wait(60)


def test_mfgait_dashboard_serves_at_the_lowest_priority(db, tmp_path):
    nice, line = _serving(db, tmp_path)
    assert nice == 19 and "(nice 19;" in line


def test_niceness_0_keeps_the_priority_it_was_started_with(db, tmp_path):
    nice, line = _serving(db, tmp_path, "--niceness", "0")
    assert nice == os.getpriority(os.PRIO_PROCESS, 0) and f"(nice {nice};" in line


def test_a_bad_niceness_is_exit_2_naming_it(db):
    r = subprocess.run([sys.executable, "-m", "mfgait.cli", "dashboard", str(db), "--niceness", "25"],
                       capture_output=True, text=True, env=_env(), timeout=120)
    assert r.returncode == 2 and "--niceness 25" in r.stderr + r.stdout and "0..19" in r.stderr + r.stdout
    with pytest.raises(ConfigError, match="blas_threads"):
        ServerPriority(blas_threads=0)


def test_apply_limits_every_blas_pool_to_one_thread_and_never_raises_the_priority():
    code = ("import json, os\n"
            "os.setpriority(os.PRIO_PROCESS, 0, 5)\n"
            "from mfgait.dashboard.priority import ServerPriority\n"
            "from threadpoolctl import threadpool_info\n"
            "low = ServerPriority(niceness=2).apply()\n"
            "high = ServerPriority().apply()\n"
            "print(json.dumps([low, high, [p['num_threads'] for p in threadpool_info()],"
            " os.environ['OPENBLAS_NUM_THREADS']]))\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=_env(), timeout=120,
                       check=True)
    low, high, threads, env = json.loads(r.stdout)
    assert low["niceness"] == 5 and high["niceness"] == 19  # 2 would have raised it from 5: kept at 5
    assert threads and set(threads) == {1} and env == "1"
