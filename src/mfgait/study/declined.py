"""The real trials an operator declined (skipped before running them: the gains judged unsafe or impossible)
and how a proposal keeps off them. The model counts a declined trial as a real fall there
(:func:`mfgait.study.history.model_data`); on top of that an MF-ES real proposal next to one becomes the
simulation proposal of the same history (:func:`keep_off`), whatever the models make of the skip."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from mfgait.study.info_keys import DECLINED
from mfgait.study.trial import Trial

# A real MF-ES proposal closer than this to a declined real trial (in every parameter, as a fraction of its
# range) is replaced by a simulation (Study.ask): the neighbourhood an operator's "unsafe or impossible" is taken
# to cover, whatever the models make of the skip. A chosen value (a tenth of each range), not fitted to any run.
DECLINED_RADIUS = 0.1


def near_declined(x: np.ndarray, declined: Sequence[Trial], bounds: np.ndarray) -> list[Trial]:
    """The declined trials within DECLINED_RADIUS of ``x`` in every parameter (as a fraction of its range)."""
    width = np.asarray(bounds, dtype=float)[:, 1] - np.asarray(bounds, dtype=float)[:, 0]
    x = np.asarray(x, dtype=float).reshape(-1)
    return [t for t in declined if np.max(np.abs(x - np.asarray(t.x, dtype=float)) / width) < DECLINED_RADIUS]


def off_declined(study: Any, prop: Any, repropose: Callable[[Any], Any], opts: Any,
                 declined: Sequence[Trial]) -> Any:
    """``prop``, or for an MF-ES real proposal next to one of ``declined`` (the declined trials of ``study``,
    :func:`mfgait.study.history.declined_at`) the proposal ``repropose(options)`` makes with the same options
    restricted to the simulation (:func:`keep_off`)."""
    if prop.source != "real" or study.method != "mfes" or "sim" not in study.sources:
        return prop
    return keep_off(prop, declined, study.bounds,
                    lambda: repropose(dataclasses.replace(opts, sources=("sim",))))


def keep_off(prop: Any, declined: Sequence[Trial], bounds: np.ndarray, simulate: Callable[[], Any]) -> Any:
    """``prop`` (a real proposal) unless it lies next to a declined trial (:func:`near_declined`); then the
    proposal ``simulate()`` makes on the same history restricted to the simulation, with the reason in its
    ``info["declined"]["moved"]``."""
    x = np.asarray(prop.x, dtype=float).reshape(-1)
    near = near_declined(x, declined, bounds)
    if not near:
        return prop
    moved = simulate()
    moved.info[DECLINED] = {"moved": {"real_x": x.tolist(), "near": [t.number for t in near],
                                        "why": "a real proposal next to a declined real trial: a simulation"}}
    return moved


def described(declined: Sequence[Trial], fall_mode: str, prop_info: Mapping[str, Any]) -> dict[str, Any]:
    """The proposal's ``info["declined"]`` (empty without declined trials): which trials, what the model made
    of them, the radius and whether the proposal was moved off the robot."""
    if not declined:
        return {}
    return {DECLINED: {"trials": [t.number for t in declined],
                         "counted_as": "real falls of the fall model" if fall_mode == "constraint"
                         else "real trials at J_max (clip mode: no fall model)",
                         "radius": DECLINED_RADIUS, **dict(prop_info.get(DECLINED) or {})}}
