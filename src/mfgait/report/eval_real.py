"""The evaluation of Sec. 6.2.3 on the real robot: the same trials as in simulation, run by a real backend.

The thesis compared learned and manual gains on the robot (Fig. 6.6 to 6.12). Here the trials of
:func:`mfgait.report.eval_run.plan_jobs` (standard, long, obstacle; both gain sets on paired seeds) go one by
one to the study's real backend (``[real] backend = "operator"``: the operator is asked trial by trial;
``"command"``: the lab's script runs each trial). A trial's result is a log file (its fused-angle series gives
the deviation and phase plots) or a measured cost (it enters the cost statistics only), a fall, or a skip.

An evaluation is stored like a study, in its own SQLite file ``evaluation.db`` in the output folder (a
:class:`mfgait.study.Study` whose trial ``k`` is job ``k``, enqueued at creation; the trace of each trial is its
``raw`` JSON): every result is committed before the next trial, so an evaluation killed at any moment and run
again with the same command resumes with the first trial without a result (a trial interrupted mid-way is
asked again). The study's parameter bounds only span the two gain sets; it never proposes anything.
``mfgait trials runs/x-evaluation/evaluation.db`` lists the trials.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from mfgait.errors import ConfigError
from mfgait.jsonsafe import to_jsonable
from mfgait.report.eval_run import (
    EvalSetup,
    Job,
    add_suite_metrics,
    plan_jobs,
    protocol_disturbance,
    suite_class,
    suite_disturbance,
)
from mfgait.report.evaluation import EvalTrace, trace_from_log
from mfgait.robot.base import RealBackend, RealRequest, TrialFailed
from mfgait.study import Study, TrialState

STORE_NAME = "evaluation.db"
REAL_BACKENDS = ("operator", "command")
_SERIES = ("t", "dev", "ddev")
_IGNORED = ("source",)  # setup fields that may differ between runs of one evaluation (a description)


def make_backend(real: dict[str, Any], workdir: Path) -> RealBackend:
    """The real backend of a study's stored ``[real]`` config (operator console or external command)."""
    backend = real.get("backend")
    if backend == "operator":
        from mfgait.robot.operator import OperatorConsole

        return OperatorConsole()
    if backend == "command":
        from mfgait.robot.command import CommandBackend

        return CommandBackend(list(real.get("command") or []), workdir, str(real.get("params_via") or "file"),
                              real.get("timeout"))
    raise ConfigError(f"[real] backend = {backend!r}: the real-robot evaluation needs 'operator' or 'command'")


def trace_to_raw(tr: EvalTrace) -> dict[str, Any]:
    d = asdict(tr)
    for k in _SERIES:
        d[k] = np.asarray(d[k], dtype=float).tolist()
    return to_jsonable(d)


def trace_from_raw(d: dict[str, Any]) -> EvalTrace:
    d = dict(d)
    for k in _SERIES:
        d[k] = np.asarray(d.get(k) or [], dtype=float)
    d["integral"] = float("nan") if d.get("integral") is None else float(d["integral"])
    return EvalTrace(**d)


def _bounds(setup: EvalSetup) -> dict[str, tuple[float, float]]:
    out = {}
    for n in setup.param_names:
        lo, hi = sorted((float(setup.optimized[n]), float(setup.default[n])))
        out[n] = (lo, hi) if hi > lo else (lo - 0.5 * max(abs(lo), 1.0), hi + 0.5 * max(abs(hi), 1.0))
    return out


def _setup_dict(setup: EvalSetup) -> dict[str, Any]:
    d = {k: v for k, v in to_jsonable(dict(setup.__dict__)).items() if k not in _IGNORED}
    if not setup.suite:  # an evaluation without the suite stores what it stored before the suite existed
        d.pop("suite", None)
        d.pop("suite_trials", None)
    if not setup.trial_protocol:
        d.pop("trial_protocol", None)
    return d


def open_store(path: Path, setup: EvalSetup, jobs: list[Job]) -> tuple[Study, bool]:
    """Create the evaluation's study with one enqueued trial per job, or resume it (same setup required)."""
    want = _setup_dict(setup)
    if path.exists():
        store = Study.load(path)
        stored = (store.options or {}).get("evaluation") or {}
        for key in sorted(set(want) | set(stored)):
            if stored.get(key) != want.get(key):
                store.close()
                raise ConfigError(f"{path}: this evaluation was started with {key} = {stored.get(key)!r}, now "
                                  f"{want.get(key)!r}; use another --out folder for a different evaluation")
        new = False
    else:
        store = Study.create(path, _bounds(setup), {"real": 1.0}, method="random", seed=int(setup.seed),
                             options={"evaluation": want}, name="evaluation")
        new = True
    for k in range(len(store.trials), len(jobs)):  # also completes an enqueue cut short by a kill
        store.enqueue(_params(setup, jobs[k]), "real")
    return store, new


def _params(setup: EvalSetup, job: Job) -> dict[str, float]:
    vals = setup.optimized if job.group == "optimized" else setup.default
    return {n: float(vals[n]) for n in setup.param_names}


def _title(job: Job, k: int, n: int, setup: EvalSetup) -> str:
    draw = suite_disturbance(job)
    if draw is not None:
        what = f"robustness trial {suite_class(job.test)} ({draw['draw']['instruction']})"
    else:
        what = {"standard": "standard trial", "long": f"long trial ({setup.long_duration:g} s)",
                "obstacle": "obstacle trial (put the obstacle strip across the path)"}[job.test]
    return f"evaluation {k + 1} of {n}: {what} #{job.index + 1} with the {job.group} gains (seed {job.seed})"


def _result_trace(setup: EvalSetup, job: Job, result: Any) -> EvalTrace:
    penalty = setup.penalty_value(job.group)
    if result.log_path:
        from mfgait.cost import read_log

        tr = trace_from_log(read_log(result.log_path), group=job.group, test=job.test, seed=job.seed,
                            plane=setup.plane, penalty=penalty)
    else:
        empty = np.zeros(0)
        integral = float("nan") if result.cost is None else float(result.cost)
        tr = EvalTrace(job.group, job.test, job.seed, empty, empty, empty, integral, penalty, fell=bool(result.fell))
    draw = suite_disturbance(job)
    if draw is not None:
        if len(tr.t) > 1:
            add_suite_metrics(tr, draw["draw"])
        else:  # a cost without a log: the fall counts, recovery and deviation integral are unknown
            tr.extra = {**tr.extra, "disturbance": draw["draw"], "onset": None, "band": None,
                        "recovery_time": None, "deviation_integral": None}
    return tr


def run_real_jobs(setup: EvalSetup, store: Study, jobs: list[Job], backend: RealBackend,
                  say: Callable[[str], None] | None = None) -> list[EvalTrace]:
    """Run every job without a stored result on ``backend``, committing each; return the traces of all jobs
    with a result, in job order. An abort (:class:`mfgait.errors.AbortRequested`) propagates and leaves the
    interrupted trial to be asked again on the next run."""
    say = say or (lambda msg: print(msg, file=sys.stderr, flush=True))
    n = len(jobs)
    for k, job in enumerate(jobs):
        t = store.trial(k)
        if t.params != _params(setup, job):
            raise ConfigError(f"{store.path}: trial {k} is not job {k} of this evaluation; use another --out folder")
        if t.state not in TrialState.OPEN:
            continue
        if t.state == TrialState.WAITING:
            t = store.ask(new=True)
            if t.number != k:
                raise ConfigError(f"{store.path}: expected to run trial {k}, the store handed out {t.number}")
        request = RealRequest(number=k, params=dict(t.params), gains=setup.gains(job.group), plane=setup.plane,
                              seed=job.seed, protocol=setup.protocol(job.test),
                              penalty=setup.penalty_value(job.group),
                              n_real_done=sum(1 for x in store.trials if x.state not in TrialState.OPEN),
                              max_real=n, title=_title(job, k, n, setup),
                              disturbance=(suite_disturbance(job) or protocol_disturbance(setup, job) or {}
                                           ).get("draw"))
        try:
            result = backend.run(request)
        except TrialFailed as exc:
            store.fail(t, str(exc))
            say(f"[{k + 1}/{n}] {job.test} {job.group} #{job.index}: FAILED: {exc}")
            continue
        if result.kind == "skip":
            store.fail(t, "skipped by the operator", user_attrs={"skipped": True})
            say(f"[{k + 1}/{n}] {job.test} {job.group} #{job.index}: skipped")
            continue
        trace = _result_trace(setup, job, result)
        attrs = {"group": job.group, "test": job.test, "index": job.index, "seed": job.seed,
                 "fell": bool(trace.fell), "backend": backend.name, "log_path": result.log_path}
        if math.isfinite(trace.cost):
            store.tell(t, trace.cost, user_attrs=attrs, raw=trace_to_raw(trace))
            note = f"cost {trace.cost:.3f} (integral {trace.integral:.3f})" + (", FELL" if trace.fell else "")
        else:  # a fall without a measured cost: no value, but the fall counts
            store.fail(t, "the robot fell (no cost measured)", user_attrs=attrs | {"trace": trace_to_raw(trace)})
            note = "FELL (no cost)"
        say(f"[{k + 1}/{n}] {job.test} {job.group} #{job.index} seed {job.seed}: {note}")
    return stored_traces(store)


def stored_traces(store: Study) -> list[EvalTrace]:
    """The traces of the evaluation's trials with a result (a told cost, or a fall without one), in order."""
    out = []
    for t in store.trials:
        if t.state == TrialState.COMPLETE and isinstance(t.raw, dict):
            out.append(trace_from_raw(t.raw))
        elif t.state == TrialState.FAIL and isinstance(t.user_attrs.get("trace"), dict):
            out.append(trace_from_raw(t.user_attrs["trace"]))
    return out


def run_real_evaluation(setup: EvalSetup, out: Path, backend: RealBackend,
                        say: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Run (or resume) the real-robot evaluation stored in ``out/evaluation.db`` and write its results."""
    from mfgait.report.eval_report import write_results

    jobs = plan_jobs(setup)
    store, new = open_store(Path(out) / STORE_NAME, setup, jobs)
    try:
        done = sum(1 for t in store.trials if t.state not in TrialState.OPEN)
        (say or (lambda m: print(m, file=sys.stderr, flush=True)))(
            f"{'new' if new else 'resumed'} real-robot evaluation {store.path}: {done} of {len(jobs)} trials done")
        traces = run_real_jobs(setup, store, jobs, backend, say)
    finally:
        store.close()
    return write_results(Path(out), setup, traces)
