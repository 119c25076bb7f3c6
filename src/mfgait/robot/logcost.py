"""The cost integral of a trial log file, for the operator and command backends.

One code path for simulated and real logs: :func:`mfgait.cost.read_log` (validating: missing columns,
non-monotonic time, truncated rows, NaN raise :class:`mfgait.errors.LogFormatError`) and
:func:`mfgait.cost.log_integral` (the integral of |e_P| in the experiment's plane, Eq. 5.7/5.8).
"""

from __future__ import annotations

from pathlib import Path

from mfgait.cost import log_integral, read_log


def cost_of_log_file(path: str | Path, plane: str) -> tuple[float, dict]:
    """(integral of |e_P| of ``plane``, facts about the log: samples, duration, fell, fall_time)."""
    log = read_log(path)
    value = log_integral(log, plane)
    info = {"samples": log.n, "duration": log.duration, "fell": bool(log.fell), "fall_time": log.fall_time}
    return float(value), info
