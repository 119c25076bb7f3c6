"""Trials of a study and their states (Optuna's vocabulary plus ``abandoned``)."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mfgait.errors import MfgaitError


class StudyInputError(MfgaitError, ValueError):
    """A value given to a study is invalid: a NaN cost, a parameter outside its bounds, an unknown source ..."""


class TrialState:
    """Trial states. ``waiting``: enqueued, not handed out yet; ``running``: handed out by ``ask`` and not
    told yet (it survives a restart as *pending*); ``complete``: told a cost; ``fail``: the evaluation
    failed (no cost); ``abandoned``: given up by the user (e.g. a pending trial after a crash)."""

    WAITING = "waiting"
    RUNNING = "running"
    COMPLETE = "complete"
    FAIL = "fail"
    ABANDONED = "abandoned"
    ALL = (WAITING, RUNNING, COMPLETE, FAIL, ABANDONED)
    OPEN = (WAITING, RUNNING)


@dataclass(frozen=True)
class Trial:
    """One evaluation of the objective at ``params`` on ``source``.

    ``info`` holds what the proposal computed (method, rng key, acquisition value and dH per source,
    KLD raw and filtered, the recommendation at this iteration, timings); it is empty for user-chosen
    points apart from ``origin``. Timestamps are ISO 8601 UTC strings.
    """

    number: int
    state: str
    source: str
    params: dict[str, float]
    origin: str
    value: float | None = None
    datetime_created: str | None = None
    datetime_start: str | None = None
    datetime_complete: str | None = None
    info: dict[str, Any] = field(default_factory=dict)
    user_attrs: dict[str, Any] = field(default_factory=dict)
    raw: Any = None
    reason: str | None = None

    @property
    def x(self) -> np.ndarray:
        """The parameters as a vector, in the study's parameter order."""
        return np.array(list(self.params.values()), dtype=float)

    @property
    def delta(self) -> int:
        """1 for the real source, 0 for simulation (the indicator of the kernel (4.20))."""
        return 1 if self.source == "real" else 0

    @classmethod
    def from_row(cls, row: Any) -> Trial:
        return cls(
            number=int(row["number"]),
            state=row["state"],
            source=row["source"],
            params=json.loads(row["params"]),
            origin=row["origin"],
            value=None if row["value"] is None else float(row["value"]),
            datetime_created=row["created"],
            datetime_start=row["started"],
            datetime_complete=row["finished"],
            info=json.loads(row["info"]),
            user_attrs=json.loads(row["user_attrs"]),
            raw=None if row["raw"] is None else json.loads(row["raw"]),
            reason=row["reason"],
        )
