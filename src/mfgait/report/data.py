"""What a report needs from a study database, as plain data.

:class:`StudyData` is a snapshot of a study: parameter names and bounds, the model spec, the stop rule and stop
reason, and the trials in the order they were asked. The figures and the HTML page read only this, so they can
be tested on hand-built data and stay independent of the storage layer; :func:`load_study_data` fills it from a
study file through :class:`mfgait.study.Study`.
"""

from __future__ import annotations

import math
import sqlite3
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mfgait.errors import StorageError

SQLITE_MAGIC = b"SQLite format 3\x00"


@dataclass
class TrialRecord:
    """One trial of a study: where it was asked (params, source), its state and cost, and its proposal info."""

    number: int
    params: dict[str, float]
    source: str
    state: str
    cost: float | None
    info: dict[str, Any] = field(default_factory=dict)
    user_attrs: dict[str, Any] = field(default_factory=dict)
    finished: str | None = None
    reason: str | None = None  # why a trial failed, was abandoned or was excluded from the model
    origin: str | None = None  # "proposed" by the optimizer, or how a user added it

    @property
    def is_complete(self) -> bool:
        return self.state == "complete" and self.cost is not None and math.isfinite(self.cost)


@dataclass
class StudyData:
    """A study as the report sees it."""

    path: str
    param_names: list[str]
    bounds: np.ndarray  # (d, 2)
    method: str
    spec: Any  # mfgait.bo.ModelSpec
    stop_rule: Any | None  # mfgait.bo.StopRule
    stop_reason: str | None
    trials: list[TrialRecord]
    costs: dict[str, float] = field(default_factory=dict)  # cost u_i of one evaluation per source
    penalty: dict[str, float] | None = None  # nu (5.6) parameters if the study's config holds them
    extra: dict[str, Any] = field(default_factory=dict)
    #: the study's models after the first n complete trials (all if None): ``mfgait.study.Study.model_after``
    #: on the study file; None for data built by hand
    model_after: Callable[[int | None], Any] | None = None

    @property
    def dim(self) -> int:
        return len(self.param_names)

    def complete(self) -> list[TrialRecord]:
        """The complete trials (finite cost), by trial number."""
        return sorted((t for t in self.trials if t.is_complete), key=lambda t: t.number)

    def arrays(self, upto: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(X, delta, y) of the first ``upto`` complete trials (all if None); delta = 1 for real."""
        done = self.complete()
        if upto is not None:
            done = done[:upto]
        d = self.dim
        X = np.array([[t.params[n] for n in self.param_names] for t in done], dtype=float).reshape(-1, d)
        delta = np.array([1 if t.source == "real" else 0 for t in done], dtype=int)
        y = np.array([t.cost for t in done], dtype=float)
        return X, delta, y


def check_study_file(path: str | Path) -> Path:
    """Fail early, with a message naming the path, if it is missing, a directory, or not an SQLite file."""
    p = Path(path)
    if not p.exists():
        raise StorageError(f"study file {str(p)!r} does not exist")
    if p.is_dir():
        raise StorageError(f"study path {str(p)!r} is a directory, not a study file")
    try:
        with p.open("rb") as fh:
            head = fh.read(len(SQLITE_MAGIC))
    except OSError as exc:
        raise StorageError(f"study file {str(p)!r} cannot be read: {exc.strerror}") from exc
    if head != SQLITE_MAGIC:
        raise StorageError(f"{str(p)!r} is not a study database (not an SQLite file)")
    return p


def prepare_out_dir(path: str | Path, option: str = "--out") -> Path:
    """Create the output folder (and parents); a clear error if that is impossible."""
    from mfgait.errors import ConfigError

    p = Path(path)
    if p.exists() and not p.is_dir():
        raise ConfigError(f"{option} {str(p)!r}: exists and is not a folder")
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"{option} {str(p)!r}: cannot create the folder ({exc.strerror})") from None
    return p


def load_study_data(path: str | Path) -> StudyData:
    """Read a study file into :class:`StudyData` (read-only use of :class:`mfgait.study.Study`)."""
    p = check_study_file(path)
    from mfgait.study import Study  # imported here: the study layer is only needed to read real files

    try:
        study = Study.load(str(p))
    except sqlite3.DatabaseError as exc:
        raise StorageError(f"{str(p)!r} is not a readable study database: {exc}") from exc
    try:
        return study_to_data(study, str(p))
    finally:
        study.close()


def _float_or_none(v: Any) -> float | None:
    if v is None:
        return None
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def study_to_data(study: Any, path: str) -> StudyData:
    """Convert a loaded :class:`mfgait.study.Study` into :class:`StudyData`."""
    names = list(study.param_names)
    trials = [
        TrialRecord(
            number=int(tr.number),
            params={n: float(tr.params[n]) for n in names},
            source=str(tr.source),
            state=str(tr.state),
            cost=_float_or_none(tr.value),
            info=dict(tr.info or {}),
            user_attrs=dict(tr.user_attrs or {}),
            finished=tr.datetime_complete,
            reason=tr.reason,
            origin=getattr(tr, "origin", None),
        )
        for tr in study.trials
    ]
    options = dict(getattr(study, "options", {}) or {})
    penalty = options.get("penalty")
    if not isinstance(penalty, dict):
        cfg = options.get("config")
        penalty = cfg.get("penalty") if isinstance(cfg, dict) else None
    return StudyData(
        path=path,
        param_names=names,
        bounds=np.asarray(study.bounds, dtype=float).reshape(len(names), 2),
        method=str(study.method),
        spec=study.model,
        stop_rule=study.stop,
        stop_reason=study.stop_reason,
        trials=trials,
        costs=dict(study.sources),
        penalty=dict(penalty) if isinstance(penalty, dict) else None,
        extra={"name": getattr(study, "name", None), "seed": getattr(study, "seed", None), "options": options,
               "recommendation_now": study.recommend(),
               "fall_budget": None if (fb := study.fall_budget()) is None else fb.to_dict()},
        model_after=_ModelsOfFile(path) if path else None,
    )


class _ModelsOfFile:
    """``Study.model_after`` of a study file, opened for each call (the report data stays plain data)."""

    def __init__(self, path: str) -> None:
        self.path = path

    def __call__(self, n_complete: int | None) -> Any:
        from mfgait.study import Study

        with Study.load(self.path) as study:
            return study.model_after(n_complete)
