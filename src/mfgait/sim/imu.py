"""The simulated IMU: what the gait's feedback sees of the trunk orientation.

Two sensing modes, chosen per world with ``imu`` (``[sim] imu = ...`` / ``[real] imu = ...`` in a config):

``"estimator"`` (default)
    A gyroscope and an accelerometer on the IMU site, read from MuJoCo each controller tick with
    ``mj_objectVelocity`` / ``mj_objectAcceleration`` (after ``mj_rnePostConstraint``; this agrees with the MJCF's
    ``gyro`` and ``accelerometer`` sensors, which stay switched off for speed), rotated into the IMU frame
    (the world's mounting error ``imu_mount_pitch``/``imu_mount_roll``), with a per-trial constant bias
    (``gyro_bias_std`` rad/s, ``acc_bias_std`` m/s^2 per axis) and white noise per sample (``gyro_noise``,
    ``acc_noise``), fed to the complementary filter :class:`mfgait.gait.attitude.AttitudeEstimator`
    (gains ``att_kp``, ``att_ti``, ``att_kp_quick``, ``att_ti_quick``, ``att_quick_time``). The filter starts
    when walking starts, as on a robot that has stood still: from the tilt of the accelerometer averaged over
    the second half of the settle phase, with a zero gyro bias estimate. The fused
    pitch and roll of its estimate are what the gait gets (``sensor_latency`` ticks later, in the runner).
    A walking robot's accelerations tilt the accelerometer's "up", so the estimate has the
    acceleration-induced errors of a real robot's.

``"true+noise"``
    The previous model, kept to reproduce old results bit for bit: the fused angles of the true trunk
    orientation plus a per-trial bias (``imu_bias_std``), the mounting error and white noise (``imu_noise``).

Either way the true (gravity-relative) fused pitch and roll of the trunk are recorded beside the estimate,
for analysis only (:meth:`ImuModel.truth`, ``TrialResult.truth``). On a slope (gravity rotated, see
:mod:`mfgait.sim.disturbances`) "true" is relative to gravity, as an IMU measures it.
"""

from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np

from mfgait.errors import ConfigError
from mfgait.gait.attitude import AttitudeEstimator, AttitudeGains, quat_from_axis_angle, quat_mul

IMU_MODES = ("estimator", "true+noise")

#: World fields of the sensing model (besides imu_noise, imu_bias_std, imu_mount_*, sensor_latency).
SENSING_FIELDS = ("gyro_noise", "gyro_bias_std", "acc_noise", "acc_bias_std", "att_kp", "att_ti", "att_kp_quick",
                  "att_ti_quick", "att_quick_time")


def validate_sensing(w: Any, source: str = "<world>") -> None:
    """Check the world's sensing fields (ConfigError naming the field and value)."""
    if w.imu not in IMU_MODES:
        raise ConfigError(f"{source}: world.imu must be one of {', '.join(repr(m) for m in IMU_MODES)}, "
                          f"got {w.imu!r}")
    for n in SENSING_FIELDS:
        v = getattr(w, n)
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v < 0:
            raise ConfigError(f"{source}: world.{n} must be a finite number >= 0, got {v!r}")
    if w.att_kp > 200 or w.att_kp_quick > 200:
        raise ConfigError(f"{source}: world.att_kp and world.att_kp_quick must be <= 200 1/s (the filter runs "
                          f"at 100 Hz), got {w.att_kp!r}, {w.att_kp_quick!r}")
    if w.att_kp == 0 and w.imu == "estimator":
        raise ConfigError(f"{source}: world.att_kp = 0 makes the estimator integrate the gyro only (its tilt "
                          f"drifts without bound); use att_kp > 0")


def attitude_gains(w: Any) -> AttitudeGains:
    return AttitudeGains(kp=float(w.att_kp), ti=float(w.att_ti), kp_quick=float(w.att_kp_quick),
                         ti_quick=float(w.att_ti_quick), quick_time=float(w.att_quick_time))


def _asin(v: float) -> float:
    return math.asin(v if -1.0 < v < 1.0 else (1.0 if v > 0 else -1.0))


class ImuModel:
    """The IMU of one runner (model and world fixed); :meth:`begin` starts a trial."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, trunk: int, imu_site: int, world: Any,
                 dt: float, gravity_quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)) -> None:
        """``gravity_quat`` rotates the model's world frame into a frame whose z is "up" against gravity
        (identity unless the world has a slope)."""
        self.m, self.d, self.trunk, self.site, self.w, self.dt = model, data, trunk, imu_site, world, dt
        self.mode = world.imu
        self.qg = tuple(float(v) for v in gravity_quat)
        self._tilted = self.qg != (1.0, 0.0, 0.0, 0.0)
        # IMU frame = trunk frame rotated by the mounting error (pitch about y, then roll about x)
        qm = quat_mul(quat_from_axis_angle((0.0, 1.0, 0.0), world.imu_mount_pitch),
                      quat_from_axis_angle((1.0, 0.0, 0.0), world.imu_mount_roll))
        w_, x, y, z = qm
        c = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w_ * z), 2 * (x * z + w_ * y)],
                      [2 * (x * y + w_ * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w_ * x)],
                      [2 * (x * z - w_ * y), 2 * (y * z + w_ * x), 1 - 2 * (x * x + y * y)]])
        # site frame -> trunk frame (the site's orientation on the trunk is known by design, as on a robot),
        # then trunk frame -> IMU frame (the unknown mounting error)
        sw, sx, sy, sz = (float(v) for v in model.site_quat[imu_site])
        site_R = np.array([[1 - 2 * (sy * sy + sz * sz), 2 * (sx * sy - sw * sz), 2 * (sx * sz + sw * sy)],
                           [2 * (sx * sy + sw * sz), 1 - 2 * (sx * sx + sz * sz), 2 * (sy * sz - sw * sx)],
                           [2 * (sx * sz - sw * sy), 2 * (sy * sz + sw * sx), 1 - 2 * (sx * sx + sy * sy)]])
        if int(model.site_bodyid[imu_site]) != int(trunk):
            raise ValueError("the IMU site must be on the trunk body")
        self._mount_T = c.T @ site_R
        self._mounted = bool(world.imu_mount_pitch or world.imu_mount_roll) or not np.allclose(site_R, np.eye(3))
        self.estimator = AttitudeEstimator(attitude_gains(world), dt) if self.mode == "estimator" else None
        self._vel = np.zeros(6)
        self._acc = np.zeros(6)
        self.read = self._read_estimator if self.mode == "estimator" else self._read_true

    # ------------------------------------------------------------------------------------------ raw sensors
    def gyro_acc(self) -> tuple[np.ndarray, np.ndarray]:
        """Noise-free gyro (rad/s) and accelerometer (m/s^2, specific force) in the IMU site frame, from the
        last forward pass: the gyro equals MuJoCo's ``gyro`` sensor, the accelerometer its ``accelerometer``
        within 3 % + 0.05 m/s^2 (tests/test_sim_sensing_disturbances.py)."""
        m, d = self.m, self.d
        mujoco.mj_rnePostConstraint(m, d)
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, self.site, self._vel, 1)
        mujoco.mj_objectAcceleration(m, d, mujoco.mjtObj.mjOBJ_SITE, self.site, self._acc, 1)
        return self._vel[0:3], self._acc[3:6]

    # ------------------------------------------------------------------------------------------ a trial
    def begin(self, rng: np.random.Generator, sensor_rng: np.random.Generator, settle_ticks: int, n: int) -> None:
        """Start a trial of ``settle_ticks`` + ``n`` ticks (before the settle phase). The estimator's noise and
        bias come from ``sensor_rng`` so that they do not shift any other per-trial draw; the ``true+noise``
        draws are taken from the trial's main stream ``rng`` by :meth:`start_walk`, exactly where they were
        before the estimator existed (old results reproduce bit for bit)."""
        w = self.w
        self._n = n
        self._tp = np.zeros(n)
        self._tr = np.zeros(n)
        self._ep = np.zeros(n)
        self._er = np.zeros(n)
        if self.mode == "true+noise":
            return
        total = settle_ticks + n
        self._gyro_bias = sensor_rng.standard_normal(3) * w.gyro_bias_std
        self._acc_bias = sensor_rng.standard_normal(3) * w.acc_bias_std
        self._gn = sensor_rng.standard_normal((total, 3)) * w.gyro_noise
        self._an = sensor_rng.standard_normal((total, 3)) * w.acc_noise
        self._i = 0
        self._started = False
        self._settle_ticks = settle_ticks
        self._acc_sum = np.zeros(3)
        self._acc_count = 0

    def start_walk(self, rng: np.random.Generator):
        """Called when walking starts; returns ``read(k) -> (fused pitch, fused roll)`` for walking tick k."""
        if self.mode == "true+noise":
            w = self.w
            self._noise = (rng.standard_normal((self._n, 2)) * w.imu_noise).tolist()
            bias = rng.standard_normal(2) * w.imu_bias_std
            self._off = (float(bias[0]) + w.imu_mount_pitch, float(bias[1]) + w.imu_mount_roll)
        return self.read

    def _measure(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        g, a = self.gyro_acc()
        if self._mounted:
            g = self._mount_T @ g
            a = self._mount_T @ a
        i = self._i
        self._i = i + 1
        g = g + self._gyro_bias + self._gn[i]
        a = a + self._acc_bias + self._an[i]
        return (float(g[0]), float(g[1]), float(g[2])), (float(a[0]), float(a[1]), float(a[2]))

    def settle_tick(self) -> None:
        """Called once per settle tick (no-op for ``true+noise``): the accelerometer readings of the second half
        of the settle phase (the robot stands in the halt pose; in the first half it is dropped the last
        millimetre onto the floor and lands) are averaged to start the filter when walking starts."""
        if self.estimator is None:
            return
        i = self._i
        gyro, acc = self._measure()
        if 2 * i >= self._settle_ticks:
            self._acc_sum += acc
            self._acc_count += 1

    def _start_estimator(self, acc) -> None:
        """Start the filter as a robot that has stood still: from the averaged accelerometer tilt (its bias
        included), gyro bias estimate 0 (the residual bias ``gyro_bias_std`` is learned while walking)."""
        if self._acc_count:
            acc = tuple(float(v) for v in self._acc_sum / self._acc_count)
        self.estimator.reset(acc=acc)
        self._started = True

    def true_fused(self) -> tuple[float, float]:
        """True gravity-relative fused (pitch, roll) of the trunk."""
        q = self.d.xquat[self.trunk]
        qw, qx, qy, qz = float(q[0]), float(q[1]), float(q[2]), float(q[3])
        if self._tilted:
            qw, qx, qy, qz = quat_mul(self.qg, (qw, qx, qy, qz))
        return _asin(2.0 * (qw * qy - qx * qz)), _asin(2.0 * (qw * qx + qy * qz))

    def _read_true(self, k: int) -> tuple[float, float]:
        tp, tr = self.true_fused()
        nz = self._noise[k]
        fp = tp + self._off[0] + nz[0]
        fr = tr + self._off[1] + nz[1]
        self._tp[k], self._tr[k], self._ep[k], self._er[k] = tp, tr, fp, fr
        return fp, fr

    def _read_estimator(self, k: int) -> tuple[float, float]:
        gyro, acc = self._measure()
        est = self.estimator
        if not self._started:
            self._start_estimator(acc)
        est.update(gyro, acc)
        fp, fr = est.fused_pitch_roll()
        tp, tr = self.true_fused()
        self._tp[k], self._tr[k], self._ep[k], self._er[k] = tp, tr, fp, fr
        return fp, fr

    def truth(self, n_done: int) -> dict[str, np.ndarray]:
        """Per walking tick: true fused pitch/roll and the sensed ones (before the sensor latency)."""
        return {"true_pitch": self._tp[:n_done].copy(), "true_roll": self._tr[:n_done].copy(),
                "sensed_pitch": self._ep[:n_done].copy(), "sensed_roll": self._er[:n_done].copy()}
