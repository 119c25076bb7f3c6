"""A fast analytic stand-in for the simulated and proxy robot (tests, demos, CI).

``[sim] runner = "mfgait.experiment.toy:toy_runner"`` replaces MuJoCo by a smooth 2-source cost of
the learned gains: a bowl with its minimum at ``optimum`` (the sim's minimum shifted in the proxy
world), trial-to-trial noise from the seed, and a fall when the gains' norm exceeds ``fall_norm``.
World overrides (``[sim] world`` / ``[real] world``) may set ``optimum`` (list), ``scale``,
``offset``, ``noise``, ``fall_norm`` and ``delay`` (seconds of sleep per trial, to make a trial slow
enough to interrupt in a test). It returns the same :class:`TrialOutcome` as the MuJoCo runner.

A ``[protocol]`` disturbance (:mod:`mfgait.sim.disturbance_classes`) raises the cost (a strip by 2 per mm,
a push by 0.5 per N) and lowers the fall norm by 20%; it is returned in ``extra["disturbance"]``.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from mfgait.robot.outcome import TrialFunction, TrialOutcome

_DEFAULTS = {
    "sim": {"optimum": [1.0, 0.5], "scale": 4.0, "offset": 20.0, "noise": 0.2, "fall_norm": 5.0, "delay": 0.0},
    "proxy": {"optimum": [1.4, 0.3], "scale": 3.0, "offset": 12.0, "noise": 0.5, "fall_norm": 4.5, "delay": 0.0},
}


def toy_runner(world: str, overrides: dict[str, Any], protocol: dict[str, float], plane: str) -> TrialFunction:
    p = dict(_DEFAULTS["proxy" if world == "proxy" else "sim"])
    p.update(overrides)
    opt = np.asarray(p["optimum"], dtype=float)

    def trial(gains: dict[str, float], seed: int, disturbance: dict[str, Any] | None = None) -> TrialOutcome:
        if p["delay"]:
            time.sleep(float(p["delay"]))
        extra_cost, fall_norm = 0.0, float(p["fall_norm"])
        if disturbance is not None:
            w = disturbance.get("world") or {}
            extra_cost = sum(2000.0 * o["height"] for o in w.get("obstacles", [])) + 0.5 * float(
                (w.get("push") or {}).get("force", 0.0))
            fall_norm *= 0.8
        learned = [v for k, v in sorted(gains.items()) if k.endswith((".P", ".D"))]
        x = np.zeros(max(len(learned), opt.size))
        x[: len(learned)] = learned
        o = np.zeros_like(x)
        o[: opt.size] = opt
        rng = np.random.default_rng(seed)
        norm = float(np.linalg.norm(x))
        fell = norm > fall_norm
        cost = float(p["offset"] + p["scale"] * np.sum((x - o) ** 2) + p["noise"] * rng.standard_normal())
        cost = max(cost, 0.0) + extra_cost
        return TrialOutcome(cost=cost * (0.5 if fell else 1.0), fell=fell, fall_time=5.0 if fell else None,
                            distance=1.0, seed=seed,
                            extra={} if disturbance is None else {"disturbance": dict(disturbance)})

    return trial


def crashing_runner(world: str, overrides: dict[str, Any], protocol: dict[str, float], plane: str) -> TrialFunction:
    """A trial function whose process dies (as a simulator crash would), for tests of the worker pool."""

    def trial(gains: dict[str, float], seed: int) -> TrialOutcome:
        import os

        os._exit(3)

    return trial


def raising_runner(world: str, overrides: dict[str, Any], protocol: dict[str, float], plane: str) -> TrialFunction:
    """The toy trial function, raising ``RuntimeError`` when ``FootAngleY.P`` exceeds ``raise_above``
    (a world override, default 2.0): a simulator that fails for some gains, for tests of the loop."""
    limit = float(overrides.get("raise_above", 2.0))
    fn = toy_runner(world, {k: v for k, v in overrides.items() if k != "raise_above"}, protocol, plane)

    def trial(gains: dict[str, float], seed: int) -> TrialOutcome:
        if gains.get("FootAngleY.P", 0.0) > limit:
            raise RuntimeError(f"simulator diverged at FootAngleY.P = {gains['FootAngleY.P']:g}")
        return fn(gains, seed)

    return trial


_CONFIG = """[experiment]
name = "{name}"
plane = "sagittal"
seed = {seed}
[parameters]
"FootAngleY.P" = [0.0, 4.0]
"FootAngleY.D" = [0.0, 4.0]
[sim]
trials = 2
workers = 1
runner = "mfgait.experiment.toy:toy_runner"
[real]
backend = "proxy"
[sources]
sim = 1.0
real = 3.0
[model]
mu_sim = 30.0
mu_eps = -10.0
s_tot = 10.0
[stop]
eps_kld = "none"
max_iter = {max_iter}
max_real = {max_iter}
"""


def toy_config(name: str, max_iter: int, seed: int = 7) -> str:
    """A foot2d-shaped ``mfgait learn`` config on :func:`toy_runner` and the proxy backend (sim 1, real 3, no
    KLD stop, at most ``max_iter`` evaluations): the study that tests and benchmarks drive the CLI with."""
    return _CONFIG.format(name=name, seed=int(seed), max_iter=int(max_iter))
