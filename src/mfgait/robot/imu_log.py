"""IMU orientation samples to a real-trial log CSV (``docs/real-log-format.md``).

Shared by the rosbag2 converter (:mod:`mfgait.robot.rosbag`) and the ROS 2 command-backend example
(``examples/ros2/ros2_trial.py``), so a live recording and a converted bag give the same file, which
:func:`mfgait.cost.read_log` reads and :func:`mfgait.cost.log_integral` costs like any real log.

Columns written: ``t`` (s, from the first sample), ``qw, qx, qy, qz`` (the IMU orientation, body -> world,
normalized), ``fused_pitch, fused_roll`` (Allgeuer & Behnke's fused angles of that quaternion,
:func:`mfgait.gait.fused.fused_from_quat_array`), and the expected angles: ``exp_pitch, exp_roll`` columns
equal to the offsets when there is no gait phase, or a ``phase`` column plus the ``expected_*`` header
constants (the sinusoids of :class:`mfgait.gait.feedback.ExpectedAngles`) when there is one.

ROS (REP 103) and mfgait share the body frame (x forward, y left, z up) and the meaning of an orientation
(body -> world); only the component order differs: ``sensor_msgs/msg/Imu`` stores ``(x, y, z, w)``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mfgait.errors import LogFormatError
from mfgait.gait.feedback import ExpectedAngles
from mfgait.gait.fused import fused_from_quat_array

EXPECTED_KEYS = tuple(ExpectedAngles.__dataclass_fields__)


@dataclass(frozen=True)
class ImuLogSummary:
    """What :func:`write_imu_log` wrote."""

    path: Path
    samples: int
    duration: float
    dropped_duplicates: int
    fell: bool


def parse_expected(items: Sequence[str] | Mapping[str, float] | None) -> ExpectedAngles:
    """Expected-angle constants from ``["pitch_offset=0.01", ...]`` or a mapping (rad); unknown keys raise."""
    if items is None:
        return ExpectedAngles()
    pairs: list[tuple[str, object]] = []
    if isinstance(items, Mapping):
        pairs = list(items.items())
    else:
        for item in items:
            key, sep, val = str(item).partition("=")
            if not sep:
                raise LogFormatError(f"expected angle {item!r}: write KEY=VALUE, e.g. pitch_offset=0.01")
            pairs.append((key.strip(), val.strip()))
    out: dict[str, float] = {}
    for key, val in pairs:
        if key not in EXPECTED_KEYS:
            raise LogFormatError(f"expected angle {key!r} is unknown; keys are {', '.join(EXPECTED_KEYS)}")
        try:
            v = float(val)  # type: ignore[arg-type]
        except (TypeError, ValueError):
            raise LogFormatError(f"expected angle {key}={val!r} is not a number (rad)") from None
        if not math.isfinite(v):
            raise LogFormatError(f"expected angle {key}={val!r} must be finite")
        out[key] = v
    return ExpectedAngles(**out)


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def write_imu_log(
    path: str | Path,
    stamps: Sequence[float] | np.ndarray,
    quats_xyzw: Sequence[Sequence[float]] | np.ndarray,
    *,
    expected: ExpectedAngles | None = None,
    phase: tuple[Sequence[float], Sequence[float]] | None = None,
    forward_start: float | None = None,
    fell: bool = False,
    fall_time: float | None = None,
    meta: Mapping[str, object] | None = None,
) -> ImuLogSummary:
    """Write the real-log CSV of IMU orientation samples.

    stamps: sample times (s, any origin; sorted here, repeated stamps keep their first sample);
    quats_xyzw: ``(n, 4)`` orientations in ROS order ``(x, y, z, w)``; expected: the expected fused angles;
    phase: ``(stamps, phase)`` samples of the gait phase (rad), interpolated onto the IMU stamps (unwrapped,
    so a wrap at +-pi is not averaged across); samples outside the phase's time span are dropped;
    forward_start, fall_time: seconds from the first written sample (``forward_start`` and ``fall_time``
    header keys); fell: the trial's fall flag; meta: a JSON object kept as the ``meta`` header.
    """
    path = Path(path)
    t, wxyz, dropped = _clean_samples(path, stamps, quats_xyzw)
    exp = expected or ExpectedAngles()
    ph = None
    if phase is not None:
        t, wxyz, ph = _on_phase(path, t, wxyz, phase)
    elif exp.pitch_mag != 0.0 or exp.roll_mag != 0.0:
        raise LogFormatError(f"{path}: expected-angle sinusoids (pitch_mag/roll_mag) need the gait phase")
    pitch, roll, _, _ = fused_from_quat_array(wxyz)
    t0 = float(t[0])
    header: dict[str, object] = {"fell": bool(fell), "fall_time": fall_time, "forward_start": forward_start}
    if meta:
        header["meta"] = dict(meta)
    names = ["t", "qw", "qx", "qy", "qz", "fused_pitch", "fused_roll"]
    cols = [t - t0, *wxyz.T, pitch, roll]
    if ph is not None:
        header.update({f"expected_{k}": float(getattr(exp, k)) for k in EXPECTED_KEYS})
        names.append("phase")
        cols.append(ph)
    else:
        names += ["exp_pitch", "exp_roll"]
        cols += [np.full(t.size, exp.pitch_offset), np.full(t.size, exp.roll_offset)]
    _write_csv(path, header, names, np.column_stack(cols))
    return ImuLogSummary(path, int(t.size), float(t[-1] - t0), dropped, bool(fell))


def _clean_samples(path: Path, stamps, quats_xyzw) -> tuple[np.ndarray, np.ndarray, int]:
    """The IMU samples checked (one unit quaternion per finite stamp), sorted by stamp, repeated stamps dropped
    (the first kept), normalized and in (w, x, y, z) order; and how many were dropped."""
    t = np.asarray(stamps, dtype=float).reshape(-1)
    q = np.asarray(quats_xyzw, dtype=float)
    if q.ndim != 2 or q.shape != (t.size, 4):
        raise LogFormatError(f"{path}: need one (x, y, z, w) quaternion per stamp, got {q.shape} for {t.size} stamps")
    if t.size < 2:
        raise LogFormatError(f"{path}: only {t.size} IMU sample(s); a log needs at least 2")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(q))):
        raise LogFormatError(f"{path}: an IMU stamp or orientation is NaN or infinite")
    norms = np.linalg.norm(q, axis=1)
    bad = np.flatnonzero(np.abs(norms - 1.0) > 0.1)
    if bad.size:
        raise LogFormatError(
            f"{path}: IMU sample {int(bad[0])} has orientation (x, y, z, w) = {tuple(q[bad[0]].tolist())!r} of "
            f"norm {norms[bad[0]]:.3g}; the IMU must publish its orientation (an all-zero quaternion means "
            "'no orientation estimate' in sensor_msgs/msg/Imu)"
        )
    order = np.argsort(t, kind="stable")
    t, q = t[order], q[order]
    keep = np.concatenate([[True], np.diff(t) > 0])
    dropped = int(np.count_nonzero(~keep))
    t, q = t[keep], q[keep] / norms[order][keep][:, None]
    return t, q[:, [3, 0, 1, 2]], dropped


def _on_phase(path: Path, t: np.ndarray, wxyz: np.ndarray, phase) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The samples within the gait phase's time span and the phase (unwrapped, interpolated, wrapped) at them."""
    pt = np.asarray(phase[0], dtype=float).reshape(-1)
    pv = np.asarray(phase[1], dtype=float).reshape(-1)
    if pt.size != pv.size or pt.size < 2:
        raise LogFormatError(f"{path}: the gait phase needs at least 2 samples (got {pt.size})")
    po = np.argsort(pt, kind="stable")
    pt, pv = pt[po], pv[po]
    pk = np.concatenate([[True], np.diff(pt) > 0])
    pt, pv = pt[pk], np.unwrap(pv[pk])
    inside = (t >= pt[0]) & (t <= pt[-1])
    t, wxyz = t[inside], wxyz[inside]
    if t.size < 2:
        raise LogFormatError(f"{path}: fewer than 2 IMU samples lie within the gait phase's time span")
    ph = _wrap(np.interp(t, pt, pv))
    return t, wxyz, ph


def _write_csv(path: Path, header: dict[str, object], names: list[str], data: np.ndarray) -> None:
    """The header lines and the columns, written to a temporary file that then replaces ``path``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".part")
    with open(tmp, "w", encoding="utf-8", newline="") as fh:
        for k, v in header.items():
            fh.write(f"# {k}: {json.dumps(v)}\n")
        fh.write(",".join(names) + "\n")
        for row in data:
            fh.write(",".join(repr(float(v)) for v in row) + "\n")
    tmp.replace(path)  # a reader never sees half a log
