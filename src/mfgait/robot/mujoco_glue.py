"""The MuJoCo trial function: :class:`mfgait.sim.SimRunner` (built once) costed by :mod:`mfgait.cost`."""

from __future__ import annotations

from typing import Any

from mfgait.cost import log_integral
from mfgait.robot.outcome import TrialFunction, TrialOutcome
from mfgait.sim import SimRunner, TrialConfig

_PROTOCOL = TrialConfig()


def make_trial_function(world: str, overrides: dict[str, Any], protocol: dict[str, float], plane: str
                        ) -> TrialFunction:
    """Build the world's model once; each call runs one seeded trial and returns its |e_P| integral.

    ``disturbance`` (a :class:`mfgait.sim.disturbance_classes.Disturbance` dict, from a ``[protocol]``) adds its
    world overrides for that trial (a model of its own, built for the trial and not kept) and is returned in
    ``extra["disturbance"]``."""
    runner = SimRunner(world, world_overrides=dict(overrides) or None)
    trial_cfg = TrialConfig(walk_in_place=float(protocol.get("walk_in_place", _PROTOCOL.walk_in_place)),
                            walk_forward=float(protocol.get("walk_forward", _PROTOCOL.walk_forward)))
    trial_cfg.validate("[cost] trial protocol")

    def trial(gains: dict[str, float], seed: int, disturbance: dict[str, Any] | None = None) -> TrialOutcome:
        run = runner
        if disturbance and disturbance.get("world"):
            run = SimRunner(world, world_overrides={**overrides, **disturbance["world"]})
        res = run.run(gains, seed, trial_cfg, log_joints=False)
        log = res.log
        extra = {"speed": res.summary.get("speed"), "realtime_factor": res.summary.get("realtime_factor")}
        if disturbance is not None:
            extra["disturbance"] = dict(disturbance)
        return TrialOutcome(
            cost=float(log_integral(log, plane)),
            fell=bool(log.fell),
            fall_time=log.fall_time,
            distance=float(res.summary.get("distance", float("nan"))),
            seed=seed,
            extra=extra,
        )

    return trial
