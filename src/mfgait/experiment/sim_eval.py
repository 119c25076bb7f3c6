"""Batches of N simulated trials (the sim source, Eq. 5.1, 5.9, 5.10), in parallel through an executor.

Each worker process (of a local pool or a Dask cluster) builds its trial function (and so its MuJoCo
model) once, at its first trial, and then runs trials by (gains, seed). With ``workers = 1`` the trials
run in this process. Seeds are derived from the experiment seed, the trial number and the repetition index, so
re-running a pending batch after a crash gives exactly the same trials.
"""

from __future__ import annotations

import concurrent.futures as cf
import json
import threading
from typing import Any

import numpy as np

from mfgait.errors import BackendError
from mfgait.experiment.executors import InlineExecutor, make_executor
from mfgait.robot.outcome import TrialFunction, TrialOutcome, build_trial_function, call_trial

_LOCAL = threading.local()  # per process and thread: the trial functions built there

SIM_STREAM = 1  # seed streams: sim repetitions, the proxy's real trials, calibration and probes differ
REAL_STREAM = 2
CALIBRATE_STREAM = 3
PROBE_STREAM = 4


def trial_seed(seed: int, stream: int, number: int, rep: int = 0) -> int:
    """A 31-bit seed for repetition ``rep`` of trial ``number`` on a stream, from the experiment seed."""
    ss = np.random.SeedSequence([int(seed), int(stream), int(number), int(rep)])
    return int(ss.generate_state(1, dtype=np.uint32)[0] & 0x7FFFFFFF)


def _setup_key(setup: tuple) -> str:
    return json.dumps(list(setup), sort_keys=True, default=repr)


def run_trial(setup: tuple, gains: dict[str, float], seed: int, disturbance: dict | None = None) -> TrialOutcome:
    """One trial in whatever process runs it: the trial function of ``setup`` = (runner, world, overrides,
    protocol, plane) is built once per process and thread (a MuJoCo model is not shared between threads)."""
    cache = getattr(_LOCAL, "fns", None)
    if cache is None:
        cache = _LOCAL.fns = {}
    key = _setup_key(setup)
    fn = cache.get(key)
    if fn is None:
        fn = cache[key] = build_trial_function(*setup)
    out = call_trial(fn, gains, seed, disturbance)
    out.seed = seed
    return out


class SimBatch:
    """Runs batches of simulated trials through an executor (:mod:`mfgait.experiment.executors`).

    ``executor = "process"`` (default): in this process for ``workers = 1``, else a local process pool;
    ``"dask"``: a Dask cluster at ``scheduler`` (``"local"`` starts a LocalCluster of ``workers``).
    ``close()`` (or ``with``) shuts the executor down. An interrupt while a batch runs stops the workers
    at once (the batch is re-run with the same seeds when the study resumes).
    """

    def __init__(
        self,
        runner: str | None,
        world: str,
        overrides: dict[str, Any],
        protocol: dict[str, float],
        plane: str,
        workers: int = 1,
        executor: str = "process",
        scheduler: str | None = None,
        probe: dict[str, Any] | None = None,
        trial_protocol: Any = None,
    ) -> None:
        self.workers = max(1, int(workers))
        # [protocol] (mfgait.experiment.protocol_section.ProtocolConfig): every trial (not a probe) draws its
        # disturbance from its seed; None or inactive: the flat protocol
        self.trial_protocol = trial_protocol
        self.executor = executor
        self.scheduler = scheduler
        self._args = (runner, world, dict(overrides), dict(protocol), plane)
        # robustness probes: the same trial function on the world with the probe's overrides on top
        self._probe_args = None if probe is None else (runner, world, {**overrides, **probe}, dict(protocol), plane)
        self._ex: cf.Executor | None = None
        self._local: dict[int, TrialFunction] = {}

    @property
    def description(self) -> str:
        """Where the trials run, for the learn header."""
        if self._ex is not None:
            return self._ex.description
        if self.executor == "dask":
            return "on a Dask LocalCluster" if (self.scheduler or "local") == "local" else \
                f"on the Dask cluster {self.scheduler}"
        return "in this process" if self.workers == 1 else f"on {self.workers} worker processes"

    def start(self) -> None:
        """Create the executor now (a Dask cluster is connected to or started here), not at the first batch."""
        if self._ex is None:
            self._ex = make_executor(self.executor, self.workers, self.scheduler)

    def _run_local(self, gains: dict[str, float], seed: int, probe: bool = False,
                   disturbance: dict | None = None) -> TrialOutcome:
        fn = self._local.get(probe)
        if fn is None:
            fn = self._local[probe] = build_trial_function(*(self._probe_args if probe else self._args))
        out = call_trial(fn, gains, seed, disturbance)
        out.seed = seed
        return out

    def disturbance(self, seed: int) -> dict | None:
        """The ``[protocol]`` disturbance of the trial with this seed (None: flat)."""
        return None if self.trial_protocol is None else self.trial_protocol.draw(seed)  # draw: None if inactive

    def run(self, gains: dict[str, float], seeds: list[int], probe_seeds: list[int] = ()) -> list[TrialOutcome]:
        """Run one trial per seed with ``gains``, then one robustness probe per ``probe_seeds`` (all at once,
        in parallel); results in that order."""
        if probe_seeds and self._probe_args is None:
            raise ValueError("probe trials asked of a SimBatch without a probe world")
        self.start()
        ex = self._ex
        jobs = [(s, False, self.disturbance(s)) for s in seeds] + [(s, True, None) for s in probe_seeds]
        futures: list[cf.Future] = []
        try:
            if isinstance(ex, InlineExecutor):
                futures = [ex.submit(self._run_local, gains, s, p, d) for s, p, d in jobs]
            else:
                futures = [ex.submit(run_trial, self._probe_args if p else self._args, gains, s, d)
                           for s, p, d in jobs]
            return [f.result() for f in futures]
        except BaseException as exc:
            for f in futures:
                f.cancel()
            broken = isinstance(exc, cf.process.BrokenProcessPool)
            if broken or not isinstance(exc, Exception):  # Ctrl-C: do not wait for the running trials
                self._kill()
            if broken:
                raise BackendError(
                    f"a simulation worker process died ({exc}); the next batch starts new workers (use --workers 1 "
                    "to run the simulation in the main process)"
                ) from None
            raise

    def _kill(self) -> None:
        ex, self._ex = self._ex, None
        if ex is not None:
            ex.kill()

    def close(self) -> None:
        ex, self._ex = self._ex, None
        if ex is not None:
            ex.shutdown(wait=True, cancel_futures=True)
        self._local = {}

    def __enter__(self) -> SimBatch:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
