"""Running the evaluation trials of Sec. 6.2.3: which trials, with which gains, in parallel workers.

An evaluation compares two gain sets, ``optimized`` and ``default``, on the same seeds (paired trials):

- ``standard``: ``trials`` runs of the learning protocol (walk in place, then forward; Sec. 6.1), for the costs
  (Fig. 6.6 right) and, from the first five, the deviations over time, phase plots and averages (6.7 to 6.9);
- ``long``: five runs of 25 s (Fig. 6.10);
- ``obstacle``: one run per gain set over small obstacles on the floor (Fig. 6.11, 6.12);
- ``suite:<class>``: the robustness suite, ``suite_trials`` runs per class of
  :data:`mfgait.sim.disturbance_classes.SUITE_CLASSES` (strips, pushes, a long walk, a slope), each with the
  disturbance drawn from its seed (:func:`mfgait.sim.disturbance_classes.draw_disturbance`), both gain sets on
  the same seeds; the statistics are :mod:`mfgait.report.robustness`'s.

A *log runner factory* ``"module:attr"`` is called once per process as ``factory(world=..., overrides=...)``
and returns ``fn(gains, seed, protocol, disturbance) -> TrialLog``; ``disturbance`` is None, the obstacle test's
``{"obstacles": True}`` or a suite draw ``{"world": overrides, "draw": Disturbance.to_dict()}`` (world overrides
to add for this trial). The default runs the MuJoCo robot of
:mod:`mfgait.sim`; tests and other simulators can name their own.
"""

from __future__ import annotations

import concurrent.futures as cf
import importlib
import multiprocessing as mp
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mfgait.errors import ConfigError
from mfgait.report.evaluation import EvalTrace, trace_from_log
from mfgait.sim.protocol import TrialConfig

DEFAULT_LOG_RUNNER = "mfgait.report.eval_run:mujoco_log_runner"
GROUPS = ("optimized", "default")
OBSTACLE_DISTURBANCE: dict[str, Any] = {"obstacles": True}  # see OBSTACLES

LogFunction = Callable[[dict[str, float], int, dict[str, float], dict | None], Any]


#: The obstacle test's field (Fig. 6.11): a thin strip, 5 mm high and 2 cm deep, across the path at x = 0.45 m,
#: which the robot reaches about 2.4 s after the forward start. Higher or more strips (8 mm, three strips)
#: made the simulated robot fall or oscillate to the end of the trial with the default gains; this one gives a
#: large deviation at the contact and a recovery, as in Fig. 6.12.
OBSTACLES: list[dict[str, float]] = [{"x": 0.45, "y": 0.0, "sx": 0.02, "sy": 0.6, "height": 0.005}]


class ContactRecorder:
    """A :class:`mfgait.sim.SimRunner` recorder that notes the first tick with a contact on an obstacle geom.

    The runner calls ``frame(model, data)`` after every control tick, settle ticks first; ``contact_time``
    converts the first contact's tick to log time.
    """

    def __init__(self, settle_ticks: int, dt: float) -> None:
        self.settle_ticks = settle_ticks
        self.dt = dt
        self.frames = 0
        self.first: int | None = None
        self._ids: set[int] | None = None

    def frame(self, model, data) -> None:
        if self._ids is None:
            import mujoco

            self._ids = set()
            for i in range(model.ngeom):
                name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, i) or ""
                if name.startswith("obstacle"):
                    self._ids.add(i)
        if self.first is None and self._ids:
            for k in range(data.ncon):
                c = data.contact[k]
                if c.geom1 in self._ids or c.geom2 in self._ids:
                    self.first = self.frames
                    break
        self.frames += 1

    @property
    def contact_time(self) -> float | None:
        if self.first is None or self.first < self.settle_ticks:
            return None
        return (self.first - self.settle_ticks) * self.dt


def mujoco_log_runner(world: str, overrides: dict[str, Any]) -> LogFunction:
    """Trial logs from the MuJoCo robot (:func:`mfgait.sim.run_trial`); the obstacle test adds
    :data:`OBSTACLES` to the world and stores the first obstacle contact as ``meta["obstacle_contact_time"]``."""
    from mfgait.sim import CONTROL_DT, SimRunner, TrialConfig, get_world, run_trial

    def run(gains: dict[str, float], seed: int, protocol: dict[str, float], disturbance: dict | None):
        trial = TrialConfig(walk_in_place=float(protocol["walk_in_place"]),
                            walk_forward=float(protocol["walk_forward"]))
        ov = dict(overrides)
        recorder = None
        if disturbance and disturbance.get("obstacles"):
            ov["obstacles"] = [dict(o) for o in OBSTACLES]
        if disturbance and disturbance.get("world"):
            ov.update(disturbance["world"])
        if ov.get("obstacles"):
            recorder = ContactRecorder(int(round(trial.settle / CONTROL_DT)), CONTROL_DT)
        if disturbance and disturbance.get("world"):  # one world per draw: not kept in run_trial's cache
            res = SimRunner(get_world(world, ov)).run(gains, seed, trial, recorder=recorder, log_joints=False)
        else:
            res = run_trial(gains, world, seed, trial, world_overrides=ov or None, recorder=recorder,
                            log_joints=False)
        if recorder is not None:
            res.log.meta["obstacle_contact_time"] = recorder.contact_time
        return res.log

    return run


def load_log_runner(spec: str | None) -> Callable[..., LogFunction]:
    """Import a log runner factory from ``"module:attr"``."""
    spec = spec or DEFAULT_LOG_RUNNER
    modname, _, attr = spec.partition(":")
    try:
        mod = importlib.import_module(modname)
    except ImportError as exc:
        raise ConfigError(f"--runner {spec!r}: cannot import module {modname!r} ({exc})") from None
    fn = getattr(mod, attr, None)
    if not callable(fn):
        raise ConfigError(f"--runner {spec!r}: module {modname!r} has no callable {attr!r}")
    return fn


def penalty_of(theta: np.ndarray, p: dict[str, Any]) -> float:
    """nu(theta) (5.6) with s, gamma, lambda and theta_max from ``p`` (:func:`mfgait.cost.penalty`)."""
    from mfgait.cost import penalty

    theta = np.asarray(theta, dtype=float)
    return float(penalty(theta, s=p["s"], gamma=p["gamma"], lam=p["lam"], theta_max=p["theta_max"]))


@dataclass
class EvalSetup:
    """Everything an evaluation run needs; JSON-able (it is written to the results)."""

    param_names: list[str]
    optimized: dict[str, float]
    default: dict[str, float]
    fixed_gains: dict[str, float]
    plane: str = "sagittal"
    world: str = "proxy"
    overrides: dict[str, Any] = field(default_factory=dict)
    penalty: dict[str, Any] = field(default_factory=dict)
    penalty_origin: str = ""
    walk_in_place: float = TrialConfig.walk_in_place
    walk_forward: float = TrialConfig.walk_forward
    long_duration: float = 25.0
    trials: int = 15
    traces: int = 5  # trials shown in the time, phase and average plots, and long trials
    obstacle_trials: int = 1
    seed: int = 1000
    runner: str | None = None
    source: str = ""
    suite: list[str] = field(default_factory=list)  # robustness suite classes (mfgait.sim.disturbance_classes)
    suite_trials: int = 25  # trials per suite class and gain set
    # the study's [protocol] ({"disturbances": [...], "weights": ...}): the standard trials draw their disturbance
    # from their seed (the same for both gain sets), so the costs are the protocol's; None: the flat protocol
    trial_protocol: dict[str, Any] | None = None

    def gains(self, group: str) -> dict[str, float]:
        out = dict(self.fixed_gains)
        out.update(self.optimized if group == "optimized" else self.default)
        return out

    def penalty_value(self, group: str) -> float:
        params = self.optimized if group == "optimized" else self.default
        return penalty_of(np.array([params[n] for n in self.param_names]), self.penalty)

    def protocol(self, test: str) -> dict[str, float]:
        if test == "long":
            return {"walk_in_place": self.walk_in_place, "walk_forward": self.long_duration - self.walk_in_place}
        if test.startswith(SUITE_PREFIX):
            from mfgait.sim.disturbance_classes import SUITE_CLASSES

            return {"walk_in_place": self.walk_in_place, "walk_forward": SUITE_CLASSES[suite_class(test)].walk_forward}
        return {"walk_in_place": self.walk_in_place, "walk_forward": self.walk_forward}


SUITE_PREFIX = "suite:"
SUITE_SEED_STREAM = 30_000  # suite trial i of every class has seed setup.seed + SUITE_SEED_STREAM + i


def suite_class(test: str) -> str:
    """``"suite:strip_5mm"`` -> ``"strip_5mm"``."""
    return test[len(SUITE_PREFIX):]


@dataclass(frozen=True)
class Job:
    group: str
    test: str
    index: int
    seed: int


def plan_jobs(setup: EvalSetup) -> list[Job]:
    """The trials of an evaluation; both gain sets get the same seeds (paired comparison)."""
    jobs = []
    for test, n, stream in (
        ("standard", setup.trials, 0),
        ("long", setup.traces, 10_000),
        ("obstacle", setup.obstacle_trials, 20_000),
    ):
        for i in range(n):
            for g in GROUPS:
                jobs.append(Job(g, test, i, setup.seed + stream + i))
    for name in setup.suite:
        for i in range(setup.suite_trials):
            for g in GROUPS:
                jobs.append(Job(g, SUITE_PREFIX + name, i, setup.seed + SUITE_SEED_STREAM + i))
    return jobs


def suite_disturbance(job: Job) -> dict[str, Any] | None:
    """The runner's ``disturbance`` argument of a suite job (None for other jobs)."""
    if not job.test.startswith(SUITE_PREFIX):
        return None
    from mfgait.sim.disturbance_classes import draw_disturbance

    draw = draw_disturbance(suite_class(job.test), job.seed)
    return {"world": draw.world, "draw": draw.to_dict()}


def protocol_disturbance(setup: EvalSetup, job: Job) -> dict[str, Any] | None:
    """The runner's ``disturbance`` argument of a standard trial under the study's ``[protocol]`` (None: flat)."""
    p = setup.trial_protocol
    if job.test != "standard" or not p or not p.get("disturbances"):
        return None
    from mfgait.sim.disturbance_classes import draw_protocol

    draw = draw_protocol(list(p["disturbances"]), p.get("weights"), job.seed)
    return {"world": draw.world, "draw": draw.to_dict()}


def add_suite_metrics(trace: EvalTrace, draw: dict[str, Any]) -> EvalTrace:
    """Onset, band, time to recover and deviation integral of a suite trial into ``trace.extra``."""
    from mfgait.report.robustness import WINDOW, trial_metrics

    kind = draw.get("onset_kind")
    if kind == "contact":
        onset = trace.contact_time
    elif kind == "push":
        onset = draw.get("onset")
    else:
        onset = trace.forward_start
    single = kind in ("contact", "push")  # one disturbance to recover from (not the long walk, not the slope)
    trace.extra = {**trace.extra, "disturbance": draw,
                   **trial_metrics(trace.t, trace.dev, onset, trace.fell, window=WINDOW if single else None,
                                   recovery=single)}
    return trace


_FN: LogFunction | None = None
_SETUP: EvalSetup | None = None


def _init(setup: EvalSetup) -> None:
    global _FN, _SETUP
    _SETUP = setup
    _FN = load_log_runner(setup.runner)(world=setup.world, overrides=dict(setup.overrides))


def _run(job: Job) -> EvalTrace:
    assert _FN is not None and _SETUP is not None
    s = _SETUP
    dist = dict(OBSTACLE_DISTURBANCE) if job.test == "obstacle" else (
        suite_disturbance(job) or protocol_disturbance(s, job))
    log = _FN(s.gains(job.group), job.seed, s.protocol(job.test), dist)
    tr = trace_from_log(log, group=job.group, test=job.test, seed=job.seed, plane=s.plane,
                        penalty=s.penalty_value(job.group))
    if dist is not None and "draw" in dist:
        if job.test.startswith(SUITE_PREFIX):
            add_suite_metrics(tr, dist["draw"])
        else:
            tr.extra = {**tr.extra, "disturbance": dist["draw"]}
    return tr


def run_jobs(setup: EvalSetup, jobs: list[Job], workers: int = 1, progress=None) -> list[EvalTrace]:
    """Run the jobs (in ``workers`` processes when > 1); results in job order; progress on stderr."""
    say = progress or (lambda msg: print(msg, file=sys.stderr, flush=True))
    out: list[EvalTrace | None] = [None] * len(jobs)

    def report(k: int, tr: EvalTrace) -> None:
        j = jobs[k]
        fell = f", FELL at {tr.fall_time:.2f} s" if tr.fell and tr.fall_time is not None else (
            ", FELL" if tr.fell else "")
        say(f"[{sum(o is not None for o in out)}/{len(jobs)}] {j.test} {j.group} #{j.index} seed {j.seed}: "
            f"cost {tr.cost:.3f} (integral {tr.integral:.3f}){fell}")

    if workers <= 1:
        _init(setup)
        for k, job in enumerate(jobs):
            out[k] = _run(job)
            report(k, out[k])
        return out  # type: ignore[return-value]
    ctx = mp.get_context("spawn")
    with cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_init, initargs=(setup,)) as ex:
        futs = {ex.submit(_run, job): k for k, job in enumerate(jobs)}
        for fut in cf.as_completed(futs):
            k = futs[fut]
            out[k] = fut.result()
            report(k, out[k])
    return out  # type: ignore[return-value]
