"""Fused angles (Allgeuer & Behnke): fused pitch, roll, yaw and hemisphere, and their inverse.

Conventions (the same as MuJoCo):

* ``R`` is the body -> world rotation matrix (``data.xmat`` reshaped to 3x3); its third row is the world
  z-axis expressed in body coordinates.
* Quaternions are ``(w, x, y, z)`` (``data.xquat``, a ``framequat`` sensor, free-joint ``qpos[3:7]``).

Definitions (1-based matrix indices, ``R31 = R[2, 0]``):

* fused pitch ``theta = asin(-R31)`` in [-pi/2, pi/2]; ``theta > 0`` means leaning forward;
* fused roll ``phi = asin(R32)`` in [-pi/2, pi/2]; ``phi > 0`` means leaning right (rotation about +x);
* fused yaw ``psi`` in (-pi, pi]: the yaw of the rotation once the tilt is removed; with ``q = q_tilt * q_yaw``
  (tilt about a horizontal world axis, yaw about z), ``psi = 2 atan2(z, w)``;
* hemisphere ``h = +1`` if ``R33 >= 0`` (the body z-axis points up), else ``-1``.

The scalar functions (:func:`fused_pitch_roll_from_quat`, :func:`fused_pitch_roll_from_rotmat`) use only
:mod:`math` and are meant for the 10 ms controller tick; the ``*_array`` functions are vectorized over a
leading axis for offline use.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

__all__ = [
    "FusedAngles",
    "fused_from_quat",
    "fused_from_rotmat",
    "fused_pitch_roll_from_quat",
    "fused_pitch_roll_from_rotmat",
    "fused_from_quat_array",
    "fused_from_rotmat_array",
    "quat_from_fused",
    "rotmat_from_fused",
    "wrap_angle",
]

_PI = math.pi
_TWO_PI = 2.0 * math.pi


class FusedAngles(NamedTuple):
    """Fused angles of one orientation (radians; ``hemi`` is +1 or -1)."""

    pitch: float
    roll: float
    yaw: float
    hemi: int


def wrap_angle(a: float) -> float:
    """Wrap an angle into (-pi, pi]."""
    a = math.fmod(a + _PI, _TWO_PI)
    if a <= 0.0:
        a += _TWO_PI
    return a - _PI


def _asin_clamped(v: float) -> float:
    if v >= 1.0:
        return 0.5 * _PI
    if v <= -1.0:
        return -0.5 * _PI
    return math.asin(v)


def fused_pitch_roll_from_quat(w: float, x: float, y: float, z: float) -> tuple[float, float]:
    """Fused pitch and roll of a unit quaternion ``(w, x, y, z)``; the fast path for the controller tick."""
    return _asin_clamped(2.0 * (w * y - x * z)), _asin_clamped(2.0 * (w * x + y * z))


def fused_pitch_roll_from_rotmat(R: Sequence) -> tuple[float, float]:
    """Fused pitch and roll of a body->world rotation matrix (3x3 nested sequence or a flat 9-vector)."""
    if len(R) == 9:
        return _asin_clamped(-float(R[6])), _asin_clamped(float(R[7]))
    return _asin_clamped(-float(R[2][0])), _asin_clamped(float(R[2][1]))


def fused_from_quat(q: Sequence[float] | np.ndarray) -> FusedAngles:
    """Fused pitch, roll, yaw and hemisphere of a quaternion ``(w, x, y, z)``.

    The quaternion is normalized first; ``q`` and ``-q`` give the same result.
    """
    w, x, y, z = (float(v) for v in q)
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if not n > 0.0 or not math.isfinite(n):
        raise ValueError(f"quaternion must be finite and non-zero, got {tuple(q)!r}")
    w, x, y, z = w / n, x / n, y / n, z / n
    pitch, roll = fused_pitch_roll_from_quat(w, x, y, z)
    yaw = wrap_angle(2.0 * math.atan2(z, w))
    hemi = 1 if 0.5 - (x * x + y * y) >= 0.0 else -1
    return FusedAngles(pitch, roll, yaw, hemi)


def _yaw_of_rotmat(R11, R12, R13, R21, R22, R23, R31, R32, R33) -> float:
    # Numerically robust 4-branch formula (rot_conv FYawOfRotmat); each branch is 2*atan2 of a
    # quantity proportional to (w, z) of the quaternion computed from a different diagonal pivot.
    tr = R11 + R22 + R33
    if tr >= 0.0:
        yaw = 2.0 * math.atan2(R21 - R12, 1.0 + tr)
    elif R33 >= R22 and R33 >= R11:
        yaw = 2.0 * math.atan2(1.0 - R11 - R22 + R33, R21 - R12)
    elif R22 >= R11:
        yaw = 2.0 * math.atan2(R32 + R23, R13 - R31)
    else:
        yaw = 2.0 * math.atan2(R13 + R31, R32 - R23)
    return wrap_angle(yaw)


def fused_from_rotmat(R: Sequence | np.ndarray) -> FusedAngles:
    """Fused pitch, roll, yaw and hemisphere of a body->world rotation matrix (3x3, or MuJoCo's flat 9-vector)."""
    M = np.asarray(R, dtype=float).reshape(3, 3)
    if not np.all(np.isfinite(M)):
        raise ValueError("rotation matrix must be finite")
    (R11, R12, R13), (R21, R22, R23), (R31, R32, R33) = M.tolist()
    pitch = _asin_clamped(-R31)
    roll = _asin_clamped(R32)
    yaw = _yaw_of_rotmat(R11, R12, R13, R21, R22, R23, R31, R32, R33)
    hemi = 1 if R33 >= 0.0 else -1
    return FusedAngles(pitch, roll, yaw, hemi)


def fused_from_quat_array(q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Vectorized :func:`fused_from_quat` over ``q`` of shape (n, 4); returns (pitch, roll, yaw, hemi) arrays."""
    q = np.asarray(q, dtype=float)
    if q.ndim != 2 or q.shape[1] != 4:
        raise ValueError(f"quaternion array must have shape (n, 4), got {q.shape}")
    n = np.linalg.norm(q, axis=1)
    if not np.all(np.isfinite(n)) or np.any(n == 0.0):
        raise ValueError("quaternions must be finite and non-zero")
    q = q / n[:, None]
    w, x, y, z = q.T
    pitch = np.arcsin(np.clip(2.0 * (w * y - x * z), -1.0, 1.0))
    roll = np.arcsin(np.clip(2.0 * (w * x + y * z), -1.0, 1.0))
    yaw = 2.0 * np.arctan2(z, w)
    yaw = np.where(yaw > np.pi, yaw - _TWO_PI, np.where(yaw <= -np.pi, yaw + _TWO_PI, yaw))
    hemi = np.where(0.5 - (x * x + y * y) >= 0.0, 1, -1)
    return pitch, roll, yaw, hemi


def fused_from_rotmat_array(R: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Vectorized :func:`fused_from_rotmat` over ``R`` of shape (n, 3, 3) or (n, 9)."""
    R = np.asarray(R, dtype=float)
    if R.ndim == 2 and R.shape[1] == 9:
        R = R.reshape(-1, 3, 3)
    if R.ndim != 3 or R.shape[1:] != (3, 3):
        raise ValueError(f"rotation array must have shape (n, 3, 3) or (n, 9), got {R.shape}")
    pitch = np.arcsin(np.clip(-R[:, 2, 0], -1.0, 1.0))
    roll = np.arcsin(np.clip(R[:, 2, 1], -1.0, 1.0))
    yaw = np.array([_yaw_of_rotmat(*m.ravel().tolist()) for m in R], dtype=float)
    hemi = np.where(R[:, 2, 2] >= 0.0, 1, -1)
    return pitch, roll, yaw, hemi


def _tilt_of_fused(pitch: float, roll: float, hemi: int) -> tuple[float, float, float]:
    """(gamma, sin(alpha), cos(alpha)) for the tilt axis angle gamma and tilt angle alpha."""
    sth = math.sin(pitch)
    sph = math.sin(roll)
    s = sth * sth + sph * sph
    if s >= 1.0:
        calpha = 0.0
        salpha = 1.0
    else:
        calpha = (1.0 if hemi >= 0 else -1.0) * math.sqrt(1.0 - s)
        salpha = math.sqrt(s)
    gamma = math.atan2(sth, sph)
    return gamma, salpha, calpha


def rotmat_from_fused(pitch: float, roll: float, yaw: float = 0.0, hemi: int = 1) -> np.ndarray:
    """Body->world rotation matrix with the given fused angles (rot_conv ``RotmatFromFused``).

    ``sin(pitch)^2 + sin(roll)^2`` must not exceed 1 (the fused pitch/roll domain); on the boundary the
    tilt is 90 degrees and the hemisphere is irrelevant.
    """
    sth = math.sin(pitch)
    sph = math.sin(roll)
    if sth * sth + sph * sph > 1.0 + 1e-12:
        raise ValueError(f"fused pitch {pitch!r} and roll {roll!r} are outside the domain sin^2+sin^2 <= 1")
    gamma, sa, ca = _tilt_of_fused(pitch, roll, hemi)
    cg, sg = math.cos(gamma), math.sin(gamma)
    c, s = math.cos(yaw + gamma), math.sin(yaw + gamma)
    A, B, C, D = cg * c, sg * c, cg * s, sg * s
    return np.array(
        [
            [A + D * ca, B - C * ca, sa * s],
            [C - B * ca, D + A * ca, -sa * c],
            [-sth, sph, ca],
        ]
    )


def quat_from_fused(pitch: float, roll: float, yaw: float = 0.0, hemi: int = 1) -> np.ndarray:
    """Unit quaternion ``(w, x, y, z)`` with the given fused angles (``w >= 0`` is not enforced)."""
    sth = math.sin(pitch)
    sph = math.sin(roll)
    if sth * sth + sph * sph > 1.0 + 1e-12:
        raise ValueError(f"fused pitch {pitch!r} and roll {roll!r} are outside the domain sin^2+sin^2 <= 1")
    gamma, sa, ca = _tilt_of_fused(pitch, roll, hemi)
    alpha = math.atan2(sa, ca)
    ch, sh = math.cos(0.5 * alpha), math.sin(0.5 * alpha)
    hy = 0.5 * yaw
    return np.array([ch * math.cos(hy), sh * math.cos(gamma + hy), sh * math.sin(gamma + hy), ch * math.sin(hy)])
