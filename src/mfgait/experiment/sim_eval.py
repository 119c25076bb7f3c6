"""Batches of N simulated trials in parallel worker processes (the sim source, Eq. 5.1, 5.9, 5.10).

Each worker process builds its trial function (and so its MuJoCo model) once, in the pool's
initializer, and then runs trials by (gains, seed). With ``workers = 1`` the trials run in this
process. Seeds are derived from the experiment seed, the trial number and the repetition index, so
re-running a pending batch after a crash gives exactly the same trials.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing as mp
import os
import signal
import threading
import time
from typing import Any

import numpy as np

from mfgait.errors import BackendError
from mfgait.robot.outcome import TrialFunction, TrialOutcome, build_trial_function

_WORKER_FN: TrialFunction | None = None

SIM_STREAM = 1  # seed streams: sim repetitions, the proxy's real trials and calibration differ
REAL_STREAM = 2
CALIBRATE_STREAM = 3


def trial_seed(seed: int, stream: int, number: int, rep: int = 0) -> int:
    """A 31-bit seed for repetition ``rep`` of trial ``number`` on a stream, from the experiment seed."""
    ss = np.random.SeedSequence([int(seed), int(stream), int(number), int(rep)])
    return int(ss.generate_state(1, dtype=np.uint32)[0] & 0x7FFFFFFF)


def _watch_parent(parent: int) -> None:
    while True:  # a killed main process must not leave its workers running
        time.sleep(0.5)
        if os.getppid() != parent:
            os._exit(0)


def _init_worker(spec: str | None, world: str, overrides: dict, protocol: dict, plane: str) -> None:
    global _WORKER_FN
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is handled by the main process
    threading.Thread(target=_watch_parent, args=(os.getppid(),), daemon=True).start()
    _WORKER_FN = build_trial_function(spec, world, overrides, protocol, plane)


def _run_in_worker(gains: dict[str, float], seed: int) -> TrialOutcome:
    assert _WORKER_FN is not None, "worker not initialized"
    out = _WORKER_FN(gains, seed)
    out.seed = seed
    return out


class SimBatch:
    """Runs batches of simulated trials; ``close()`` (or ``with``) shuts the workers down."""

    def __init__(
        self,
        runner: str | None,
        world: str,
        overrides: dict[str, Any],
        protocol: dict[str, float],
        plane: str,
        workers: int = 1,
    ) -> None:
        self.workers = max(1, int(workers))
        self._args = (runner, world, dict(overrides), dict(protocol), plane)
        self._pool: cf.ProcessPoolExecutor | None = None
        self._local: TrialFunction | None = None

    def _ensure(self) -> None:
        if self.workers == 1:
            if self._local is None:
                self._local = build_trial_function(*self._args)
        elif self._pool is None:
            ctx = mp.get_context("spawn")  # no fork of a process holding threads, SQLite or MuJoCo state
            self._pool = cf.ProcessPoolExecutor(
                max_workers=self.workers, mp_context=ctx, initializer=_init_worker, initargs=self._args
            )

    def run(self, gains: dict[str, float], seeds: list[int]) -> list[TrialOutcome]:
        """Run one trial per seed with ``gains``; results in seed order."""
        self._ensure()
        if self._pool is None:
            outs = []
            for s in seeds:
                o = self._local(gains, s)
                o.seed = s
                outs.append(o)
            return outs
        try:
            futures = [self._pool.submit(_run_in_worker, gains, s) for s in seeds]
            return [f.result() for f in futures]
        except cf.process.BrokenProcessPool as exc:
            self._pool = None
            raise BackendError(
                f"a simulation worker process died ({exc}); the trial stays pending: rerun the same command to "
                "resume, or use --workers 1 to run the simulation in the main process"
            ) from None

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def __enter__(self) -> SimBatch:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
