"""Simulation evaluations through one executor interface: inline, local process pool, Dask."""

from __future__ import annotations

import io
import os
import signal
import sys
import threading
import time
from pathlib import Path

import pytest

from mfgait.errors import ConfigError
from mfgait.experiment.config import load_config, parse_config
from mfgait.experiment.executors import InlineExecutor, LocalProcessPool, make_executor
from mfgait.experiment.learn import learn
from mfgait.experiment.sim_eval import SimBatch
from mfgait.study import Study

TOY = "mfgait.experiment.toy:toy_runner"
EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _data(**sim):
    return {
        "experiment": {"name": "x"},
        "parameters": {"FootAngleY.P": [0.0, 2.0]},
        "sim": {"runner": TOY, **sim},
        "sources": {"sim": 1.0, "real": 3.0},
    }


def test_executor_keys_are_validated():
    assert parse_config(_data()).sim.executor == "process"
    cfg = parse_config(_data(executor="dask"))
    assert cfg.sim.executor == "dask" and cfg.sim.scheduler == "local"
    assert parse_config(_data(executor="dask", scheduler="tcp://10.0.0.5:8786")).sim.scheduler == "tcp://10.0.0.5:8786"
    with pytest.raises(ConfigError, match=r"\[sim\] executor = 'ray': must be one of process, dask"):
        parse_config(_data(executor="ray"))
    with pytest.raises(ConfigError, match=r"\[sim\] scheduler = 'local': only used with executor = \"dask\""):
        parse_config(_data(scheduler="local"))
    with pytest.raises(ConfigError, match=r"\[sim\] scheduler = 'host:8786': expected \"local\" or a scheduler"):
        parse_config(_data(executor="dask", scheduler="host:8786"))


def test_dask_without_the_extra_is_refused_before_a_study_exists(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # as if `pip install mfgait[dask]` was not run
    cfg = parse_config(_data(executor="dask"), tmp_path / "x.toml")
    with pytest.raises(ConfigError, match=r"pip install 'mfgait\[dask\]'"):
        learn(cfg, tmp_path / "x.db", out=io.StringIO())
    assert not (tmp_path / "x.db").exists()


def test_make_executor_kinds():
    ex = make_executor("process", 1)
    assert isinstance(ex, InlineExecutor) and ex.submit(pow, 2, 10).result() == 1024
    with pytest.raises(ZeroDivisionError):
        ex.submit(divmod, 1, 0).result()
    pool = make_executor("process", 2)
    try:
        assert isinstance(pool, LocalProcessPool) and pool.description == "on 2 worker processes"
        assert [f.result() for f in [pool.submit(pow, 3, k) for k in range(4)]] == [1, 3, 9, 27]
    finally:
        pool.shutdown()


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat[stat.rfind(")") + 2] not in "ZX"


def test_ctrl_c_during_a_batch_stops_the_workers_without_waiting_for_their_trials():
    """The old pool waited for (and could deadlock on) the running trials at shutdown."""
    sim = SimBatch(TOY, "sim", {"delay": 20.0}, {}, "sagittal", workers=2)
    sim.start()
    pool = sim._ex
    pids: list[int] = []

    def interrupt() -> None:  # Ctrl-C while both workers run a 20 s trial
        pids.extend(pool._processes)
        os.kill(os.getpid(), signal.SIGINT)

    timer = threading.Timer(3.0, interrupt)
    timer.start()
    t0 = time.monotonic()
    try:
        with pytest.raises(KeyboardInterrupt):
            sim.run({"FootAngleY.P": 1.0}, [1, 2, 3, 4])
        sim.close()
    finally:
        timer.cancel()
    assert len(pids) == 2
    assert time.monotonic() - t0 < 8.0  # the trials would take 2 x 20 s
    assert not any(_alive(p) for p in pids)


def _foot2d_small(tmp_path, **sim):
    """examples/foot2d.toml (MuJoCo, the shipped proxy) made small: short trials, few iterations."""
    cfg = load_config(EXAMPLES / "foot2d.toml", use_calibration=False)
    cfg.cost.walk_in_place, cfg.cost.walk_forward = 0.3, 0.7
    cfg.sim.trials = 2
    cfg.stop.eps_kld, cfg.stop.max_iter, cfg.stop.max_real = None, 4, 1
    for k, v in sim.items():
        setattr(cfg.sim, k, v)
    return cfg


@pytest.mark.slow
def test_dask_local_cluster_gives_the_same_trials_as_the_process_pool(tmp_path):
    pytest.importorskip("distributed")
    runs = {}
    for name, sim in (("pool", {}), ("dask", {"executor": "dask", "scheduler": "local"})):
        out = io.StringIO()
        learn(_foot2d_small(tmp_path, **sim), tmp_path / f"{name}.db", "mfes", workers=2, out=out)
        trials = Study.load(tmp_path / f"{name}.db").trials
        runs[name] = [(t.number, t.source, t.state, t.params, t.value) for t in trials]
        runs[name + "_header"] = out.getvalue().splitlines()[1]
    assert runs["pool"] == runs["dask"]
    assert sum(1 for t in runs["pool"] if t[1] == "sim") >= 2 and all(t[2] == "complete" for t in runs["pool"])
    assert "on 2 worker processes" in runs["pool_header"]
    assert "on a Dask LocalCluster of 2 worker processes" in runs["dask_header"]
