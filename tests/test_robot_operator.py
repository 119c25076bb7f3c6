"""The operator console, driven through its standard input."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest

from mfgait.errors import AbortRequested, LogFormatError
from mfgait.gait.trial_log import TrialLog
from mfgait.robot.base import RealRequest
from mfgait.robot.operator import OperatorConsole


def integral_coster(path: Path, plane: str) -> tuple[float, dict]:
    """An independent reference: sum |e_P| dt of the log's plane, read with TrialLog."""
    log = TrialLog.load_csv(path)
    if log.e is None:
        raise LogFormatError(f"{path}: no e_P columns")
    col = 0 if plane == "sagittal" else 1
    dt = np.diff(log.t, prepend=log.t[0] - (log.t[1] - log.t[0]))
    return float(np.sum(np.abs(log.e[:, col]) * dt)), {"samples": log.n}


def request(**kw) -> RealRequest:
    base = dict(number=7, params={"FootAngleY.P": 0.25, "FootAngleY.D": 0.125},
                gains={"FootAngleY.P": 0.25, "FootAngleY.D": 0.125, "ArmAngleY.P": 1.0}, plane="sagittal", seed=1,
                predicted_real=(12.5, 1.25), predicted_sim=(20.0, 0.5), penalty=0.5, n_real_done=3, max_real=20)
    base.update(kw)
    return RealRequest(**base)


def console(text: str, j_max: float | None = 40.0) -> tuple[OperatorConsole, io.StringIO]:
    out = io.StringIO()
    return OperatorConsole(io.StringIO(text), out, log_coster=integral_coster,
                           j_max=(lambda: j_max) if j_max is not None else None), out


def write_log(path: Path, n: int = 200, amplitude: float = 0.1) -> tuple[Path, float]:
    t = 0.01 * np.arange(1, n + 1)
    e = np.zeros((n, 6))
    e[:, 0] = amplitude * np.sin(t * 3.0)
    zeros = np.zeros(n)
    TrialLog(t=t, fused_pitch=zeros, fused_roll=zeros, exp_pitch=zeros, exp_roll=zeros, e=e).save_csv(path)
    return path, float(np.sum(np.abs(e[:, 0])) * 0.01)


def test_good_run_shows_the_trial_and_stores_a_measured_cost():
    c, out = console("\n12.75\n\n")
    res = c.run(request())
    assert res.kind == "cost" and res.cost == 12.75 and not res.fell
    text = out.getvalue()
    for frag in ("real experiment #7", "FootAngleY.P = 0.25", "FootAngleY.D = 0.125", "ArmAngleY.P=1",
                 "predicted real cost: 12.5 +- 1.25", "simulated cost there: 20 +- 0.5", "so far: 3 of at most 20",
                 "Press Enter", "cost 12.75 + penalty 0.5 = 13.25"):
        assert frag in text, frag


def test_cost_keyword_and_clip_is_shown():
    def clipped(params, integral, fell):  # the thesis's clip (5.12) at J_max = 40, the learner's computation
        total = 40.0 if fell else integral + 0.5
        return min(total, 40.0), {"clipped": fell or total > 40.0, "j_max": 40.0, "penalty": 0.5}

    c, out = console("\ncost 50\ny\n", j_max=40.0)
    c.stored_value = clipped
    res = c.run(request())
    assert res.cost == 50.0
    assert "clipped to J_max = 40" in out.getvalue()


def test_garbage_reprompts_and_nothing_wrong_is_returned(tmp_path):
    lines = [
        "hello",  # not a trigger
        "",  # trigger
        "",  # empty result
        "cost",  # cost without number
        "cost abc",
        "nan",
        "inf",
        "-3",
        str(tmp_path / "missing.csv"),  # no such file
        str(tmp_path),  # a directory
        "what is this",
        "9.5",
        "maybe",  # not y/n
        "n",  # declined: give again
        "10.5",
        "y",
    ]
    c, out = console("\n".join(lines) + "\n")
    res = c.run(request())
    assert res.kind == "cost" and res.cost == 10.5
    text = out.getvalue()
    assert "not understood: 'hello'" in text
    assert "please give a result" in text
    assert "'cost' needs one number" in text
    assert "must be a finite number, got 'nan'" in text
    assert "must be a finite number, got 'inf'" in text
    assert "cannot be negative" in text
    assert "no such file exists" in text
    assert "is not a file" in text
    assert "please answer y or n" in text
    assert "not stored; give the result again" in text


def test_log_file_path_is_costed(tmp_path):
    path, expected = write_log(tmp_path / "run 1.csv")
    c, out = console(f"\n{path}\n\n")
    res = c.run(request())
    assert res.kind == "cost"
    assert res.cost == pytest.approx(expected, rel=1e-9)
    assert res.log_path == str(path.resolve())
    assert str(path.resolve()) in out.getvalue()


def test_bad_log_file_reprompts_with_the_reason(tmp_path):
    good, _ = write_log(tmp_path / "good.csv")
    lines = good.read_text().splitlines()
    bad = tmp_path / "truncated.csv"
    bad.write_text("\n".join(lines[:20]) + "\n0.5,0.1")  # cut off mid-row
    c, out = console(f"\n{bad}\nfall\n\n")
    res = c.run(request())
    assert res.kind == "fall" and res.fell and res.cost is None
    assert "cannot use this log" in out.getvalue()
    assert "Store a fall?" in out.getvalue()  # without the learner's stored_value: no claim about J_max


def test_fall_and_skip():
    c, _ = console("\nfall\ny\n")
    assert c.run(request()).kind == "fall"
    c, _ = console("skip\n")
    assert c.run(request()).kind == "skip"
    c, _ = console("\nskip\n")
    assert c.run(request()).kind == "skip"


@pytest.mark.parametrize("text", ["abort\n", "\nabort\n", "", "\n", "\n12\n"])
def test_abort_and_end_of_input_raise_abort(text):
    c, _ = console(text)
    with pytest.raises(AbortRequested):
        c.run(request())
