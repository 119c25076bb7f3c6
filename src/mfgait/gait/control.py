"""Control interface of the gait: gait command velocity (gcv) shaping, gait phase, start/stop blending.

The control interface is the first layer of the NimbRo gait (thesis Ch. 3): it receives a target velocity
vector, rescales it into the unit p-norm ball, slope-limits it (acceleration limits), estimates the gcv
acceleration (mean filtered) for the leaning primitive, advances the gait phase mu in (-pi, pi] by
pi * f * dt per cycle (f in steps per second), and blends between the halt pose and walking over a phase
length when starting and stopping (b = sin^2(pi/2 * phi_b / phi_end)).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from mfgait.gait.config import GaitConfig

TWO_PI = 2.0 * math.pi


def wrap_pi(x: float) -> float:
    """Wrap an angle into (-pi, pi]."""
    y = math.fmod(x + math.pi, TWO_PI)
    if y <= 0.0:
        y += TWO_PI
    return y - math.pi


def limit_to_unit_pnorm(v: tuple[float, float, float], p: float) -> tuple[float, float, float]:
    """Clamp each component to [-1, 1], then scale the vector into the unit p-norm ball."""
    c = [max(-1.0, min(1.0, x)) for x in v]
    n = sum(abs(x) ** p for x in c) ** (1.0 / p)
    if n > 1.0:
        c = [x / n for x in c]
    return (c[0], c[1], c[2])


@dataclass
class GaitCommand:
    """What the behaviour layer asks for: gcv = (forward, sideways, rotation) in [-1, 1]^3 and walk on/off."""

    gcv_x: float = 0.0
    gcv_y: float = 0.0
    gcv_z: float = 0.0
    walk: bool = False


class ControlInterface:
    """Shapes the gait command and owns the gait phase and the start/stop blend factor."""

    STOPPED, STARTING, WALKING, STOPPING = range(4)

    def __init__(self, config: GaitConfig, dt: float = 0.01, acc_filter_n: int = 9) -> None:
        self.cfg = config
        self.dt = dt
        self.acc_filter_n = acc_filter_n
        self.reset()

    def reset(self) -> None:
        self.gcv = [0.0, 0.0, 0.0]
        self.acc_x = 0.0
        self._acc_buf: deque[float] = deque(maxlen=self.acc_filter_n)
        self.phase = 0.0  # gait phase mu
        self.state = self.STOPPED
        self._blend_phase = 0.0  # phase travelled inside the current blend
        self.blend = 0.0  # 0 = halt pose, 1 = full walking motion
        self._target_key: tuple[float, float, float] | None = None
        self._target = (0.0, 0.0, 0.0)

    @property
    def walking(self) -> bool:
        return self.state != self.STOPPED

    def update(self, cmd: GaitCommand) -> None:
        """Advance one control cycle of length ``dt``."""
        cfg, dt = self.cfg, self.dt
        key = (cmd.gcv_x, cmd.gcv_y, cmd.gcv_z)
        if key != self._target_key:  # the command rarely changes: cache its p-norm limited target
            self._target_key = key
            self._target = limit_to_unit_pnorm((cmd.gcv_x * cfg.gcv_prescaler_x, cmd.gcv_y * cfg.gcv_prescaler_y,
                                                cmd.gcv_z * cfg.gcv_prescaler_z), cfg.gcv_norm_p)
        target = self._target
        if not cmd.walk or self.state in (self.STOPPED, self.STOPPING):
            target = (0.0, 0.0, 0.0) if not cmd.walk else target
        # slope limits: accelerating away from zero uses acc, slowing towards zero acc * decToAccRatio
        accs = (
            (cfg.gcv_acc_forwards, cfg.gcv_acc_backwards),
            (cfg.gcv_acc_sidewards, cfg.gcv_acc_sidewards),
            (cfg.gcv_acc_rotational, cfg.gcv_acc_rotational),
        )
        old_x = self.gcv[0]
        for i in range(3):
            cur, tgt = self.gcv[i], target[i]
            fwd_acc, bwd_acc = accs[i]
            acc = fwd_acc if (cur > 0.0 or (cur == 0.0 and tgt >= 0.0)) else bwd_acc
            if abs(tgt) < abs(cur) or tgt * cur < 0.0:
                acc *= cfg.gcv_dec_to_acc_ratio
            step = acc * dt
            delta = max(-step, min(step, tgt - cur))
            self.gcv[i] = cur + delta
        self._acc_buf.append((self.gcv[0] - old_x) / dt)
        self.acc_x = sum(self._acc_buf) / len(self._acc_buf)

        # state machine for start / stop blending
        if self.state == self.STOPPED and cmd.walk:
            self.state, self._blend_phase, self.phase = self.STARTING, 0.0, 0.0
        elif self.state in (self.STARTING, self.WALKING) and not cmd.walk:
            self.state, self._blend_phase = self.STOPPING, 0.0
        elif self.state == self.STOPPING and cmd.walk:
            self.state, self._blend_phase = self.STARTING, 0.0

        if self.state == self.STOPPED:
            self.blend = 0.0
            return
        dphase = math.pi * cfg.gait_frequency * dt
        self.phase = wrap_pi(self.phase + dphase)
        if self.state == self.STARTING:
            self._blend_phase += dphase
            x = min(1.0, self._blend_phase / cfg.start_blend_phase_len)
            self.blend = max(self.blend, math.sin(0.5 * math.pi * x) ** 2)
            if x >= 1.0:
                self.state, self.blend = self.WALKING, 1.0
        elif self.state == self.STOPPING:
            self._blend_phase += dphase
            x = min(1.0, self._blend_phase / cfg.stop_blend_phase_len)
            self.blend = min(self.blend, math.cos(0.5 * math.pi * x) ** 2)
            if x >= 1.0:
                self.state, self.blend, self.phase = self.STOPPED, 0.0, 0.0
                self.gcv = [0.0, 0.0, 0.0]
