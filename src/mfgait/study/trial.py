"""Trials of a study and their states (Optuna's vocabulary plus ``abandoned``)."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import Any

import numpy as np

from mfgait.errors import MfgaitError, StorageError


def now_iso() -> str:
    """The current time as the trials store it: ISO 8601 UTC with microseconds."""
    return datetime.now(UTC).isoformat(timespec="microseconds")


class StudyInputError(MfgaitError, ValueError):
    """A value given to a study is invalid: a NaN cost, a parameter outside its bounds, an unknown source ..."""


class TrialState:
    """Trial states. ``waiting``: enqueued, not handed out yet; ``running``: handed out by ``ask`` and not
    told yet (it survives a restart as *pending*); ``complete``: told a cost; ``fail``: the evaluation
    failed (no cost); ``abandoned``: given up by the user (e.g. a pending trial after a crash); ``excluded``: a
    complete trial the user took out of the model (its cost and the reason are kept; never deleted)."""

    WAITING = "waiting"
    RUNNING = "running"
    COMPLETE = "complete"
    FAIL = "fail"
    ABANDONED = "abandoned"
    EXCLUDED = "excluded"
    ALL = (WAITING, RUNNING, COMPLETE, FAIL, ABANDONED, EXCLUDED)
    OPEN = (WAITING, RUNNING)


@dataclass(frozen=True)
class Trial:
    """One evaluation of the objective at ``params`` on ``source``.

    ``info`` holds what the proposal computed (method, rng key, acquisition value and dH per source,
    KLD raw and filtered, the recommendation at this iteration, timings); it is empty for user-chosen
    points apart from ``origin``. Timestamps are ISO 8601 UTC strings. ``study_id`` is the id of the study the
    trial came from (``None`` for files made before studies had ids).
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
    study_id: str | None = None

    @property
    def x(self) -> np.ndarray:
        """The parameters as a vector, in the study's parameter order."""
        return np.array(list(self.params.values()), dtype=float)

    @property
    def delta(self) -> int:
        """1 for the real source, 0 for simulation (the indicator of the kernel (4.20))."""
        return 1 if self.source == "real" else 0

    @property
    def fell(self) -> bool:
        """Whether the robot fell in the trial: ``user_attrs["fell"]`` (a real trial), or ``falls`` > 0 (some
        of an averaged trial's runs fell). A fallen trial is never a best observed trial
        (:meth:`mfgait.study.Study.best_real`), whatever value it was told."""
        ua = self.user_attrs
        if ua.get("fell"):
            return True
        try:
            return int(ua.get("falls") or 0) > 0
        except (TypeError, ValueError):
            return False

    @classmethod
    def from_row(cls, row: Any, study_id: str | None = None) -> Trial:
        """The trial of a ``trials`` row; a damaged row (hand-edited JSON, a wrong type) raises
        :class:`~mfgait.errors.StorageError` naming the trial and the column."""
        number = row["number"]

        def load(key: str, kind: type | None) -> Any:
            text = row[key]
            try:
                value = json.loads(text)
            except (TypeError, ValueError) as exc:
                raise StorageError(f"trial {number}: column {key!r} is not valid JSON ({exc}): {str(text)[:80]!r}"
                                   ) from exc
            if kind is not None and not isinstance(value, kind):
                raise StorageError(f"trial {number}: column {key!r} should hold a JSON {kind.__name__}, "
                                   f"got {str(text)[:80]!r}")
            return value

        params = load("params", dict)
        if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in params.values()):
            raise StorageError(f"trial {number}: column 'params' holds a non-number: {row['params'][:80]!r}")
        try:
            value = None if row["value"] is None else float(row["value"])
        except (TypeError, ValueError) as exc:
            raise StorageError(f"trial {number}: column 'value' is not a number: {row['value']!r}") from exc
        return cls(
            number=int(number),
            state=row["state"],
            source=row["source"],
            params=params,
            origin=row["origin"],
            value=value,
            datetime_created=row["created"],
            datetime_start=row["started"],
            datetime_complete=row["finished"],
            info=load("info", dict),
            user_attrs=load("user_attrs", dict),
            raw=None if row["raw"] is None else load("raw", None),
            reason=row["reason"],
            study_id=study_id,
        )
