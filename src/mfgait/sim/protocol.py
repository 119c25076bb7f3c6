"""The trial protocol (thesis Sec. 6.1): settle in the halt pose, walk on the spot for ``walk_in_place`` s, then
forward for ``walk_forward`` s; the fall limits. Its defaults are the protocol's one home: the experiment
config's ``[cost] walk_in_place / walk_forward``, the real-trial backends and the evaluation take them from here.

Kept free of MuJoCo so that reading a config does not load the simulator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mfgait.errors import ConfigError


@dataclass(frozen=True)
class TrialConfig:
    """Trial protocol (durations in s; gcv in [-1, 1]; fall limits)."""

    settle: float = 0.5
    walk_in_place: float = 3.0
    walk_forward: float = 10.0
    gcv_x: float = 1.0  # forward command of the forward phase
    gcv_y: float = 0.0
    gcv_z: float = 0.0
    fall_tilt: float = 0.8  # rad of trunk tilt from upright
    fall_height: float | None = None  # m, trunk origin height (None: the robot's [trial] fall_height)

    def validate(self, source: str = "<trial>") -> None:
        for n in ("settle", "walk_in_place", "walk_forward"):
            v = getattr(self, n)
            if not (isinstance(v, int | float) and math.isfinite(v) and 0 <= v <= 600):
                raise ConfigError(f"{source}: trial duration {n} must be in [0, 600] s, got {v!r}")
        if self.walk_in_place + self.walk_forward < 0.1:
            raise ConfigError(f"{source}: walk_in_place + walk_forward must be >= 0.1 s, got "
                              f"{self.walk_in_place!r} + {self.walk_forward!r}")
        for n in ("gcv_x", "gcv_y", "gcv_z"):
            v = getattr(self, n)
            if not (isinstance(v, int | float) and -1 <= v <= 1):
                raise ConfigError(f"{source}: {n} must be in [-1, 1], got {v!r}")
        if not 0.1 <= self.fall_tilt <= 1.5:
            raise ConfigError(f"{source}: fall_tilt must be in [0.1, 1.5] rad, got {self.fall_tilt!r}")

    @property
    def duration(self) -> float:
        return self.walk_in_place + self.walk_forward
