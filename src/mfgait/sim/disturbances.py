"""Disturbance protocols: random push sequences, slopes, soft ground, named bundles.

World keys (``[sim.world]`` / ``[real.world]`` of a config, a world TOML, ``world_overrides``):

``pushes = {count, force, duration, direction_deg, window, min_gap, seed}``
    ``count`` horizontal pushes on the trunk (``xfrc_applied``), each with a magnitude drawn uniformly from
    ``force = [lo, hi]`` N, a duration from ``duration = [lo, hi]`` s and a direction from
    ``direction_deg = [lo, hi]`` (0 = +x, from behind; 90 = +y), at times uniform in ``window = [start, end]``
    s after walking starts with at least ``min_gap`` s between push starts (drawn as sorted uniforms on
    ``[start, end - (count-1) min_gap]`` plus ``i * min_gap``, which is uniform over all admissible
    sequences). Without ``seed`` the sequence is drawn per trial from ``[trial seed, world_seed]`` (same
    trial seed, same sequence); with ``seed`` every trial of the world gets the same sequence. A scalar
    instead of ``[lo, hi]`` fixes that value. Pushes beyond the trial's end are not applied. Works together
    with the single ``push``.
``slope_deg``, ``slope_direction_deg``
    A ground slope of ``slope_deg`` degrees rising towards ``slope_direction_deg`` (0 = uphill when walking
    forward). Made by rotating ``model.opt.gravity`` by the slope angle, with no geometry edit: the floor
    stays the model's xy-plane, and positions, distance and speed are measured along the slope. The true
    orientation the IMU senses is relative to gravity (:mod:`mfgait.sim.imu`).
``soft_ground = {timeconst, dampratio, dmin, dmax}``
    A compliant floor: the floor geom's ``solref`` (``timeconst`` s, ``dampratio``) and optionally
    ``solimp`` (``dmin``, ``dmax``) on the compiled model. The soles have contact priority 1 (their contact
    parameters win, which is how ``contact_timeconst`` works), so the floor gets priority 2 and the soles'
    friction (set per trial) is copied to it; obstacles keep the soles' contact.
``protocol = "robustness"``
    A named bundle from :data:`PROTOCOLS`; keys given explicitly next to it override the bundle's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from mfgait.errors import ConfigError

__all__ = ["PushSequence", "SoftGround", "PROTOCOLS", "expand_protocol", "parse_pushes", "parse_soft_ground",
           "draw_pushes", "push_schedule", "gravity_of_slope", "gravity_quat_of_slope", "check_protocol",
           "DISTURBANCE_FIELDS"]

#: World fields of this module.
DISTURBANCE_FIELDS = ("protocol", "pushes", "slope_deg", "slope_direction_deg", "soft_ground")

#: Named disturbance bundles. "robustness": three random pushes of 6-12 N for 0.1-0.2 s from any direction,
#: 2-12 s after walking starts (at least 2 s apart), on a 3 degree uphill slope. The magnitudes bracket the
#: 10 N x 0.15 s push the reference gains were tuned on (docs/SIM.md); the 2 s gap lets the gait recover
#: (more than two strides); 3 degrees is the issue's example and puts the expected pitch 0.052 rad off,
#: beyond the 0.035 rad P deadband.
PROTOCOLS: dict[str, dict[str, Any]] = {
    "robustness": {
        "pushes": {"count": 3, "force": [6.0, 12.0], "duration": [0.1, 0.2], "direction_deg": [0.0, 360.0],
                   "window": [2.0, 12.0], "min_gap": 2.0},
        "slope_deg": 3.0,
        "slope_direction_deg": 0.0,
    },
    "none": {},
}


def check_protocol(name: Any, source: str = "protocol") -> str:
    if not isinstance(name, str) or name not in PROTOCOLS:
        raise ConfigError(f"{source}: unknown disturbance protocol {name!r}; known: {', '.join(PROTOCOLS)}")
    return name


def expand_protocol(values: dict[str, Any], source: str = "<overrides>") -> dict[str, Any]:
    """World overrides with a ``protocol`` bundle expanded (explicit keys win over the bundle's)."""
    if "protocol" not in values or values["protocol"] is None:
        return values
    name = check_protocol(values["protocol"], f"{source}: world.protocol")
    return {**PROTOCOLS[name], **values}


def _range(v: Any, key: str, source: str, lo: float, hi: float) -> tuple[float, float]:
    if isinstance(v, bool):
        raise ConfigError(f"{source}: world.pushes.{key} must be a number or [lo, hi], got {v!r}")
    if isinstance(v, int | float):
        v = [v, v]
    if (not isinstance(v, list | tuple) or len(v) != 2
            or any(isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x) for x in v)):
        raise ConfigError(f"{source}: world.pushes.{key} must be a number or [lo, hi], got {v!r}")
    a, b = float(v[0]), float(v[1])
    if not (lo <= a <= b <= hi):
        raise ConfigError(f"{source}: world.pushes.{key} = {list(v)!r} must satisfy {lo:g} <= lo <= hi <= {hi:g}")
    return a, b


@dataclass(frozen=True)
class PushSequence:
    """A seeded random push sequence (see the module docstring)."""

    count: int = 3
    force: tuple[float, float] = (6.0, 12.0)
    duration: tuple[float, float] = (0.1, 0.2)
    direction_deg: tuple[float, float] = (0.0, 360.0)
    window: tuple[float, float] = (2.0, 12.0)
    min_gap: float = 2.0
    seed: int | None = None


def parse_pushes(v: Any, source: str = "<world>") -> PushSequence | None:
    if v is None or v is False:
        return None
    if isinstance(v, PushSequence):
        return v
    if not isinstance(v, dict):
        raise ConfigError(f"{source}: world.pushes must be a table {{count, force, duration, ...}}, got {v!r}")
    known = ("count", "force", "duration", "direction_deg", "window", "min_gap", "seed")
    for k in v:
        if k not in known:
            raise ConfigError(f"{source}: unknown key world.pushes.{k}; known: {', '.join(known)}")
    d = PushSequence()
    count = v.get("count", d.count)
    if isinstance(count, bool) or not isinstance(count, int) or not 0 <= count <= 100:
        raise ConfigError(f"{source}: world.pushes.count must be an integer in [0, 100], got {count!r}")
    seed = v.get("seed", None)
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
        raise ConfigError(f"{source}: world.pushes.seed must be an integer >= 0, got {seed!r}")
    gap = v.get("min_gap", d.min_gap)
    if isinstance(gap, bool) or not isinstance(gap, int | float) or not (math.isfinite(gap) and gap >= 0):
        raise ConfigError(f"{source}: world.pushes.min_gap must be a number >= 0 s, got {gap!r}")
    seq = PushSequence(
        count=count,
        force=_range(v.get("force", d.force), "force", source, 0.0, 1000.0),
        duration=_range(v.get("duration", d.duration), "duration", source, 0.01, 5.0),
        direction_deg=_range(v.get("direction_deg", d.direction_deg), "direction_deg", source, -360.0, 720.0),
        window=_range(v.get("window", d.window), "window", source, 0.0, 600.0),
        min_gap=float(gap),
        seed=seed,
    )
    span = seq.window[1] - seq.window[0]
    if count > 1 and span < (count - 1) * seq.min_gap:
        raise ConfigError(f"{source}: world.pushes: {count} pushes {seq.min_gap:g} s apart do not fit the window "
                          f"{list(seq.window)!r} ({span:g} s < {(count - 1) * seq.min_gap:g} s)")
    return seq


def draw_pushes(seq: PushSequence, rng: np.random.Generator) -> list[tuple[float, float, float, float]]:
    """``count`` pushes ``(time, force, duration, direction_deg)`` sorted by time (module docstring)."""
    n = seq.count
    if n == 0:
        return []
    t0, t1 = seq.window
    free = (t1 - t0) - (n - 1) * seq.min_gap
    times = np.sort(rng.uniform(0.0, free, n)) + t0 + np.arange(n) * seq.min_gap
    force = rng.uniform(*seq.force, n)
    dur = rng.uniform(*seq.duration, n)
    direc = rng.uniform(*seq.direction_deg, n)
    return [(float(a), float(b), float(c), float(e)) for a, b, c, e in zip(times, force, dur, direc, strict=True)]


def push_schedule(pushes: list[tuple[float, float, float, float]], n: int, dt: float
                  ) -> dict[int, tuple[float, float, float]]:
    """The trunk force as change events ``{tick: (fx, fy, fz)}`` for ticks ``0..n``: a push ``(time, force,
    duration, direction_deg)`` acts on ticks ``round(time/dt) <= k < that + max(1, round(duration/dt))``;
    overlapping pushes add. Each event holds from its tick until the next event."""
    f = np.zeros((n + 1, 3))
    for t, force, dur, direc in pushes:
        k0 = int(round(t / dt))
        if k0 >= n:
            continue
        k1 = min(n, k0 + max(1, int(round(dur / dt))))
        a = math.radians(direc)
        f[k0:k1] += (force * math.cos(a), force * math.sin(a), 0.0)
    events: dict[int, tuple[float, float, float]] = {}
    prev = np.zeros(3)
    for k in range(n + 1):
        if not np.array_equal(f[k], prev):
            events[k] = (float(f[k, 0]), float(f[k, 1]), float(f[k, 2]))
            prev = f[k]
    return events


def _slope_axis(direction_deg: float) -> tuple[float, float, float]:
    a = math.radians(direction_deg)
    return (math.sin(a), -math.cos(a), 0.0)


def gravity_of_slope(slope_deg: float, direction_deg: float, g: float = 9.81) -> np.ndarray:
    """Gravity in the model frame for a floor rising at ``slope_deg`` towards ``direction_deg``: the true
    "up" ``(sin s cos d, sin s sin d, cos s)`` is tilted from the floor normal by the slope angle."""
    s, a = math.radians(slope_deg), math.radians(direction_deg)
    return -g * np.array([math.sin(s) * math.cos(a), math.sin(s) * math.sin(a), math.cos(s)])


def gravity_quat_of_slope(slope_deg: float, direction_deg: float) -> tuple[float, float, float, float]:
    """The rotation taking model-frame vectors into the gravity-aligned frame (true up to ``e_z``)."""
    s = math.radians(slope_deg)
    x, y, z = _slope_axis(direction_deg)
    return (math.cos(0.5 * s), x * math.sin(0.5 * s), y * math.sin(0.5 * s), z * math.sin(0.5 * s))


@dataclass(frozen=True)
class SoftGround:
    """A compliant floor: contact solref (timeconst s, dampratio) and optionally solimp dmin, dmax."""

    timeconst: float = 0.03
    dampratio: float = 1.0
    dmin: float | None = None
    dmax: float | None = None


def parse_soft_ground(v: Any, source: str = "<world>") -> SoftGround | None:
    if v is None or v is False:
        return None
    if isinstance(v, SoftGround):
        return v
    if not isinstance(v, dict):
        raise ConfigError(f"{source}: world.soft_ground must be a table {{timeconst, dampratio}}, got {v!r}")
    known = ("timeconst", "dampratio", "dmin", "dmax")
    for k in v:
        if k not in known:
            raise ConfigError(f"{source}: unknown key world.soft_ground.{k}; known: {', '.join(known)}")
        x = v[k]
        if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
            raise ConfigError(f"{source}: world.soft_ground.{k} must be a number, got {x!r}")
    sg = SoftGround(**{k: float(x) for k, x in v.items()})
    if sg.timeconst < 0.004:
        raise ConfigError(f"{source}: world.soft_ground.timeconst must be >= 0.004 s (2 physics steps), got "
                          f"{sg.timeconst!r}")
    if sg.dampratio <= 0:
        raise ConfigError(f"{source}: world.soft_ground.dampratio must be > 0, got {sg.dampratio!r}")
    for k in ("dmin", "dmax"):
        x = getattr(sg, k)
        if x is not None and not 0 < x < 1:
            raise ConfigError(f"{source}: world.soft_ground.{k} must be in (0, 1), got {x!r}")
    if sg.dmin is not None and sg.dmax is not None and sg.dmin > sg.dmax:
        raise ConfigError(f"{source}: world.soft_ground.dmin must be <= dmax, got {sg.dmin!r} > {sg.dmax!r}")
    return sg


def validate_disturbances(w: Any, source: str = "<world>") -> None:
    if w.protocol is not None:
        check_protocol(w.protocol, f"{source}: world.protocol")
    for n in ("slope_deg", "slope_direction_deg"):
        v = getattr(w, n)
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise ConfigError(f"{source}: world.{n} must be a finite number, got {v!r}")
    if not -30.0 <= w.slope_deg <= 30.0:
        raise ConfigError(f"{source}: world.slope_deg must be in [-30, 30] degrees, got {w.slope_deg!r}")


def floor_geom(m: Any) -> int:
    """The floor: the geom named ``floor``, else the first plane of the world body."""
    import mujoco

    g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    if g >= 0:
        return g
    for i in range(m.ngeom):
        if m.geom_bodyid[i] == 0 and m.geom_type[i] == mujoco.mjtGeom.mjGEOM_PLANE:
            return i
    raise ValueError("the model has no floor (a geom named 'floor' or a plane in the world body)")


def apply_world_disturbances(m: Any, w: Any) -> int | None:
    """Slope (gravity) and soft ground (floor solref/solimp, priority) on a compiled model; returns the floor
    geom id when the floor's friction must follow the soles' (soft ground), else None."""
    if w.slope_deg:
        g = float(np.linalg.norm(m.opt.gravity))
        m.opt.gravity[:] = gravity_of_slope(w.slope_deg, w.slope_direction_deg, g)
    sg = w.soft_ground
    if sg is None:
        return None
    f = floor_geom(m)
    m.geom_solref[f] = (sg.timeconst, sg.dampratio)
    if sg.dmin is not None:
        m.geom_solimp[f, 0] = sg.dmin
    if sg.dmax is not None:
        m.geom_solimp[f, 1] = sg.dmax
    m.geom_priority[f] = int(max(m.geom_priority)) + 1
    return f
