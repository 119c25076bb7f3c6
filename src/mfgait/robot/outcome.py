"""What one trial (simulated or real) yields, and the trial functions that produce it.

A *trial function* runs one trial with a full gain set and a seed and returns a
:class:`TrialOutcome`: the plane's integral of |e_P| (the cost without the penalty, Eq. 5.7/5.8)
and whether the robot fell. A *runner factory* builds a trial function once per process (so a
worker builds its MuJoCo model once); it is named ``"module:attr"`` and called as
``factory(world=..., overrides=..., protocol=..., plane=...)``.

The default factory (:data:`DEFAULT_RUNNER`), :func:`mfgait.robot.mujoco_glue.make_trial_function`, runs
:mod:`mfgait.sim` and costs the log with :mod:`mfgait.cost`. Other factories (a custom simulator, a fast
analytic stand-in for tests) can be named in a config's ``[sim] runner`` key.
"""

from __future__ import annotations

import importlib
import inspect
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

from mfgait.errors import ConfigError

#: the MuJoCo trial function (mfgait.robot.mujoco_glue), named like any factory: this module does not import
#: the simulator, the glue imports this module
DEFAULT_RUNNER = "mfgait.robot.mujoco_glue:make_trial_function"
_FORMER_NAMES = {"mfgait.robot.outcome:mujoco_runner": DEFAULT_RUNNER}  # the name studies may have stored


@dataclass
class TrialOutcome:
    """One trial's result.

    cost: integral of |e_P| of the experiment's plane over the trial (no penalty), as computed by
    :mod:`mfgait.cost` from the trial log (for a fall: up to the fall).
    fell: the robot fell (the source cost is then clipped, Eq. 5.11/5.12).
    """

    cost: float
    fell: bool = False
    fall_time: float | None = None
    distance: float | None = None
    seed: int | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        for k in ("cost", "fall_time", "distance"):
            v = d[k]
            if isinstance(v, float) and not math.isfinite(v):
                d[k] = None
        return d


TrialFunction = Callable[[dict[str, float], int], TrialOutcome]


def load_factory(spec: str | None) -> Callable[..., TrialFunction]:
    """Import a runner factory from ``"module:attr"`` (``None``: the MuJoCo runner)."""
    spec = _FORMER_NAMES.get(spec, spec) if spec else DEFAULT_RUNNER
    modname, _, attr = spec.partition(":")
    try:
        mod = importlib.import_module(modname)
    except ImportError as exc:
        raise ConfigError(f"[sim] runner = {spec!r}: cannot import module {modname!r} ({exc})") from None
    try:
        factory = getattr(mod, attr)
    except AttributeError:
        raise ConfigError(f"[sim] runner = {spec!r}: module {modname!r} has no attribute {attr!r}") from None
    if not callable(factory):
        raise ConfigError(f"[sim] runner = {spec!r}: {attr!r} is not callable")
    try:
        sig = inspect.signature(factory)
    except (TypeError, ValueError):  # some builtins have no signature: not cheaply checkable
        return factory
    try:
        sig.bind(world="sim", overrides={}, protocol={}, plane="sagittal")
    except TypeError as exc:
        raise ConfigError(
            f"[sim] runner = {spec!r}: {attr}{sig} is not a runner factory; one is called as "
            f"factory(world=..., overrides=..., protocol=..., plane=...) ({exc})"
        ) from None
    return factory


def build_trial_function(
    spec: str | None, world: str, overrides: dict[str, Any], protocol: dict[str, float], plane: str
) -> TrialFunction:
    """Build the trial function of ``world`` ("sim" or "proxy") with the given world overrides."""
    fn = load_factory(spec)(world=world, overrides=dict(overrides), protocol=dict(protocol), plane=plane)
    if not callable(fn):
        raise ConfigError(f"[sim] runner = {spec!r}: the factory returned a {type(fn).__name__}, not a trial function")
    return fn


def call_trial(fn: TrialFunction, gains: dict[str, float], seed: int, disturbance: dict | None) -> TrialOutcome:
    """``fn(gains, seed)``, or ``fn(gains, seed, disturbance=...)`` for a trial of a ``[protocol]`` (a runner
    factory's trial function that takes no disturbance is a configuration error)."""
    if disturbance is None:
        return fn(gains, seed)
    try:
        inspect.signature(fn).bind(gains, seed, disturbance=disturbance)
    except TypeError:
        raise ConfigError("[protocol] draws a disturbance per trial, but the [sim] runner's trial function takes "
                          "no disturbance argument (fn(gains, seed, disturbance=None), mfgait.robot.mujoco_glue)"
                          ) from None
    except ValueError:  # no signature to check
        pass
    return fn(gains, seed, disturbance=disturbance)
