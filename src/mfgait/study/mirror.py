"""The trials of one study file kept in memory and brought up to date by reading only the rows that changed.

A reader that looks at the whole study again and again while another process writes it (the dashboard: every
poll after every commit) would otherwise read and JSON-decode every trial each time (about 30 ms at 1000
trials, three times per commit for the dashboard's three documents). The file's change counter (the column
``changed``, maintained by triggers in :mod:`mfgait.study.storage`) says which rows were inserted or updated
since the reader's last look; :meth:`TrialMirror.refresh` reads those only and replaces them in its list, so
a trial that did not change keeps the very same :class:`~mfgait.study.trial.Trial` object (a reader may cache
what it derives from one by identity).

The mirror reads everything again when it cannot trust an update: on its first refresh, for another study
(its ``study_id``), when the counter went backwards or the trial numbers are not ``0 .. n-1`` after the update
(the file was replaced, e.g. by a backup), and for a file without the counter (read-only, older than schema 4).
Trials are read-only to its users: one of them changed in place would be served as it is until its row changes.
"""

from __future__ import annotations

from pathlib import Path
from typing import Protocol

from mfgait.study.trial import Trial


class MirroredStudy(Protocol):
    """What the mirror reads of a study (:class:`mfgait.study.Study`, which imports this module)."""

    study_id: str | None
    path: Path

    @property
    def trials(self) -> list[Trial]: ...

    def changes_since(self, last: int) -> tuple[list[Trial], int, int] | None: ...


class TrialMirror:
    """All trials of one study, by number (:attr:`trials`), as of the last :meth:`refresh`; :attr:`version`
    changes exactly when a refresh saw a change. Not thread-safe: one user at a time."""

    def __init__(self) -> None:
        self._by_number: dict[int, Trial] = {}
        self._trials: list[Trial] = []
        self._last = -1  # the newest change seen (-1: none yet, read everything)
        self._study_id: str | None = None
        self.version = 0
        #: trial rows read in all (for tests and the load benchmark: the cost of keeping up)
        self.rows_read = 0

    @property
    def trials(self) -> list[Trial]:
        """The trials by number (the same list until a refresh sees a change)."""
        return self._trials

    @property
    def study_id(self) -> str | None:
        return self._study_id

    def refresh(self, study: MirroredStudy) -> bool:
        """Bring the mirror up to date with ``study`` (an open study of the file); True if any trial changed."""
        if study.study_id != self._study_id:
            self._reset(study.study_id)
        got = study.changes_since(self._last)
        if got is None:  # no change counter: all rows, every time
            return self._replace(study.trials, -1)
        rows, newest, count = got
        self.rows_read += len(rows)
        if newest < self._last:  # the counter went backwards: another file under the name
            self._reset(study.study_id)
            return self.refresh(study) or True
        if not rows and count == len(self._by_number):
            self._last = newest
            return False
        by_number = dict(self._by_number)
        top = max(by_number, default=-1)
        appended_only = all(t.number > top for t in rows)
        for t in rows:
            by_number[t.number] = t
        if len(by_number) != count:  # rows gone (a replaced file): read everything again
            if self._last < 0:
                raise RuntimeError(f"{study.path}: {count} trials counted, {len(by_number)} read")
            self._reset(study.study_id)
            return self.refresh(study) or True
        if not appended_only:
            by_number = dict(sorted(by_number.items()))
        self._by_number, self._trials, self._last = by_number, list(by_number.values()), newest
        self.version += 1
        return True

    def _replace(self, trials: list[Trial], last: int) -> bool:
        self.rows_read += len(trials)
        changed = trials != self._trials
        self._by_number = {t.number: t for t in trials}
        self._trials, self._last = list(trials), last
        self.version += changed
        return changed

    def _reset(self, study_id: str | None) -> None:
        self._by_number, self._trials, self._last, self._study_id = {}, [], -1, study_id
