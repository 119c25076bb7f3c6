"""The MuJoCo trial runner: one fresh, seeded trial of the gait with Fused Feedback (thesis Sec. 6.1).

Protocol: the robot is placed in the halt pose (the resetter: a fresh state per trial), settles, walks on the
spot for ``walk_in_place`` seconds, then forward for ``walk_forward`` seconds. The controller runs at 100 Hz
(``nstep`` physics steps of at most 2 ms between ticks); the log is taken at the controller rate. A fall
(trunk tilt or height beyond the limits) ends the trial and is flagged.

Per-trial randomness (IMU noise and bias, initial joint and trunk perturbations, friction jitter) comes from
``numpy.random.default_rng([seed, world_seed])``, so repeated trials differ as simulator runs do and the same
seed reproduces a trial exactly.
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from mfgait.gait.config import GaitConfig
from mfgait.gait.engine import GaitEngine
from mfgait.gait.feedback import GAIN_NAMES, ExpectedAngles, FeedbackConfig, FusedFeedback, GainMatrix
from mfgait.gait.poses import JOINT_NAMES
from mfgait.gait.trial_log import TrialLog
from mfgait.sim.model import RobotIndex, place_in_pose
from mfgait.sim.protocol import TrialConfig
from mfgait.sim.robot_description import DEFAULT_ROBOT, RobotDescription, load_robot
from mfgait.sim.world import WorldConfig, get_world

CONTROL_DT = 0.01

#: Hand-tuned reference gains of the simulated robot (the "expert" gains; see docs/SIM.md): sagittal arm and
#: support-foot feedback only, like the thesis's 4D experiment. Tuned by hand on pushed trials (10 N for 0.15 s
#: from behind and from the front); FootAngleY.D >= 2 or FootAngleY.P >= 2 alone makes the robot oscillate and fall.
DEFAULT_GAINS: dict[str, float] = {
    "ArmAngleY.P": 1.0,
    "ArmAngleY.D": 0.5,
    "FootAngleY.P": 0.5,
    "FootAngleY.D": 1.0,
}

#: Expected fused angles of the default robot (its robot.toml [expected]; benchmarks/fit_expected.py).
DEFAULT_EXPECTED = load_robot(DEFAULT_ROBOT).expected


@dataclass
class TrialResult:
    """A trial's log and its summary numbers (``summary`` holds the CLI's JSON keys)."""

    log: TrialLog
    summary: dict[str, Any] = field(default_factory=dict)
    #: per walking tick, for analysis only: true (gravity-relative) and sensed fused pitch/roll (mfgait.sim.imu)
    truth: dict[str, np.ndarray] = field(default_factory=dict)


def gains_matrix(gains: dict[str, float] | GainMatrix | None, source: str = "--gain") -> GainMatrix:
    """A GainMatrix from named gains (unknown names raise ConfigError)."""
    if isinstance(gains, GainMatrix):
        return gains
    return GainMatrix.from_dict(dict(gains or {}), source=source)


class SimRunner:
    """Builds a world once and runs any number of seeded trials in it."""

    def __init__(self, world: str | WorldConfig = "sim", gait: GaitConfig | None = None,
                 feedback: FeedbackConfig | None = None, expected: ExpectedAngles | None = None,
                 world_overrides: dict[str, Any] | None = None, evaluate_sensors: bool = False,
                 robot: str | Path | RobotDescription | None = None) -> None:
        """``robot`` (a shipped name, a robot directory or its robot.toml; default: the world's ``robot``) gives
        the model, the joint roles, the servos, the gait parameters and the expected angles; ``gait`` and
        ``expected`` replace the robot's.

        ``evaluate_sensors=False`` (default) switches MuJoCo's sensor stage off for speed: the gait reads the
        trunk orientation from ``data.xquat``, which equals the IMU ``framequat`` sensor exactly (the site is
        aligned with the trunk and both come from the last forward pass); gyro and accelerometer are then
        not updated in ``data.sensordata``. (That is the ``imu = "true+noise"`` path; the default attitude
        estimator reads gyro and accelerometer itself, mfgait.sim.imu, with or without the sensor stage.)"""
        self.world = get_world(world, world_overrides)
        self.world.validate()
        self.robot = rd = load_robot(robot if robot is not None else self.world.robot)
        self.gait_config = gait or rd.gait
        self.feedback_config = feedback or FeedbackConfig()
        w = self.world
        # the world's expected angles (an operator's refit on that robot) over the robot's; ``expected`` wins
        self.expected = expected if expected is not None else w.expected_for(rd.name, rd.expected)
        self.model = m = rd.compile(w.obstacles)
        self.data = mujoco.MjData(m)
        self.idx = idx = RobotIndex.of(m, rd)
        self.joint_names = list(rd.roles)
        # the gait computes all 20 roles; a robot with fewer joints takes its own (actuators in role order)
        self._all_roles = idx.roles == list(range(len(JOINT_NAMES)))
        if list(idx.actuator) != list(range(m.nu)) or m.nu != len(idx.roles):
            raise RuntimeError("actuator order of the model does not match the robot's roles")
        self.nstep = max(1, int(round(CONTROL_DT / m.opt.timestep)))
        self.evaluate_sensors = evaluate_sensors
        if not evaluate_sensors:
            m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_SENSOR)
        # systematic world properties (fixed for all trials of this world)
        self.engine = GaitEngine(self.gait_config, CONTROL_DT)
        efforts = [self.engine.efforts[i] for i in idx.roles]
        for a, (kfull, eff) in enumerate(zip(rd.kp_full, efforts, strict=True)):
            kp = kfull * eff * w.servo_kp_scale
            m.actuator_gainprm[a, 0] = kp
            m.actuator_biasprm[a, 1] = -kp
        m.dof_damping[idx.dof] *= w.servo_damping_scale
        if w.servo_torque_scale != 1.0:
            m.actuator_forcerange[:] *= w.servo_torque_scale
        m.body_mass[idx.trunk] += w.trunk_mass_offset
        m.body_ipos[idx.trunk] += np.asarray(w.trunk_com_offset)
        for g in idx.soles:
            m.geom_solref[g] = (w.contact_timeconst, w.contact_dampratio)
        mujoco.mj_setConst(m, self.data)
        wrng = np.random.default_rng([w.world_seed, 7])
        offsets = wrng.standard_normal(len(JOINT_NAMES)) * w.joint_offset_std  # one draw per role, any robot
        self.joint_offsets = [float(offsets[i]) for i in idx.roles]
        self.total_mass = float(np.sum(m.body_mass))
        self.feedback = FusedFeedback(self.feedback_config, GainMatrix(), self.expected)
        self.engine.feedback = self.feedback
        # sensing (mfgait.sim.imu) and world disturbances (mfgait.sim.disturbances: slope, soft ground)
        from mfgait.sim import disturbances, imu

        self._floor = disturbances.apply_world_disturbances(m, w)
        site_name = getattr(getattr(self, "robot", None), "imu_site", "imu")  # a robot description's, if any
        site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, site_name)
        if site < 0:
            raise ValueError(f"the model has no IMU site {site_name!r}")
        self.imu = imu.ImuModel(m, self.data, idx.trunk, int(site), w, CONTROL_DT,
                                disturbances.gravity_quat_of_slope(w.slope_deg, w.slope_direction_deg))

    def pushes(self, seed: int) -> list[tuple[float, float, float, float]]:
        """The trial's pushes ``(time, force, duration, direction_deg)``: the world's ``push`` and its random
        ``pushes`` sequence (drawn from ``[seed, world_seed]``, or from the sequence's own seed)."""
        from mfgait.sim.disturbances import draw_pushes

        w = self.world
        out = [] if w.push is None else [(w.push.time, w.push.force, w.push.duration, w.push.direction_deg)]
        if w.pushes is not None:
            key = [int(seed), w.world_seed, 102] if w.pushes.seed is None else [w.pushes.seed, 102]
            out += draw_pushes(w.pushes, np.random.default_rng(key))
        return sorted(out)

    def latencies(self, seed: int) -> tuple[int, int]:
        """The trial's sensor and actuation latency (ticks): the world's, or drawn uniformly from its
        ``[lo, hi]`` ranges with ``default_rng([seed, world_seed, 103])`` (only when a range is given, so a
        world with fixed latencies draws nothing and its trials stay as they were)."""
        from mfgait.sim.world import latency_range

        w = self.world
        (s0, s1), (a0, a1) = latency_range(w.sensor_latency), latency_range(w.actuation_latency)
        if s0 == s1 and a0 == a1:
            return s0, a0
        rng = np.random.default_rng([int(seed), w.world_seed, 103])
        return int(rng.integers(s0, s1 + 1)), int(rng.integers(a0, a1 + 1))

    # ------------------------------------------------------------------------------------------ one trial
    def run(self, gains: dict[str, float] | GainMatrix | None = None, seed: int = 0,
            trial: TrialConfig | None = None, recorder: Any = None, log_joints: bool = True) -> TrialResult:
        """Run one trial; ``recorder`` (optional) gets ``recorder.frame(model, data)`` at its own rate.

        Kept in one piece: the reset, the 100 Hz control loop and the summary share some twenty local
        variables (model, data, the engine, the sensing and disturbance state, the log buffers) that the loop
        reads at every tick; passing them between functions would cost time on the simulator's hot path and
        hide the order of one tick (sense, feedback, gait, actuate, step physics, check the fall)."""
        trial = trial or TrialConfig()
        trial.validate()
        gm = gains_matrix(gains)
        wall0 = time.perf_counter()
        cpu0 = time.process_time()
        m, d, idx, w = self.model, self.data, self.idx, self.world
        rng = np.random.default_rng([int(seed), w.world_seed])
        nj = len(JOINT_NAMES)
        roles = idx.roles
        sub = None if self._all_roles else roles  # pick the robot's roles out of the gait's 20 outputs
        fall_height = trial.fall_height if trial.fall_height is not None else self.robot.fall_height
        # --- fresh state (the resetter)
        for g in idx.soles:
            m.geom_friction[g, 0] = w.foot_friction * (1.0 + w.friction_jitter * rng.uniform(-1.0, 1.0))
        if self._floor is not None:  # soft ground has the contact priority: it takes the soles' friction
            m.geom_friction[self._floor] = m.geom_friction[idx.soles[0]]
        eng = self.engine
        eng.reset()
        halt = list(eng.halt_positions)
        init = np.asarray(halt) + rng.standard_normal(nj) * w.init_joint_noise
        if sub is not None:
            halt = [halt[i] for i in sub]
            init = init[sub]
        tilt = tuple(rng.standard_normal(2) * w.init_tilt_noise)
        place_in_pose(m, d, idx, init, tilt=tilt)
        offsets = self.joint_offsets
        d.ctrl[:] = [h + o for h, o in zip(halt, offsets, strict=True)]
        nstep = self.nstep
        settle_ticks = int(round(trial.settle / CONTROL_DT))
        sensor = self.imu
        sensor.begin(rng, np.random.default_rng([int(seed), w.world_seed, 101]), settle_ticks,
                     int(round(trial.duration / CONTROL_DT)))
        for _ in range(settle_ticks):
            sensor.settle_tick()
            mujoco.mj_step(m, d, nstep=nstep)
            if recorder is not None:
                recorder.frame(m, d)
        # --- walking
        fb = self.feedback
        fb.set_gains(gm)
        fb.set_expected(self.expected)
        fb.reset()
        n = int(round(trial.duration / CONTROL_DT))
        fwd_tick = int(round(trial.walk_in_place / CONTROL_DT))
        sense = sensor.start_walk(rng)  # true+noise: its draws from the trial stream, where they always were
        sens_lat, act_lat = self.latencies(seed)
        sens_q: deque[tuple[float, float]] = deque(maxlen=sens_lat + 1)
        act_q: deque[list[float]] = deque(maxlen=act_lat + 1)
        backlash = w.servo_backlash
        has_offsets = any(o != 0.0 for o in offsets)
        qadr = idx.qpos
        from mfgait.sim.disturbances import push_schedule

        push_events = push_schedule(self.pushes(seed), n, CONTROL_DT)  # {tick: trunk force from then on}
        cos_fall = math.cos(trial.fall_tilt)
        # log buffers
        L_t = np.arange(n) * CONTROL_DT
        L_phase = np.zeros(n)
        L_fp = np.zeros(n)
        L_fr = np.zeros(n)
        L_ep = np.zeros(n)
        L_er = np.zeros(n)
        L_e = np.zeros((n, 6))
        L_qc = np.zeros((n, len(roles))) if log_joints else None
        L_qm = np.zeros((n, len(roles))) if log_joints else None
        L_pos = np.zeros((n, 3))
        fell = False
        fall_time = None
        qpos = d.qpos
        eng.set_command(0.0, 0.0, 0.0, walk=True)
        k = 0
        for k in range(n):
            if k == fwd_tick:
                eng.set_command(trial.gcv_x, trial.gcv_y, trial.gcv_z, walk=True)
            fp, fr = sense(k)
            sens_q.append((fp, fr))
            mp, mr = sens_q[0]
            out = eng.step(k * CONTROL_DT, mp, mr)
            act_q.append(out.positions if sub is None else [out.positions[i] for i in sub])
            target = act_q[0]
            if backlash > 0.0:
                q = qpos[qadr].tolist()
                ctrl = []
                for tj, qj, oj in zip(target, q, offsets, strict=True):
                    err = tj + oj - qj
                    if err > backlash:
                        ctrl.append(tj + oj - backlash)
                    elif err < -backlash:
                        ctrl.append(tj + oj + backlash)
                    else:
                        ctrl.append(qj)
                d.ctrl[:] = ctrl
            elif has_offsets:
                d.ctrl[:] = [tj + oj for tj, oj in zip(target, offsets, strict=True)]
            else:
                d.ctrl[:] = target
            force = push_events.get(k)
            if force is not None:
                d.xfrc_applied[idx.trunk, 0:3] = force
            mujoco.mj_step(m, d, nstep=nstep)
            # log (measured = what the gait saw this tick)
            L_phase[k] = out.phase
            L_fp[k] = mp
            L_fr[k] = mr
            L_ep[k] = fb.exp_pitch
            L_er[k] = fb.exp_roll
            L_e[k] = fb.e
            if L_qc is not None:
                L_qc[k] = act_q[-1]
                L_qm[k] = qpos[qadr]
            L_pos[k] = qpos[0:3]
            if recorder is not None:
                recorder.frame(m, d)
            tx, ty = qpos[4], qpos[5]
            if qpos[2] < fall_height or 1.0 - 2.0 * (tx * tx + ty * ty) < cos_fall:
                fell = True
                fall_time = float((k + 1) * CONTROL_DT)
                break
        d.xfrc_applied[idx.trunk, :] = 0.0
        n_done = k + 1
        wall = time.perf_counter() - wall0
        cpu = time.process_time() - cpu0
        sl = slice(0, n_done)
        log = TrialLog(
            t=L_t[sl], phase=L_phase[sl], fused_pitch=L_fp[sl], fused_roll=L_fr[sl], exp_pitch=L_ep[sl],
            exp_roll=L_er[sl], e=L_e[sl], q_cmd=None if L_qc is None else L_qc[sl],
            q_meas=None if L_qm is None else L_qm[sl], trunk_pos=L_pos[sl],
            forward_start=trial.walk_in_place, fell=fell, fall_time=fall_time,
            meta={"world": w.name, "seed": int(seed), "gains": gm.to_dict(nonzero_only=True),
                  "trial": asdict(replace(trial, fall_height=fall_height)), "joint_names": list(self.joint_names),
                  **({"latency": {"sensor": sens_lat, "actuation": act_lat}}
                     if isinstance(w.sensor_latency, tuple) or isinstance(w.actuation_latency, tuple) else {}),
                  **({} if self.robot.name == DEFAULT_ROBOT else {"robot": self.robot.name})},
        )
        sim_time = trial.settle + n_done * CONTROL_DT
        return TrialResult(log, summarize(log, trial, wall, sim_time, cpu, 2.0 / self.gait_config.gait_frequency),
                           truth=sensor.truth(n_done))


def summarize(log: TrialLog, trial: TrialConfig, wall: float, sim_time: float,
              cpu: float | None = None, stride: float = 2.0 / 2.4) -> dict[str, Any]:
    """The trial's summary: fall, distance and drift of the forward phase, speed, integrated |e_P| per plane.

    Positions are averaged over one stride (``stride`` s, default 2/f) before the forward phase starts and at
    the end of the trial, so the lateral rocking of the trunk does not enter distance and drift. A fallen trial
    ends its walk one stride before the fall (the topple is not walking): distance, drift and speed are those
    of the forward walk up to then, and 0 if the robot fell within a stride of the forward start.
    """
    pos = log.trunk_pos
    t = log.t
    w = max(1, int(round(stride / CONTROL_DT)))
    k0 = int(np.searchsorted(t, trial.walk_in_place - 1e-9))
    if log.fell and log.fall_time is not None:
        k1 = int(np.searchsorted(t, log.fall_time - stride - 1e-9))
        t_stop = float(t[k1 - 1] + CONTROL_DT) if k1 > 0 else 0.0
    else:
        k1 = len(t)
        t_stop = float(t[-1] + CONTROL_DT)
    if k0 < k1:
        start = pos[max(0, k0 - w):max(1, k0)].mean(axis=0)
        end = pos[max(k0, k1 - w):k1].mean(axis=0)
        distance = float(end[0] - start[0])
        lateral = float(end[1] - start[1])
        dur = t_stop - trial.walk_in_place
        speed = distance / dur if dur > 0 else 0.0
    else:
        distance = lateral = speed = 0.0
    cost_sag = float(np.sum(np.abs(log.e[:, 0])) * CONTROL_DT)
    cost_lat = float(np.sum(np.abs(log.e[:, 1])) * CONTROL_DT)
    return {
        "fell": bool(log.fell),
        "fall_time": log.fall_time,
        "distance": distance,
        "lateral_drift": abs(lateral),
        "speed": speed,
        "cost_sagittal": cost_sag,
        "cost_lateral": cost_lat,
        "realtime_factor": sim_time / wall if wall > 0 else float("inf"),
        "realtime_factor_cpu": sim_time / cpu if cpu else None,  # per CPU second (robust to a busy machine)
        "wall_time": wall,
        "sim_time": sim_time,
        "world": log.meta.get("world"),
        "seed": log.meta.get("seed"),
    }


_RUNNERS: dict[tuple, SimRunner] = {}


def run_trial(gains: dict[str, float] | GainMatrix | None = None, world: str | WorldConfig = "sim", seed: int = 0,
              trial: TrialConfig | None = None, world_overrides: dict[str, Any] | None = None,
              **kwargs: Any) -> TrialResult:
    """Run one trial in a cached :class:`SimRunner` of ``world`` (convenience wrapper)."""
    w = get_world(world, world_overrides)
    key = (repr(w),)
    runner = _RUNNERS.get(key)
    if runner is None:
        runner = _RUNNERS[key] = SimRunner(w)
    return runner.run(gains, seed, trial, **kwargs)


__all__ = ["SimRunner", "TrialConfig", "TrialResult", "run_trial", "summarize", "DEFAULT_GAINS",
           "DEFAULT_EXPECTED", "GAIN_NAMES", "CONTROL_DT"]
