"""World files with per-world expected angles and latency ranges, the shipped reality proxies,
the expected-angle refit (mfgait sim fit-expected) and the errors of bad world input."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from mfgait.cli import main
from mfgait.errors import ConfigError
from mfgait.gait.feedback import ExpectedAngles
from mfgait.gait.trial_log import TrialLog
from mfgait.sim import DEFAULT_GAINS, SimRunner, TrialConfig, get_world, load_world_toml
from mfgait.sim.expected_fit import fit_from_logs, fit_in_world, write_expected
from mfgait.sim.robot_description import load_robot
from mfgait.sim.world import PROXY_WORLD, WORLDS_DIR, latency_range, shipped_worlds

NEW = ("proxy_heavy", "proxy_lab", "proxy_latency", "proxy_slippery", "proxy_worn")
SHORT = TrialConfig(settle=0.2, walk_in_place=1.0, walk_forward=1.0)
PHYSICAL = ("sensor_latency", "actuation_latency", "servo_kp_scale", "servo_damping_scale", "servo_torque_scale",
            "servo_backlash", "trunk_mass_offset", "trunk_com_offset", "foot_friction", "friction_jitter",
            "contact_timeconst", "imu")


def test_every_shipped_world_loads_and_walks():
    names = shipped_worlds()
    assert names[:2] == ["sim", "proxy"] and set(NEW) <= set(names)
    for name in names:
        w = get_world(name)
        w.validate(name)
        assert w.name == name
        res = SimRunner(w).run(DEFAULT_GAINS, seed=1, trial=SHORT, log_joints=False)
        assert not res.log.fell and res.log.n == 200
    for name in NEW:
        w = get_world(name)
        # the gap is more than calibration offsets: physical and sensing fields differ from the proxy's
        assert [f for f in PHYSICAL if getattr(w, f) != getattr(PROXY_WORLD, f)], name
        assert w.expected is not None and w.expected_robot == "igus_hop"
    assert get_world("proxy") is PROXY_WORLD  # the default proxy stays what it was


def test_shipped_expected_angles_are_the_refit_of_their_world():
    """The [expected] tables were written by `mfgait sim fit-expected --world W --out W.toml` (5 trials, seeds
    1000..1004): refitting reproduces them to the 5 decimals written."""
    w = get_world("proxy_lab")
    fit = fit_in_world(w, trials=5, seed=1000)
    for k, v in fit.expected.to_dict().items():
        assert w.expected[k] == pytest.approx(round(v, 5), abs=2e-5), k


@pytest.mark.slow
@pytest.mark.parametrize("name", [n for n in NEW if n != "proxy_lab"])
def test_shipped_expected_angles_are_the_refit_of_their_world_all(name):
    w = get_world(name)
    fit = fit_in_world(w, trials=5, seed=1000)
    for k, v in fit.expected.to_dict().items():
        assert w.expected[k] == pytest.approx(round(v, 5), abs=2e-5), (name, k)


def test_world_expected_angles_reach_the_gait_and_the_robot_check():
    w = get_world("sim", {"expected": {"pitch_offset": 0.1, "robot": "igus_hop"}})
    r = SimRunner(w)
    robot = load_robot("igus_hop").expected
    assert r.expected == replace(robot, pitch_offset=0.1)  # key by key over the robot's
    log = r.run({}, seed=0, trial=SHORT, log_joints=False).log
    assert np.allclose(log.exp_pitch - robot.pitch(log.phase), 0.1 - robot.pitch_offset)
    assert get_world(w, {"expected": {}}).expected is None  # {} = the robot's again
    lab = get_world("proxy_lab")
    child = get_world("proxy_lab", {"expected": {"pitch_offset": 0.2}})  # layered over the world's own
    assert child.expected == {**lab.expected, "pitch_offset": 0.2} and child.expected_robot == "igus_hop"
    with pytest.raises(ConfigError, match="fitted for robot 'igus_hop'.*runs robot 'kid_op'"):
        SimRunner(get_world("proxy_lab"), robot="kid_op")


def _synthetic_log(ex: ExpectedAngles, n: int, rng, noise: float, fell: bool = False) -> TrialLog:
    t = np.arange(n) * 0.01
    mu = (np.pi * 3.4 * t) % (2 * np.pi)
    p = ex.pitch(mu) + rng.normal(0, noise, n)
    r = ex.roll(mu) + rng.normal(0, noise, n)
    return TrialLog(t=t, phase=mu, fused_pitch=p, fused_roll=r, exp_pitch=0 * t, exp_roll=0 * t, fell=fell,
                    fall_time=float(t[-1]) if fell else None)


def test_fit_from_logs_recovers_known_sinusoids():
    rng = np.random.default_rng(0)
    truth = ExpectedAngles(0.031, 0.012, 0.7, -0.004, 0.05, -0.9)
    logs = [_synthetic_log(truth, 1300, rng, 0.002) for _ in range(3)]
    logs.append(_synthetic_log(ExpectedAngles(1.0), 500, rng, 0.0, fell=True))  # a fallen log is skipped
    fit = fit_from_logs(logs)
    assert fit.logs == 3 and fit.skipped_falls == 1 and fit.samples == 3 * 1200
    for k, v in truth.to_dict().items():
        assert getattr(fit.expected, k) == pytest.approx(v, abs=2e-3 if "phase" in k else 2e-4), k
    assert fit.residual_pitch == pytest.approx(0.002, rel=0.05)
    with pytest.raises(ConfigError, match="every log fell"):
        fit_from_logs(logs[-1:])
    with pytest.raises(ConfigError, match="no gait phase"):
        fit_from_logs([replace(logs[0], phase=np.zeros(1300))])


QUIET = {"imu_noise": 0.0, "imu_bias_std": 0.0, "init_joint_noise": 0.0, "init_tilt_noise": 0.0,
         "friction_jitter": 0.0}


def test_refit_recovers_a_known_imu_mounting_offset_and_a_latency():
    """Oracle: an IMU mounted 0.03 rad pitched forward adds 0.03 rad to every fused pitch sample, so the refit
    offset moves by 0.03 (roll unchanged); a sensor latency of 4 ticks delays the fused angles by 4 x
    (pi f dt) rad of gait phase, which is the shift of the fitted phases (mu - phase)."""
    trial = TrialConfig(settle=0.3, walk_in_place=3.0, walk_forward=3.0)
    base = fit_in_world(get_world("sim", QUIET), trials=1, trial=trial).expected
    mounted = fit_in_world(get_world("sim", {**QUIET, "imu_mount_pitch": 0.03}), trials=1, trial=trial).expected
    assert mounted.pitch_offset - base.pitch_offset == pytest.approx(0.03, abs=1e-3)
    assert mounted.roll_offset == pytest.approx(base.roll_offset, abs=1e-3)
    assert mounted.roll_mag == pytest.approx(base.roll_mag, rel=0.02)
    late = fit_in_world(get_world("sim", {**QUIET, "sensor_latency": 4}), trials=1, trial=trial).expected
    dmu = 4 * math.pi * 3.4 * 0.01  # igus_hop: 3.4 steps/s, 10 ms ticks
    assert late.roll_phase - base.roll_phase == pytest.approx(dmu, abs=0.03)
    assert late.roll_mag == pytest.approx(base.roll_mag, rel=0.05)


def test_refit_takes_a_calibration_offset_out_of_the_cost():
    """The operator's point: with a 0.1 rad IMU mounting error the reference gains' cost is dominated by it;
    after the refit the closed loop is that of the world without the error (the offset moves measured and
    expected pitch alike), so the cost equals the refitted unmounted world's."""
    trial = TrialConfig(settle=0.3, walk_in_place=3.0, walk_forward=3.0)

    def cost(w, refit):
        ex = None
        if refit:
            fit = fit_in_world(w, trials=2, trial=trial)
            w = get_world(w, {"expected": {**fit.expected.to_dict(), "robot": fit.robot}})
            ex = fit.expected
        r = SimRunner(w)
        assert ex is None or r.expected == ex
        return r.run(DEFAULT_GAINS, seed=5, trial=trial, log_joints=False).summary["cost_sagittal"]

    mounted = get_world("sim", {"imu_mount_pitch": -0.1})
    before, after, plain = cost(mounted, False), cost(mounted, True), cost(get_world("sim"), True)
    assert after == pytest.approx(plain, rel=1e-3)
    assert before > 3 * after


def test_fit_expected_cli_writes_a_world_and_updates_it_in_place(tmp_path, capsys):
    out = tmp_path / "mylab.toml"
    args = ["sim", "fit-expected", "--world", "proxy", "--trials", "1", "--settle", "0.2", "--walk-in-place", "1.5",
            "--walk-forward", "1.5"]
    assert main([*args, "--out", str(out), "--json"]) == 0
    got = json.loads(capsys.readouterr().out)
    w = load_world_toml(out)
    assert w.name == "proxy" and w.expected_robot == "igus_hop" and w.sensor_latency == 2
    assert w.expected == pytest.approx({k: round(v, 5) for k, v in got["expected"].items()})
    # an operator's own world file: the refit replaces only its [expected] table
    out.write_text('# my lab\nbase = "proxy"\nfoot_friction = 0.7   # measured\n\n[expected]\npitch_offset = 9.0\n\n'
                   "[push]\nforce = 3.0\n")
    assert main([*args, "--world-config", str(out), "--out", str(out)]) == 0
    assert "residual std" in capsys.readouterr().out
    text = out.read_text()
    assert "# my lab" in text and "# measured" in text and "pitch_offset = 9.0" not in text
    w2 = load_world_toml(out)
    assert w2.foot_friction == 0.7 and w2.push.force == 3.0 and w2.expected["pitch_offset"] != 9.0
    # fitted again from the recorded log of a feedback-free trial (the real-robot route)
    log = SimRunner(get_world("proxy")).run({}, seed=3, trial=SHORT).log
    log.save_csv(tmp_path / "walk.csv")
    assert main(["sim", "fit-expected", "--log", str(tmp_path / "walk.csv"), "--json"]) == 0
    got = json.loads(capsys.readouterr().out)
    assert got["expected"] == pytest.approx(fit_from_logs([log]).expected.to_dict(), abs=1e-9)
    assert got["robot"] is None
    assert main(["sim", "fit-expected", "--log", str(tmp_path / "walk.csv"), "--robot", "igus_hop", "--out",
                 str(tmp_path / "fromlog.toml")]) == 0
    w3 = load_world_toml(tmp_path / "fromlog.toml")
    assert w3.name == "sim" and w3.expected_robot == "igus_hop"  # a new file extends --world (default sim)


def test_config_selects_a_shipped_world_or_a_world_file(tmp_path):
    from mfgait.experiment.config import load_config, set_robot
    from mfgait.robot.mujoco_glue import make_trial_function
    from test_experiment_config import BASE, write

    cfg = load_config(write(tmp_path, BASE.replace('backend = "proxy"', 'backend = "proxy"\nworld = "proxy_lab"')))
    assert cfg.real.world == {"base": "proxy_lab"}
    with pytest.raises(ConfigError, match=r"--robot kid_op: \[real\] world: .*fitted for robot 'igus_hop'"):
        set_robot(cfg.sim, cfg.real, "kid_op", "--robot", force=True)  # learn/calibrate/evaluate --robot
    (tmp_path / "w.toml").write_text('base = "proxy_worn"\nfoot_friction = 0.6\n')
    cfg = load_config(write(tmp_path, BASE.replace('backend = "proxy"',
                                                   'backend = "proxy"\nworld = { base = "w.toml", world_seed = 7 }')))
    assert cfg.real.world["base"] == str((tmp_path / "w.toml").resolve())
    w = get_world("proxy", cfg.real.world)
    assert (w.name, w.foot_friction, w.world_seed, w.servo_kp_scale) == ("proxy_worn", 0.6, 7, 0.7)
    fn = make_trial_function("proxy", {"base": "proxy_latency"}, {"walk_in_place": 0.5, "walk_forward": 0.5},
                             "sagittal")
    assert fn(DEFAULT_GAINS, 1).cost > 0
    bad = write(tmp_path, BASE.replace('backend = "proxy"', 'backend = "proxy"\nworld = "proxy_mars"'))
    with pytest.raises(ConfigError, match=r"exp\.toml: \[real\] world: unknown world 'proxy_mars'"):
        load_config(bad)
    other = write(tmp_path, BASE.replace('backend = "proxy"', 'backend = "proxy"\nworld = "proxy_lab"').replace(
        "workers = 1", 'workers = 1\nrobot = "kid_op"'))
    with pytest.raises(ConfigError, match=r"\[real\] world: world 'proxy_lab': its expected angles were fitted for "
                                          r"robot 'igus_hop', but the world runs robot 'kid_op'"):
        load_config(other)


def test_latency_ranges_are_drawn_per_trial_from_their_own_stream():
    w = get_world("sim", {**QUIET, "sensor_latency": [0, 3], "actuation_latency": [1, 2]})
    assert (w.sensor_latency, w.actuation_latency) == ((0, 3), (1, 2))
    r = SimRunner(w)
    draws = [r.latencies(s) for s in range(40)]
    assert {d[0] for d in draws} == {0, 1, 2, 3} and {d[1] for d in draws} == {1, 2}
    assert r.latencies(7) == r.latencies(7)
    # the drawn latency is applied, and the other random draws do not move: a ranged trial equals the trial
    # of the same seed in the world with that latency fixed
    seed = next(s for s in range(40) if draws[s] != (0, 1))
    sl, al = draws[seed]
    a = r.run(DEFAULT_GAINS, seed, SHORT, log_joints=False)
    b = SimRunner(get_world("sim", {**QUIET, "sensor_latency": sl, "actuation_latency": al})).run(
        DEFAULT_GAINS, seed, SHORT, log_joints=False)
    assert a.log.meta["latency"] == {"sensor": sl, "actuation": al}
    assert np.array_equal(a.log.fused_pitch, b.log.fused_pitch) and np.array_equal(a.log.e, b.log.e)
    assert "latency" not in b.log.meta
    assert latency_range(3) == (3, 3) and latency_range([2, 5]) == (2, 5)


def test_servo_torque_scale_scales_the_force_limits():
    a, b = SimRunner("sim"), SimRunner("sim", world_overrides={"servo_torque_scale": 0.75})
    assert np.allclose(b.model.actuator_forcerange, 0.75 * a.model.actuator_forcerange)
    assert float(np.max(a.model.actuator_forcerange)) == pytest.approx(11.1)


@pytest.mark.parametrize("text, field, value", [
    ("sensor_latency = [4, 2]\n", "world.sensor_latency", "[4, 2]"),
    ("sensor_latency = 2.5\n", "world.sensor_latency", "2.5"),
    ("actuation_latency = [1, 2, 3]\n", "world.actuation_latency", "[1, 2, 3]"),
    ("sensor_latency = 30\n", "world.sensor_latency", "30"),
    ("servo_torque_scale = 0\n", "world.servo_torque_scale", "0"),
    ("foot_friction = true\n", "world.foot_friction", "True"),
    ("trunk_com_offset = 5\n", "world.trunk_com_offset", "5"),
    ("trunk_mass_offset = 'heavy'\n", "world.trunk_mass_offset", "'heavy'"),
    ("world_seed = -1\n", "world.world_seed", "-1"),
    ("[expected]\npitch_offsett = 0.1\n", "pitch_offsett", "known"),
    ("[expected]\npitch_offset = 'up'\n", "world.expected.pitch_offset", "'up'"),
    ("expected = 0.1\n", "world.expected", "0.1"),
    ("[expected]\nrobot = 3\n", "world.expected.robot", "3"),
    ('base = "mars"\n', "unknown world 'mars'", "proxy_lab"),
    ("base = 3\n", "base = 3", "world name"),
    ("[world]\nservo_kp_scale = -1\n", "world.servo_kp_scale", "-1"),
    ("world = 3\n", "[world] must be a table", "3"),
    ("sensor_latency = \n", "cannot read world config", ""),
])
def test_bad_world_input_names_file_field_and_value(tmp_path, text, field, value):
    p = tmp_path / "bad_world.toml"
    p.write_text(text)
    with pytest.raises(ConfigError) as ei:
        load_world_toml(p)
    msg = str(ei.value)
    assert str(p) in msg and field in msg and value in msg, msg


def test_world_base_chains_resolve_relative_and_refuse_cycles(tmp_path):
    (tmp_path / "a.toml").write_text('base = "b.toml"\nfoot_friction = 0.9\n')
    (tmp_path / "b.toml").write_text('base = "proxy_heavy"\nservo_kp_scale = 0.9\n')
    w = load_world_toml(tmp_path / "a.toml")
    assert (w.foot_friction, w.servo_kp_scale, w.trunk_mass_offset) == (0.9, 0.9, 0.6)
    (tmp_path / "b.toml").write_text('base = "a.toml"\n')
    with pytest.raises(ConfigError, match="extends itself"):
        load_world_toml(tmp_path / "a.toml")
    with pytest.raises(ConfigError, match="not found"):
        get_world("sim", {"base": str(tmp_path / "none.toml")})


def test_write_expected_refuses_an_inline_table_and_keeps_the_file(tmp_path):
    p = tmp_path / "w.toml"
    p.write_text('base = "proxy"\nexpected = { pitch_offset = 0.1 }\n')
    fit = fit_from_logs([_synthetic_log(ExpectedAngles(0.02), 400, np.random.default_rng(1), 0.001)])
    with pytest.raises(ConfigError, match="inline"):
        write_expected(p, fit)
    assert p.read_text() == 'base = "proxy"\nexpected = { pitch_offset = 0.1 }\n'
    assert sorted(x.name for x in tmp_path.iterdir()) == ["w.toml"]


def test_shipped_world_files_are_packaged():
    import tomllib

    pkg = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text())
    assert "worlds/*.toml" in pkg["tool"]["setuptools"]["package-data"]["mfgait.sim"]
    assert sorted(p.stem for p in WORLDS_DIR.glob("*.toml")) == sorted(NEW)
