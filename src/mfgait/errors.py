"""Error types shown to users.

Every error that a user can cause (bad config, bad log, bad CLI value, bad study file) is raised as a
subclass of :class:`MfgaitError`. The CLI prints ``error: <message>`` for these and exits with status 2;
it never shows a traceback for them.
"""

from __future__ import annotations


class MfgaitError(Exception):
    """Base class for errors caused by user input or user files."""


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


class AbortRequested(MfgaitError):
    """The operator asked to abort the current real trial (the trial becomes abandoned)."""
