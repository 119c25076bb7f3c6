"""Real-trial backend ``proxy``: one trial in the reality proxy world (a second MuJoCo world)."""

from __future__ import annotations

from typing import Any

from mfgait.robot.base import RealRequest, RealResult
from mfgait.robot.outcome import TrialFunction, build_trial_function, call_trial


class ProxyBackend:
    """Runs each real experiment as a single seeded trial in the ``proxy`` world (built once, lazily)."""

    name = "proxy"

    def __init__(self, runner: str | None, overrides: dict[str, Any], protocol: dict[str, float], plane: str):
        self._args = (runner, "proxy", dict(overrides), dict(protocol), plane)
        self._fn: TrialFunction | None = None

    def run(self, request: RealRequest) -> RealResult:
        if self._fn is None:
            self._fn = build_trial_function(*self._args)
        dist = getattr(request, "disturbance", None)
        if dist is None:
            out = self._fn(request.gains, request.seed)
        else:  # a [protocol] draw: the trial function takes it (mfgait.robot.mujoco_glue)
            out = call_trial(self._fn, request.gains, request.seed, dist)
        out.seed = request.seed
        return RealResult(kind="fall" if out.fell else "cost", cost=out.cost, detail={"trial": out.to_dict()})

    def close(self) -> None:
        self._fn = None
