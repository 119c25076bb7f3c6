"""Error types shown to users.

Every error that a user can cause (bad config, bad log, bad CLI value, bad study file) is raised as a
subclass of :class:`MfgaitError`. The CLI prints ``error: <message>`` for these and exits with the error's
``exit_status`` (2, bad input, unless a subclass says otherwise); it never shows a traceback for them.
"""

from __future__ import annotations


class MfgaitError(Exception):
    """Base class for errors caused by user input or user files."""

    exit_status = 2  # the CLI's exit status for this error


class ConfigError(MfgaitError, ValueError):
    """A configuration file or value is invalid (the message names the file, key and value)."""


class StorageError(MfgaitError):
    """A study database is missing, corrupt, foreign, or would be made inconsistent."""


class TrialStateError(MfgaitError, ValueError):
    """A tell/fail/abandon names an unknown trial or one that is already finished."""


class LogFormatError(MfgaitError, ValueError):
    """A trial log file (real robot or simulation) is malformed."""


class BackendError(MfgaitError):
    """A real-trial backend (operator console, external command) failed."""


class RepeatedFailures(BackendError):
    """Learning stopped because several trials in a row failed (the backend or the robot, not the input):
    exit status 3, so that a script can tell it from bad input (2)."""

    exit_status = 3


class AbortRequested(MfgaitError):
    """The operator asked to abort the current real trial (the trial becomes abandoned)."""


class ProposalRefused(MfgaitError):
    """A method has no query it may make: no real trial within the study's fall budget and no informative
    simulation (:meth:`mfgait.bo.methods.ModelMethod._real_fallback`). The study records the reason as its stop
    reason; the learning loops stop there."""

    exit_status = 3
