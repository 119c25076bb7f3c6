"""The MuJoCo trial function: :class:`mfgait.sim.SimRunner` (built once) costed by :mod:`mfgait.cost`."""

from __future__ import annotations

from typing import Any

from mfgait.cost import log_integral
from mfgait.robot.outcome import TrialFunction, TrialOutcome
from mfgait.sim import SimRunner, TrialConfig

_PROTOCOL = TrialConfig()


def make_trial_function(world: str, overrides: dict[str, Any], protocol: dict[str, float], plane: str
                        ) -> TrialFunction:
    """Build the world's model once; each call runs one seeded trial and returns its |e_P| integral."""
    runner = SimRunner(world, world_overrides=dict(overrides) or None)
    trial_cfg = TrialConfig(walk_in_place=float(protocol.get("walk_in_place", _PROTOCOL.walk_in_place)),
                            walk_forward=float(protocol.get("walk_forward", _PROTOCOL.walk_forward)))
    trial_cfg.validate("[cost] trial protocol")

    def trial(gains: dict[str, float], seed: int) -> TrialOutcome:
        res = runner.run(gains, seed, trial_cfg, log_joints=False)
        log = res.log
        return TrialOutcome(
            cost=float(log_integral(log, plane)),
            fell=bool(log.fell),
            fall_time=log.fall_time,
            distance=float(res.summary.get("distance", float("nan"))),
            seed=seed,
            extra={"speed": res.summary.get("speed"), "realtime_factor": res.summary.get("realtime_factor")},
        )

    return trial
