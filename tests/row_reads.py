"""A counter of trial rows decoded from storage (``Trial.from_row``), for the tests that show a reader decodes only
the rows that changed."""

from __future__ import annotations

from mfgait.study import Trial


def count_row_reads(monkeypatch) -> dict:
    """Patch ``Trial.from_row`` to count its calls; returns the counter, ``{"n": calls so far}``."""
    calls = {"n": 0}
    real = Trial.from_row.__func__

    def counted(cls, row, study_id=None):
        calls["n"] += 1
        return real(cls, row, study_id)

    monkeypatch.setattr(Trial, "from_row", classmethod(counted))
    return calls
