"""The ``[protocol]`` section of an experiment config: disturbances drawn per trial, in both worlds.

::

    [protocol]
    disturbances = ["none", "strip_5mm", "push_10N", "slope_3deg"]   # classes (mfgait.sim.disturbance_classes)
    weights = [2, 1, 1, 1]                                           # optional; default: equally likely

Every trial (every simulated run of an evaluation, every real trial, every calibration run) draws one class
with these weights and then that class's disturbance, both from the trial's seed alone
(:func:`mfgait.sim.disturbance_classes.draw_protocol`). The seeds come from the experiment seed, the trial
number and the repetition (:func:`mfgait.experiment.sim_eval.trial_seed`), so a study replays exactly and a
resumed study draws the same disturbances; the draw is stored with the trial (``runs[i].extra.disturbance``
of a simulated evaluation, ``disturbance`` of a real trial). The cost is then an expectation over the
disturbances (the N simulated runs of an evaluation estimate it; a real trial is one sample of it) and a fall
under a disturbance is a fall for the fall model. A real trial's disturbance is shown to the operator (console
and dashboard) and given to the command backend (``disturbance`` of its JSON).

The trial length stays ``[cost] walk_in_place`` + ``walk_forward`` for every class (a cost that is an integral
over the trial must integrate over the same time), so ``long_25s``, which is a trial length, is refused.
Without ``[protocol]`` (or with ``disturbances = []``) every trial is the thesis's flat protocol, as before.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mfgait.experiment.config.table import Table


@dataclass
class ProtocolConfig:
    """``[protocol]``: the disturbance classes a trial draws from, and their weights (None: equal)."""

    disturbances: list[str] = field(default_factory=list)
    weights: list[float] | None = None

    @property
    def active(self) -> bool:
        return bool(self.disturbances)

    def draw(self, seed: int) -> dict[str, Any] | None:
        """The disturbance of the trial with this seed (``Disturbance.to_dict()``), None for the flat protocol."""
        if not self.active:
            return None
        from mfgait.sim.disturbance_classes import draw_protocol

        return draw_protocol(self.disturbances, self.weights, seed).to_dict()


def parse_protocol(data: Any, path: Path) -> ProtocolConfig:
    """Validate ``[protocol]`` (``data``: its table, or None when the config has none)."""
    from mfgait.sim.disturbance_classes import PROTOCOL_CLASSES

    if data is None:
        return ProtocolConfig()
    t = Table(path, "protocol", data)
    names = t.raw("disturbances", [])
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise t.error("disturbances", names, 'expected a list of class names, e.g. ["none", "strip_5mm", "push_10N"]')
    allowed = [n for n, c in PROTOCOL_CLASSES.items() if c.kind != "long"]
    for n in names:
        if n not in PROTOCOL_CLASSES:
            raise t.error("disturbances", names, f"unknown disturbance class {n!r}; known: {', '.join(allowed)}")
        if n not in allowed:
            raise t.error("disturbances", names, f"{n!r} changes the trial length, which is [cost] walk_in_place + "
                          f"walk_forward for every trial of a study; known: {', '.join(allowed)}")
    if len(set(names)) != len(names):
        raise t.error("disturbances", names, "a class is named twice (use weights)")
    weights = t.raw("weights", None)
    if weights is not None:
        if (not isinstance(weights, list) or len(weights) != len(names)
                or any(isinstance(w, bool) or not isinstance(w, int | float) for w in weights)):
            raise t.error("weights", weights, f"expected {len(names)} numbers, one per disturbance")
        weights = [float(w) for w in weights]
        if any(not math.isfinite(w) or w < 0 for w in weights) or sum(weights) <= 0:
            raise t.error("weights", weights, "must be finite, >= 0 and not all 0")
    t.finish()
    return ProtocolConfig(disturbances=list(names), weights=weights)
