"""Fused angles against independently constructed rotations (scipy) and round trips."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation as Rot

from mfgait.gait.fused import (
    fused_from_quat,
    fused_from_quat_array,
    fused_from_rotmat,
    fused_from_rotmat_array,
    fused_pitch_roll_from_quat,
    fused_pitch_roll_from_rotmat,
    quat_from_fused,
    rotmat_from_fused,
    wrap_angle,
)


def quat(r: Rot) -> np.ndarray:
    x, y, z, w = r.as_quat()  # scipy is scalar-last
    return np.array([w, x, y, z])


@pytest.mark.parametrize("a", [-1.2, -0.3, 0.0, 0.2, 0.7, 1.5])
def test_pure_rotations(a):
    # pure pitch about y: fused pitch = a (|a| < pi/2)
    f = fused_from_quat(quat(Rot.from_euler("y", a)))
    assert f.pitch == pytest.approx(a, abs=1e-12)
    assert f.roll == pytest.approx(0.0, abs=1e-12)
    assert f.yaw == pytest.approx(0.0, abs=1e-12)
    assert f.hemi == 1
    # pure roll about x
    f = fused_from_rotmat(Rot.from_euler("x", a).as_matrix())
    assert (f.pitch, f.roll, f.yaw, f.hemi) == pytest.approx((0.0, a, 0.0, 1), abs=1e-12)
    # pure yaw about z: any angle in (-pi, pi]
    for yaw in (a, 2 * a, 3.0):
        f = fused_from_quat(quat(Rot.from_euler("z", yaw)))
        assert (f.pitch, f.roll, f.hemi) == pytest.approx((0.0, 0.0, 1), abs=1e-12)
        assert f.yaw == pytest.approx(wrap_angle(yaw), abs=1e-12)


def test_signs_forward_lean_and_right_lean():
    # rotating about +y tips the body x-axis down: forward lean = positive pitch
    R = Rot.from_euler("y", 0.3).as_matrix()
    assert R[:, 0][2] < 0 and fused_from_rotmat(R).pitch > 0
    # rotating about +x moves the top (body z) toward -y; positive roll
    R = Rot.from_euler("x", 0.3).as_matrix()
    assert R[:, 2][1] < 0 and fused_from_rotmat(R).roll > 0


def test_against_intrinsic_zyx_euler():
    # R = Rz(psi) Ry(theta) Rx(phi): fused pitch equals the Euler pitch, sin(fused roll) = cos(theta) sin(phi)
    rng = np.random.default_rng(1)
    for _ in range(200):
        psi, th, ph = rng.uniform(-3, 3), rng.uniform(-1.5, 1.5), rng.uniform(-1.5, 1.5)
        r = Rot.from_euler("ZYX", [psi, th, ph])
        for f in (fused_from_quat(quat(r)), fused_from_rotmat(r.as_matrix())):
            assert f.pitch == pytest.approx(th, abs=1e-10)
            assert f.roll == pytest.approx(math.asin(math.cos(th) * math.sin(ph)), abs=1e-10)


def test_yaw_and_hemisphere_from_tilt_decomposition():
    # Build R = tilt(gamma_w, alpha) * yaw(psi): a yaw about z then a tilt about a horizontal world axis.
    rng = np.random.default_rng(2)
    for _ in range(500):
        psi = rng.uniform(-math.pi, math.pi)
        axis_angle = rng.uniform(-math.pi, math.pi)
        alpha = rng.uniform(0, math.pi)
        axis = np.array([math.cos(axis_angle), math.sin(axis_angle), 0.0])
        r = Rot.from_rotvec(alpha * axis) * Rot.from_euler("z", psi)
        hemi = 1 if alpha <= math.pi / 2 else -1
        R = r.as_matrix()
        bx, by = R[:, 0], R[:, 1]  # body axes in world
        for f in (fused_from_quat(quat(r)), fused_from_rotmat(R)):
            assert wrap_angle(f.yaw - psi) == pytest.approx(0.0, abs=1e-9)
            if abs(alpha - math.pi / 2) > 1e-6:
                assert f.hemi == hemi
            assert math.sin(f.pitch) == pytest.approx(-bx[2], abs=1e-12)
            assert math.sin(f.roll) == pytest.approx(by[2], abs=1e-12)
            assert math.sin(f.pitch) ** 2 + math.sin(f.roll) ** 2 <= 1 + 1e-12


def test_round_trips_random_rotations():
    rng = np.random.default_rng(3)
    rs = Rot.random(1000, random_state=rng)
    for r in rs:
        q = quat(r)
        R = r.as_matrix()
        f = fused_from_quat(q)
        q2 = quat_from_fused(*f)
        assert min(np.abs(q2 - q).max(), np.abs(q2 + q).max()) < 1e-9
        assert np.abs(rotmat_from_fused(*fused_from_rotmat(R)) - R).max() < 1e-9
        assert fused_from_quat(-q) == pytest.approx(f, abs=1e-12)  # q and -q are the same rotation
    # and from fused angles: fused -> rotation -> fused
    for _ in range(500):
        th, ph = rng.uniform(-1.5, 1.5, 2)
        if math.sin(th) ** 2 + math.sin(ph) ** 2 >= 1:
            continue
        psi = rng.uniform(-math.pi, math.pi)
        h = int(rng.choice([-1, 1]))
        f = fused_from_rotmat(rotmat_from_fused(th, ph, psi, h))
        assert (f.pitch, f.roll, wrap_angle(f.yaw - psi), f.hemi) == pytest.approx((th, ph, 0.0, h), abs=1e-9)
        R = rotmat_from_fused(th, ph, psi, h)
        assert R @ R.T == pytest.approx(np.eye(3), abs=1e-12) and np.linalg.det(R) == pytest.approx(1.0)


def test_vectorized_and_fast_paths_agree():
    rng = np.random.default_rng(4)
    rs = Rot.random(300, random_state=rng)
    Q = np.array([quat(r) for r in rs])
    Rm = rs.as_matrix()
    p, r_, y, h = fused_from_quat_array(Q)
    p2, r2, y2, h2 = fused_from_rotmat_array(Rm.reshape(-1, 9))
    for k in range(len(rs)):
        f = fused_from_quat(Q[k])
        assert (p[k], r_[k], y[k], h[k]) == pytest.approx(tuple(f), abs=1e-12)
        assert (p2[k], r2[k], h2[k]) == pytest.approx((f.pitch, f.roll, f.hemi), abs=1e-10)
        assert wrap_angle(y2[k] - f.yaw) == pytest.approx(0.0, abs=1e-9)
        assert fused_pitch_roll_from_quat(*Q[k]) == pytest.approx((f.pitch, f.roll), abs=1e-12)
        assert fused_pitch_roll_from_rotmat(Rm[k].ravel()) == pytest.approx((f.pitch, f.roll), abs=1e-10)
        assert fused_pitch_roll_from_rotmat(Rm[k]) == pytest.approx((f.pitch, f.roll), abs=1e-10)


def test_mujoco_xmat_convention():
    # xmat is row-major body->world: world = R @ body. A forward lean of 0.2 rad about +y.
    R = Rot.from_euler("y", 0.2).as_matrix()
    assert fused_pitch_roll_from_rotmat(R.ravel().tolist()) == pytest.approx((0.2, 0.0), abs=1e-12)


def test_bad_inputs():
    with pytest.raises(ValueError, match="non-zero"):
        fused_from_quat([0, 0, 0, 0])
    with pytest.raises(ValueError, match="domain"):
        rotmat_from_fused(1.2, 1.2)
    with pytest.raises(ValueError, match="shape"):
        fused_from_quat_array(np.zeros((3, 3)))
