"""Simulations during a real trial: the asynchronous learning loop (``[real] async = true``).

A supervised real trial takes minutes (set-up, 13 s of walking, reset); a simulated evaluation seconds.
The sequential loop of :mod:`mfgait.experiment.learn` idles while the robot walks. This loop hands each
real trial to a worker thread (which waits on the operator or the command backend) and meanwhile keeps
asking the study for *simulation-only* MF-ES proposals, with the pending real trial added to the history at
the cost GP's believed value (in the GP's units, with the hyperparameters the proposal fits on the
complete data; the fall data unchanged) — the kriging believer of Ginsbourger, Le Riche and Carraro (2010), see
:mod:`mfgait.bo.fantasy` — so the simulations go where the pending real trial will not already tell. When
the real result comes back it is merged: the next proposal uses it, and MF-ES may choose the next real
trial. Only one real trial is out at a time (one robot).

Nothing is lost on a kill:

* every result, simulated or real, is told (committed) by the main thread before its next proposal, with
  exactly the sequential loop's code (:meth:`Learner._evaluate_sim`, :meth:`Learner._tell_real`); the
  worker thread only calls the backend and never touches the study;
* a real trial still out when the process dies stays ``running`` in the study and is asked again first on
  resume (like every pending trial), while simulations go on around it. A real result that came back
  during the simulation or proposal then in progress (seconds) is taken in right after it; a kill inside
  that window means the real trial is asked again.

A Ctrl-C with a real trial out ends the loop as in the sequential one (the proposal in progress is stored
first, :func:`mfgait.interrupts.deferred`); the worker is interrupted too, so a command backend stops its
process group (killed if it has not stopped after ``STOP_WAIT_SECONDS``), and the real trial stays pending.

Not reproducible from the seed alone: how many simulations fit into one real trial depends on wall time.
That is why the default is the sequential loop (``async = false``), which gives the same trials for the
same seed and history.
"""

from __future__ import annotations

import ctypes
import sys
import threading
import time
from typing import TextIO

from mfgait import interrupts
from mfgait.errors import AbortRequested, ProposalRefused, RepeatedFailures
from mfgait.experiment.learner import MAX_CONSECUTIVE_FAILURES, Learner, LearnSummary
from mfgait.experiment.study_setup import SimAsReal
from mfgait.robot.base import RealBackend, RealRequest, RealResult
from mfgait.study import Trial

# after a Ctrl-C, how long the backend call still out may take to stop on its own before its process group is
# killed: the CLI promises an exit within 5 s of the first Ctrl-C (tests/test_interrupts_slow.py), and the
# simulation batch's own clean-up takes part of that
STOP_WAIT_SECONDS = 2.0


class _LockedOut:
    """A text stream shared by the main and the worker thread: whole lines, never interleaved."""

    def __init__(self, out: TextIO) -> None:
        self._out = out
        self._lock = threading.Lock()

    def write(self, text: str) -> int:
        with self._lock:
            return self._out.write(text)

    def flush(self) -> None:
        with self._lock:
            self._out.flush()


class _RealJob:
    """One real trial's backend call in a worker thread; the main thread tells its result."""

    def __init__(self, real: RealBackend, request: RealRequest, trial: Trial, rerun: bool) -> None:
        self.trial = trial
        self.rerun = rerun
        self.t0 = time.perf_counter()
        self.result: RealResult | None = None
        self.error: BaseException | None = None
        self.done = threading.Event()
        self._call = (real, request)
        # a daemon thread: a Ctrl-C or a kill of the learner never waits for the robot
        self.thread = threading.Thread(target=self._run, name=f"mfgait-real-{trial.number}", daemon=True)
        self.thread.start()

    def _run(self) -> None:
        real, request = self._call
        try:
            self.result = real.run(request)
        except BaseException as exc:  # TrialFailed, AbortRequested, or a bug: handled by the main thread
            self.error = exc
        finally:
            self.done.set()


class AsyncLearner(Learner):
    """:class:`Learner` with the asynchronous loop (see the module docstring)."""

    def __init__(self, cfg, study, sim, real, out: TextIO | None = None) -> None:
        super().__init__(cfg, study, sim, real, _LockedOut(out if out is not None else sys.stdout))
        self._job: _RealJob | None = None
        self.sims_during_real = 0

    def header(self, new: bool) -> None:
        super().header(new)
        self.say("  asynchronous: simulations go on while a real trial is out (pending point fantasized at its "
                 "predicted mean, kriging believer)")

    def _submit(self, trial: Trial, rerun: bool) -> None:
        self.say(f"{trial.number:3d}  real    out to the {self.real.name} backend; simulations go on meanwhile")
        self._job = _RealJob(self.real, self.real_request(trial), trial, rerun)

    def _collect(self, wait: bool = False) -> tuple[bool, bool | None]:
        """Tell a finished real trial (the sequential loop's code): (aborted, ok), ok None if none finished."""
        job = self._job
        if job is None or not (job.done.wait() if wait else job.done.is_set()):
            return False, None
        job.thread.join()
        self._job = None
        trial, exc = job.trial, job.error
        if isinstance(exc, AbortRequested):
            self.study.abandon(trial, f"aborted: {exc}")
            self.say(f"aborted: {exc}; trial #{trial.number} abandoned. Rerun the same command to go on.")
            return True, None
        if isinstance(exc, Exception):  # TrialFailed or any other error of the backend: a failed trial
            return False, self._real_failed(trial, exc, job.rerun, job.t0)
        if exc is not None:  # KeyboardInterrupt / SystemExit in the worker
            raise exc
        assert job.result is not None
        return False, self._tell_real(trial, job.result, job.rerun, job.t0)

    def run(self) -> LearnSummary:
        try:
            return self._run()
        except BaseException:  # a Ctrl-C (or an error) of the main thread while a real trial may be out
            self._stop_job()
            raise

    def _stop_job(self) -> None:
        """Stop the backend call still out: interrupt the worker thread as a Ctrl-C would the sequential loop
        (the command backend then stops its process group, see :mod:`mfgait.robot.process`), wait for it at
        most ``STOP_WAIT_SECONDS``, then run the emergency stops (SIGKILL of the command's group). The real
        trial stays pending, so the next run asks it again; nothing of it is told."""
        job, self._job = self._job, None
        if job is None or job.done.is_set():
            return
        ident = job.thread.ident
        if ident is not None:  # raised in the worker at its next Python bytecode (e.g. its 1 s wait loop)
            ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(ident), ctypes.py_object(KeyboardInterrupt))
        if not job.done.wait(STOP_WAIT_SECONDS):
            interrupts.run_emergency_stops()
            job.done.wait(STOP_WAIT_SECONDS)

    def _run(self) -> LearnSummary:
        t0 = time.perf_counter()
        study = self.study
        evaluated = 0
        fails = {"sim": 0, "real": 0}
        aborted = False
        pend = study.pending()
        if pend:
            self.say(f"resuming: {len(pend)} pending trial(s) (asked, never told) will be evaluated first: "
                     + ", ".join(f"#{t.number} ({t.source})" for t in pend))

        def count(source: str, ok: bool, number: int) -> None:
            nonlocal evaluated
            evaluated += 1
            fails[source] = 0 if ok else fails[source] + 1
            if fails[source] >= MAX_CONSECUTIVE_FAILURES:
                raise RepeatedFailures(f"{fails[source]} {source} trials in a row failed (last: "
                                   f"{study.trial(number).reason}); stopping. Fix it and rerun the same command.")

        while True:
            job = self._job
            stopped, ok = self._collect()
            if stopped:
                aborted = True
                break
            if ok is not None:
                count("real", ok, job.trial.number)
            out = self._job.trial.number if self._job is not None else None
            pend = [t for t in study.pending() if t.number != out]
            rerun_sim = [t for t in pend if t.source == "sim"]
            if rerun_sim:
                count("sim", self.evaluate(rerun_sim[0], rerun=True), rerun_sim[0].number)
                continue
            if pend and self._job is None:  # a real trial left pending by an earlier run: out again
                self._submit(pend[0], rerun=True)
                continue
            if self._job is not None and (study.should_stop() is not None or study.waiting()):
                # a stop, or enqueued points (handed out before any proposal, maybe real ones), wait for the
                # real trial that is out
                job = self._job
                aborted, ok = self._collect(wait=True)  # the stop waits for the real trial out
                if aborted:
                    break
                count("real", bool(ok), job.trial.number)
                continue
            if self._job is None and study.should_stop() is not None:
                break
            try:
                with interrupts.deferred():  # a Ctrl-C waits for the proposal to be stored (see interrupts)
                    if self._job is None:
                        trial = study.ask(new=True)
                    else:
                        trial = study.ask(new=True, fantasize_pending=True, only_sources=("sim",))
            except ProposalRefused:  # no real trial the fall budget covers: the stop (study.stop_reason)
                break
            if self._job is not None:
                self.sims_during_real += 1
            if trial.source == "real":
                self._submit(trial, rerun=False)
            else:
                count("sim", self.evaluate(trial), trial.number)
        summary = self.summary(aborted=aborted, seconds=time.perf_counter() - t0, evaluated=evaluated)
        summary.extra["sims_during_real"] = self.sims_during_real
        self.print_summary(summary)
        return summary


def asynchronous_learner(learner: Learner) -> Learner:
    """The asynchronous form of ``learner``, or ``learner`` itself (with a note) where it cannot apply:
    no simulation source, a method other than MF-ES, or the simulation standing in for the real robot."""
    why = None
    if learner.study.method != "mfes" or "sim" not in learner.study.sources or learner.sim is None:
        why = f"the study has no simulation source to run meanwhile (method {learner.study.method})"
    elif isinstance(learner.real, SimAsReal):
        why = "[real] backend = \"sim\" is itself a simulation"
    if why is not None:
        learner.say(f"note: [real] async = true has no effect: {why}; learning sequentially")
        return learner
    return AsyncLearner(learner.cfg, learner.study, learner.sim, learner.real, learner.out)
