"""Disturbance classes: one seeded disturbance per trial, the same in a simulated and a real trial.

A class is a kind of disturbance with fixed magnitude (a 5 mm strip, a 10 N push, a 25 s walk, a slight
slope); a *draw* fixes the rest from the trial's seed (where the strip lies, when and from where the push
comes), so paired trials of two gain sets with the same seed meet the same disturbance, and a draw is
reproduced from ``(class, seed)`` alone. A :class:`Disturbance` holds the world overrides that make it in
the simulation (``obstacles``, ``push``, ``slope_deg``), the trial length when the class changes it, the
onset used by the recovery statistics, and a sentence that tells an operator what to do on a real robot.

The classes of the robustness suite (:data:`SUITE_CLASSES`):

* ``strip_3mm``, ``strip_5mm``, ``strip_8mm``: a strip 2 cm deep and 0.6 m wide across the path (thesis
  Fig. 6.11), its near edge at x uniform in [0.35, 1.5] m from the start (reached 2-8 s after the forward
  start at the proxy's ~0.19 m/s, so at least 4 s of walking are seen before it and 3 s after it);
  onset: the first contact with the strip.
* ``push_5N``, ``push_10N``, ``push_15N``: a 0.15 s push on the trunk (the duration the reference gains were
  tuned with), from one of four directions (behind, left, front, right: 0, 90, 180, 270 deg) at a time
  uniform in [5, 10] s after walking starts (a random gait phase: a stride lasts 0.6 s); onset: the push.
* ``long_25s``: 25 s of walking (3 s on the spot, 22 s forward; thesis Fig. 6.10), undisturbed; onset: the
  forward start.
* ``slope_3deg``: a 3 degree uphill slope (the ``robustness`` protocol's: 0.052 rad of expected pitch error,
  beyond the 0.035 rad P deadband); onset: the forward start.

Disturbed trials walk 3 s on the spot and 12 s forward (15 s), two seconds more than the learning protocol,
so a disturbance late in the window still has time to be recovered from; ``long_25s`` walks 25 s.

Random streams: ``numpy.random.default_rng([seed, 104, crc32(class name)])``, separate from every stream of
the trial itself (:mod:`mfgait.sim.runner` uses ``[seed, world_seed]`` and ``[seed, world_seed, 101..103]``),
so adding a disturbance does not move the trial's noise.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mfgait.errors import ConfigError

__all__ = ["DisturbanceClass", "Disturbance", "SUITE_CLASSES", "PROTOCOL_CLASSES", "draw_disturbance",
           "draw_protocol", "check_class",
           "PUSH_DIRECTIONS", "DISTURBED_WALK_FORWARD"]

#: Push directions of the suite (deg; 0 = +x, from behind; 90 = +y, from the robot's right side pushing left).
PUSH_DIRECTIONS = (0.0, 90.0, 180.0, 270.0)
_DIRECTION_WORDS = {0.0: "from behind", 90.0: "from the right", 180.0: "from the front", 270.0: "from the left"}
#: Forward walking time of a disturbed trial (s; 3 s on the spot before it): 2 s longer than the learning protocol's.
DISTURBED_WALK_FORWARD = 12.0
STRIP_X = (0.35, 1.5)  # m, the strip's position range
STRIP_SIZE = (0.02, 0.6)  # m, depth (x) and width (y)
PUSH_WINDOW = (5.0, 10.0)  # s after walking starts
PUSH_DURATION = 0.15  # s


@dataclass(frozen=True)
class DisturbanceClass:
    """One kind of disturbance with a fixed magnitude (module docstring)."""

    name: str
    kind: str  # "strip", "push", "long", "slope", "none"
    height: float = 0.0  # strip height (m)
    force: float = 0.0  # push force (N)
    slope_deg: float = 0.0
    walk_forward: float = DISTURBED_WALK_FORWARD  # s, after 3 s on the spot

    @property
    def onset_kind(self) -> str:
        return {"strip": "contact", "push": "push"}.get(self.kind, "forward")


@dataclass(frozen=True)
class Disturbance:
    """One draw of a class for one trial seed."""

    name: str
    seed: int
    world: dict[str, Any] = field(default_factory=dict)  # world overrides that make it in simulation
    walk_forward: float | None = None  # trial length change (s forward), None: the protocol's
    onset: float | None = None  # s after walking starts (push, forward start), None: at the strip contact
    onset_kind: str = "forward"
    instruction: str = ""  # what the operator does on a real robot

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "seed": self.seed, "world": self.world, "walk_forward": self.walk_forward,
                "onset": self.onset, "onset_kind": self.onset_kind, "instruction": self.instruction}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Disturbance:
        return cls(name=str(d["name"]), seed=int(d["seed"]), world=dict(d.get("world") or {}),
                   walk_forward=None if d.get("walk_forward") is None else float(d["walk_forward"]),
                   onset=None if d.get("onset") is None else float(d["onset"]),
                   onset_kind=str(d.get("onset_kind", "forward")), instruction=str(d.get("instruction", "")))


def _classes() -> dict[str, DisturbanceClass]:
    out = [DisturbanceClass(f"strip_{h}mm", "strip", height=h / 1000.0) for h in (3, 5, 8)]
    out += [DisturbanceClass(f"push_{f}N", "push", force=float(f)) for f in (5, 10, 15)]
    out += [DisturbanceClass("long_25s", "long", walk_forward=22.0),
            DisturbanceClass("slope_3deg", "slope", slope_deg=3.0)]
    return {c.name: c for c in out}


#: The robustness suite's classes, in report order.
SUITE_CLASSES: dict[str, DisturbanceClass] = _classes()
#: Classes a trial protocol may draw from (the suite's plus "none", an undisturbed trial of the protocol's length).
PROTOCOL_CLASSES: dict[str, DisturbanceClass] = {
    **SUITE_CLASSES, "none": DisturbanceClass("none", "none")}


def check_class(name: Any, source: str, known: dict[str, DisturbanceClass] | None = None) -> DisturbanceClass:
    known = SUITE_CLASSES if known is None else known
    if not isinstance(name, str) or name not in known:
        raise ConfigError(f"{source}: unknown disturbance class {name!r}; known: {', '.join(known)}")
    return known[name]


def draw_disturbance(name: str, seed: int) -> Disturbance:
    """The disturbance of class ``name`` for trial seed ``seed`` (module docstring)."""
    c = check_class(name, "draw_disturbance", PROTOCOL_CLASSES)
    rng = np.random.default_rng([int(seed), 104, zlib.crc32(name.encode())])
    if c.kind == "strip":
        x = float(rng.uniform(*STRIP_X))
        sx, sy = STRIP_SIZE
        world = {"obstacles": [{"x": x + 0.5 * sx, "y": 0.0, "sx": sx, "sy": sy, "height": c.height}]}
        return Disturbance(name, int(seed), world, c.walk_forward, None, "contact",
                           f"lay a {c.height * 1000:g} mm strip ({sx * 100:g} cm deep, {sy * 100:g} cm wide) across "
                           f"the path, its near edge {x:.2f} m ahead of the robot's start")
    if c.kind == "push":
        t = float(rng.uniform(*PUSH_WINDOW))
        direction = float(PUSH_DIRECTIONS[int(rng.integers(len(PUSH_DIRECTIONS)))])
        world = {"push": {"time": t, "force": c.force, "duration": PUSH_DURATION, "direction_deg": direction}}
        return Disturbance(name, int(seed), world, c.walk_forward, t, "push",
                           f"push the trunk {c.force:g} N for {PUSH_DURATION:g} s {_DIRECTION_WORDS[direction]} "
                           f"{t:.1f} s after walking starts")
    if c.kind == "slope":
        world = {"slope_deg": c.slope_deg, "slope_direction_deg": 0.0}
        return Disturbance(name, int(seed), world, c.walk_forward, None, "forward",
                           f"walk up a {c.slope_deg:g} degree slope")
    if c.kind == "long":
        return Disturbance(name, int(seed), {}, c.walk_forward, None, "forward",
                           f"a long walk: {3 + c.walk_forward:g} s, no disturbance")
    return Disturbance(name, int(seed), {}, None, None, "forward", "no disturbance")


def draw_protocol(names: list[str], weights: list[float] | None, seed: int) -> Disturbance:
    """A trial protocol's disturbance for trial seed ``seed``: a class drawn with ``weights`` (None: equally
    likely) from ``names`` by ``default_rng([seed, 105])``, then that class's :func:`draw_disturbance`."""
    if not names:
        raise ValueError("draw_protocol needs at least one class")
    p = None if weights is None else np.asarray(weights, dtype=float) / float(np.sum(weights))
    k = int(np.random.default_rng([int(seed), 105]).choice(len(names), p=p))
    return draw_disturbance(names[k], seed)
