"""Reading a real robot's (or any external) trial log: the CSV format of ``docs/real-log-format.md``.

Accepted (CSV, ``# key: value`` header lines first, then one column-name row, then numeric rows; any
sample rate, time strictly increasing):

* time: column ``t`` or ``time`` (seconds; header ``time_unit`` may say ``ms``, ``us`` or ``ns``);
* measured fused angles: columns ``fused_pitch`` and ``fused_roll`` (rad), or an orientation quaternion
  ``qw, qx, qy, qz`` (trunk/IMU body -> world, normalized on reading) from which they are computed;
* expected fused angles: columns ``exp_pitch`` and ``exp_roll`` (rad), or the sinusoid constants as
  header keys ``expected_pitch_offset, expected_pitch_mag, expected_pitch_phase, expected_roll_*``
  (missing ones are 0) together with a ``phase`` column (gait phase, rad);
* optional: ``phase``; the per-trial header keys ``forward_start``, ``fell``, ``fall_time``, ``meta`` of
  :class:`~mfgait.gait.trial_log.TrialLog` CSVs; other header keys are kept in ``meta["header"]``.

A CSV written by :meth:`TrialLog.save_csv` is a valid log. Files ending in ``.npz`` are read with
:meth:`TrialLog.load_npz`. Every problem is a :class:`~mfgait.errors.LogFormatError` naming the file and,
where it applies, the line, column and value.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from mfgait.cost.feedback_cost import log_integral
from mfgait.errors import LogFormatError
from mfgait.gait.feedback import ExpectedAngles, FeedbackConfig
from mfgait.gait.fused import fused_from_quat_array
from mfgait.gait.trial_log import TrialLog, read_csv_table

__all__ = ["read_log", "log_file_integral", "TIME_UNITS", "EXPECTED_HEADER_KEYS"]

TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}
EXPECTED_HEADER_KEYS = tuple(f"expected_{f}" for f in ExpectedAngles.__dataclass_fields__)
_TRIAL_KEYS = ("forward_start", "fell", "fall_time", "meta")
_QUAT = ("qw", "qx", "qy", "qz")


def read_log(path: str | Path) -> TrialLog:
    """Read and validate a trial log file (see the module docstring) into a :class:`TrialLog`."""
    path = Path(path)
    if path.suffix.lower() == ".npz":
        return TrialLog.load_npz(path)
    tab = read_csv_table(path)
    cols, header = tab.columns, tab.header
    t = _time_column(path, tab)
    pitch, roll, source = _measured_angles(path, tab)
    exp_pitch, exp_roll, expected = _expected_angles(path, tab)
    phase = cols.get("phase")
    facts = {k: header[k] for k in ("forward_start", "fell", "fall_time") if k in header}
    facts["meta"] = _meta(path, header, source, expected)
    cols_out = {"t": t, "fused_pitch": pitch, "fused_roll": roll, "exp_pitch": exp_pitch, "exp_roll": exp_roll}
    if phase is not None:
        cols_out["phase"] = phase
    for name, v in cols.items():  # keep e / q / trunk columns of a TrialLog CSV
        if name.startswith(("e_", "q_cmd_", "q_meas_", "trunk_")):
            cols_out[name] = v
    return TrialLog.from_columns(facts, cols_out, source=str(path))


def _missing(path: Path, tab, col: str, hint: str = "") -> LogFormatError:
    return LogFormatError(f"{path}: missing column {col!r}{hint} (columns: {', '.join(tab.names)})")


def _time_column(path: Path, tab) -> np.ndarray:
    """The time column (``t`` or ``time``, in the header's ``time_unit``) in seconds, strictly increasing."""
    cols, header = tab.columns, tab.header
    if "t" in cols and "time" in cols:
        raise LogFormatError(f"{path}: both 't' and 'time' columns; keep one")
    tname = "t" if "t" in cols else "time" if "time" in cols else None
    if tname is None:
        raise _missing(path, tab, "t", " (or 'time')")
    unit = header.get("time_unit", "s")
    if unit not in TIME_UNITS:
        raise LogFormatError(f"{path}: header time_unit must be one of {', '.join(TIME_UNITS)}, got {unit!r}")
    t = cols[tname] * TIME_UNITS[unit]
    if t.size < 2:
        raise LogFormatError(f"{path}: only {t.size} data row; a log needs at least 2 samples")
    steps = np.diff(cols[tname])
    bad = np.flatnonzero(steps <= 0)
    if bad.size:
        k = int(bad[0]) + 1
        raise LogFormatError(
            f"{path}: line {tab.line_of(k)}, column {tname!r}: time {float(cols[tname][k])!r} does not increase "
            f"(previous {float(cols[tname][k - 1])!r} on line {tab.line_of(k - 1)}); time must be strictly increasing"
        )
    return t


def _measured_angles(path: Path, tab) -> tuple[np.ndarray, np.ndarray, str]:
    """The measured fused pitch and roll: given as columns, or from a unit quaternion; and which it was."""
    cols = tab.columns
    if "fused_pitch" in cols or "fused_roll" in cols:
        for c in ("fused_pitch", "fused_roll"):
            if c not in cols:
                raise _missing(path, tab, c)
        pitch, roll = cols["fused_pitch"], cols["fused_roll"]
        _check_range(path, tab, "fused_pitch", pitch, math.pi / 2)
        _check_range(path, tab, "fused_roll", roll, math.pi / 2)
        return pitch, roll, "fused"
    if any(c in cols for c in _QUAT):
        for c in _QUAT:
            if c not in cols:
                raise _missing(path, tab, c, " (a quaternion needs qw, qx, qy, qz)")
        q = np.column_stack([cols[c] for c in _QUAT])
        norms = np.linalg.norm(q, axis=1)
        bad = np.flatnonzero(np.abs(norms - 1.0) > 0.1)
        if bad.size:
            k = int(bad[0])
            raise LogFormatError(
                f"{path}: line {tab.line_of(k)}: quaternion (qw, qx, qy, qz) = {tuple(q[k].tolist())!r} has norm "
                f"{norms[k]:.4g}; expected a unit quaternion"
            )
        pitch, roll, _, _ = fused_from_quat_array(q)
        return pitch, roll, "quaternion"
    raise _missing(path, tab, "fused_pitch", " (and 'fused_roll', or a quaternion qw, qx, qy, qz)")


def _expected_angles(path: Path, tab) -> tuple[np.ndarray, np.ndarray, ExpectedAngles | None]:
    """The expected fused pitch and roll: given as columns, or the header's sinusoid at the ``phase`` column
    (then also its :class:`ExpectedAngles`)."""
    cols, header = tab.columns, tab.header
    phase = cols.get("phase")
    exp_keys = [k for k in header if k.startswith("expected_")]
    if "exp_pitch" in cols or "exp_roll" in cols:
        for c in ("exp_pitch", "exp_roll"):
            if c not in cols:
                raise _missing(path, tab, c)
        return cols["exp_pitch"], cols["exp_roll"], None
    if exp_keys:
        for k in exp_keys:
            if k not in EXPECTED_HEADER_KEYS:
                raise LogFormatError(
                    f"{path}: unknown header key {k!r}; known expected-angle keys: {', '.join(EXPECTED_HEADER_KEYS)}"
                )
            v = header[k]
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise LogFormatError(f"{path}: header {k!r} must be a finite number (rad), got {v!r}")
        if phase is None:
            raise _missing(path, tab, "phase", " (needed with the expected_* sinusoid header constants)")
        expected = ExpectedAngles(**{k[len("expected_") :]: float(header[k]) for k in exp_keys})
        return expected.pitch(phase), expected.roll(phase), expected
    raise _missing(path, tab, "exp_pitch",
                   " (and 'exp_roll', or the expected_* sinusoid header constants with 'phase')")


def _meta(path: Path, header: dict, source: str, expected: ExpectedAngles | None) -> dict:
    """The log's ``meta``: the header's ``meta`` object, its other keys, where the angles came from."""
    meta = header.get("meta", {})
    if not isinstance(meta, dict):
        raise LogFormatError(f"{path}: header 'meta' must be a JSON object, got {meta!r}")
    meta = dict(meta)
    extra = {k: v for k, v in header.items() if k not in _TRIAL_KEYS and not str(k).startswith("mfgait trial log")}
    if extra:
        meta.setdefault("header", extra)
    meta.setdefault("source_file", str(path))
    meta.setdefault("measured_from", source)
    if expected is not None:
        meta.setdefault("expected", expected.to_dict())
    return meta


def _check_range(path: Path, tab, name: str, v: np.ndarray, limit: float) -> None:
    bad = np.flatnonzero(np.abs(v) > limit + 1e-9)
    if bad.size:
        k = int(bad[0])
        raise LogFormatError(
            f"{path}: line {tab.line_of(k)}, column {name!r}: {float(v[k])!r} rad is outside [-pi/2, pi/2] "
            "(fused angles are in radians)"
        )


def log_file_integral(
    path: str | Path,
    plane: str,
    config: FeedbackConfig | None = None,
    t_start: float | None = None,
    t_end: float | None = None,
) -> float:
    """``int |e_P| dt`` of a log file in one plane: :func:`read_log` then :func:`log_integral`."""
    return log_integral(read_log(path), plane, config, t_start, t_end)
