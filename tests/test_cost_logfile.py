"""The real-robot log format (docs/real-log-format.md): variants and validation errors."""

import math

import numpy as np
import pytest

from mfgait.cost import log_file_integral, log_integral, read_log
from mfgait.errors import LogFormatError
from mfgait.gait.feedback import ExpectedAngles
from mfgait.gait.fused import quat_from_fused
from mfgait.gait.trial_log import TrialLog


def signals(n=400, dt=0.005):
    t = 1.0 + dt * np.arange(n)
    phase = np.angle(np.exp(1j * np.pi * 2.4 * t))
    pitch = 0.05 * np.sin(3.0 * t) + 0.02 * np.sin(2 * phase)
    roll = 0.04 * np.sin(phase - 0.3) + 0.03 * np.cos(1.1 * t)
    return t, phase, pitch, roll


def write(path, header, names, rows):
    lines = [f"# {k}: {v}" for k, v in header.items()] + [",".join(names)]
    lines += [",".join(repr(float(x)) for x in r) for r in rows]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_trial_log_csv_is_a_valid_real_log(tmp_path):
    t, phase, pitch, roll = signals()
    log = TrialLog(t=t, phase=phase, fused_pitch=pitch, fused_roll=roll, exp_pitch=0 * t, exp_roll=0.01 + 0 * t,
                   e=np.ones((t.size, 6)), fell=True, fall_time=2.5, forward_start=1.5, meta={"seed": 4})
    back = read_log(log.save_csv(tmp_path / "a.csv"))
    for k in ("t", "phase", "fused_pitch", "fused_roll", "exp_pitch", "exp_roll", "e"):
        assert np.array_equal(getattr(back, k), getattr(log, k)), k
    assert back.fell and back.fall_time == 2.5 and back.forward_start == 1.5 and back.meta["seed"] == 4
    assert log_file_integral(tmp_path / "a.csv", "lateral") == pytest.approx(log_integral(log, "lateral"))
    assert read_log(log.save_npz(tmp_path / "a.npz")).fell


def test_quaternion_and_header_sinusoid_variant(tmp_path):
    t, phase, pitch, roll = signals()
    ex = ExpectedAngles(0.01, 0.02, 0.3, -0.005, 0.04, -0.2)
    q = np.array([quat_from_fused(p, r, yaw=0.7 * k / t.size, hemi=1)
                  for k, (p, r) in enumerate(zip(pitch, roll, strict=True))])
    q[::2] *= -1  # sign of a quaternion does not matter
    header = {f"expected_{k}": v for k, v in ex.to_dict().items()}
    header["time_unit"] = "ms"
    header["robot"] = "igus-1"
    rows = np.column_stack([t * 1000, phase, q])
    p = write(tmp_path / "q.csv", header, ["time", "phase", "qw", "qx", "qy", "qz"], rows)
    log = read_log(p)
    assert log.t == pytest.approx(t, abs=1e-12)
    assert log.fused_pitch == pytest.approx(pitch, abs=1e-12)
    assert log.fused_roll == pytest.approx(roll, abs=1e-12)
    assert log.exp_pitch == pytest.approx(ex.pitch(phase), abs=1e-15)
    assert log.exp_roll == pytest.approx(ex.roll(phase), abs=1e-15)
    assert log.meta["header"]["robot"] == "igus-1" and log.meta["measured_from"] == "quaternion"
    # the same trial with fused + expected columns at another rate costs (nearly) the same
    rows2 = np.column_stack([t, pitch, roll, ex.pitch(phase), ex.roll(phase)])[::2]
    p2 = write(tmp_path / "f.csv", {}, ["t", "fused_pitch", "fused_roll", "exp_pitch", "exp_roll"], rows2)
    for plane in ("sagittal", "lateral"):
        assert log_file_integral(p2, plane) == pytest.approx(log_file_integral(p, plane), rel=0.02)


GOOD = "t,fused_pitch,fused_roll,exp_pitch,exp_roll\n0.00,0.01,0.02,0,0\n0.01,0.02,0.03,0,0\n0.02,0.03,0.01,0,0\n"


@pytest.mark.parametrize(
    "text,message",
    [
        ("", "empty file"),
        ("# fell: false\n", "empty file"),
        ("t,fused_pitch,fused_roll,exp_pitch,exp_roll\n", "no data rows"),
        (GOOD.replace("exp_roll", "exp_yaw"), "missing column 'exp_roll'"),
        (GOOD.replace("t,", "clock,", 1), "missing column 't' \\(or 'time'\\)"),
        (GOOD.replace(",exp_pitch,exp_roll", ",a,b"), "missing column 'exp_pitch'"),
        (GOOD.replace("fused_pitch,fused_roll", "a,b"), "missing column 'fused_pitch'"),
        (GOOD.replace("0.02,0.03,0.01", "0.005,0.03,0.01"), "line 4, column 't': time 0.005 does not increase"),
        (GOOD.replace("0.01,0.02,0.03", "0.00,0.02,0.03"), "line 3, column 't'.*strictly increasing"),
        (GOOD[:-5], "truncated file"),
        (GOOD.replace("0.01,0.02,0.03,0,0", "0.01,nan,0.03,0,0"), "line 3, column 'fused_pitch': value 'nan' is NaN"),
        (GOOD.replace("0.01,0.02,0.03,0,0", "0.01,0.02,,0,0"), "line 3, column 'fused_roll': '' is not a number"),
        (GOOD.replace("0.01,0.02,0.03,0,0", "0.01,0.02,0.03,0"), "line 3: has 4 fields, expected 5"),
        (GOOD.replace("0.01,0.02,0.03", "0.01,2.0,0.03"), "line 3, column 'fused_pitch': 2.0 rad is outside"),
        ("# time_unit: minutes\n" + GOOD, "time_unit must be one of"),
        ("t,fused_pitch,fused_roll,exp_pitch,exp_roll\n0,0,0,0,0\n", "at least 2 samples"),
        ("t,qw,qx,qy,qz,exp_pitch,exp_roll\n0,1,0,0,0,0,0\n0.01,2,0,0,0,0,0\n", "line 3: quaternion .* has norm 2"),
        ("t,qw,qx,qy,exp_pitch,exp_roll\n0,1,0,0,0,0\n0.01,1,0,0,0,0\n", "missing column 'qz'"),
        ("# expected_pitch_mag: 0.1\nt,fused_pitch,fused_roll\n0,0,0\n0.01,0,0\n", "missing column 'phase'"),
        ("# expected_pitch_amp: 0.1\nt,phase,fused_pitch,fused_roll\n0,0,0,0\n0.01,0,0,0\n",
         "unknown header key 'expected_pitch_amp'"),
        ("# expected_pitch_mag: big\nt,phase,fused_pitch,fused_roll\n0,0,0,0\n0.01,0,0,0\n",
         "'expected_pitch_mag' must be a finite number"),
        ("# fell: maybe\n" + GOOD, "header 'fell' must be true or false"),
    ],
)
def test_validation_errors(tmp_path, text, message):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(LogFormatError, match=message) as ei:
        read_log(p)
    assert str(p) in str(ei.value)


def test_good_minimal_log_and_missing_file(tmp_path):
    p = tmp_path / "good.csv"
    p.write_text(GOOD)
    log = read_log(p)
    assert log.n == 3 and log.phase is None and not log.fell
    assert math.isfinite(log_file_integral(p, "sagittal"))
    with pytest.raises(LogFormatError, match="cannot read"):
        read_log(tmp_path / "nope.csv")
