"""Persistent ask/tell studies on SQLite (see :mod:`mfgait.study.study`)."""

from mfgait.study.study import Study
from mfgait.study.trial import StudyInputError, Trial, TrialState

__all__ = ["Study", "StudyInputError", "Trial", "TrialState"]
