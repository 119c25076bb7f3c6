"""TrialLog validation and CSV / npz round trips."""

import numpy as np
import pytest

from mfgait.errors import LogFormatError
from mfgait.gait.trial_log import TrialLog, read_csv_table


def make_log(n=50, full=True):
    rng = np.random.default_rng(0)
    t = 0.01 * np.arange(1, n + 1)
    kw = dict(
        t=t,
        phase=np.angle(np.exp(1j * 7.5 * t)),
        fused_pitch=rng.normal(size=n) * 0.02,
        fused_roll=rng.normal(size=n) * 0.02,
        exp_pitch=np.full(n, 0.01),
        exp_roll=0.03 * np.sin(t),
        forward_start=0.2,
        fell=True,
        fall_time=0.45,
        meta={"world": "proxy", "seed": 3, "gains": {"FootAngleY.P": 0.3}},
    )
    if full:
        kw.update(e=rng.normal(size=(n, 6)), q_cmd=rng.normal(size=(n, 20)), q_meas=rng.normal(size=(n, 20)),
                  trunk_pos=rng.normal(size=(n, 3)))
    return TrialLog(**kw)


def assert_same(a: TrialLog, b: TrialLog):
    for k, v in a.columns().items():
        assert np.array_equal(v, b.columns()[k]), k
    assert a.columns().keys() == b.columns().keys()
    assert a.header() == b.header()


@pytest.mark.parametrize("full", [True, False])
def test_csv_and_npz_round_trip(tmp_path, full):
    log = make_log(full=full)
    assert_same(log, TrialLog.load_csv(log.save_csv(tmp_path / "a.csv")))
    assert_same(log, TrialLog.load_npz(log.save_npz(tmp_path / "a.npz")))
    assert log.dev_pitch == pytest.approx(log.fused_pitch - 0.01)
    assert log.n == 50 and log.duration == pytest.approx(0.49)


def test_validation():
    with pytest.raises(LogFormatError, match="strictly increasing"):
        TrialLog(t=[0.0, 0.1, 0.1], fused_pitch=[0, 0, 0], fused_roll=[0, 0, 0], exp_pitch=[0, 0, 0],
                 exp_roll=[0, 0, 0])
    with pytest.raises(LogFormatError, match="fused_roll has 2 samples"):
        TrialLog(t=[0.0, 0.1, 0.2], fused_pitch=[0, 0, 0], fused_roll=[0, 0], exp_pitch=[0, 0, 0],
                 exp_roll=[0, 0, 0])
    with pytest.raises(LogFormatError, match=r"fused_pitch\[1\] is not finite"):
        TrialLog(t=[0.0, 0.1], fused_pitch=[0, np.nan], fused_roll=[0, 0], exp_pitch=[0, 0], exp_roll=[0, 0])
    with pytest.raises(LogFormatError, match="shape"):
        TrialLog(t=[0.0, 0.1], fused_pitch=[0, 0], fused_roll=[0, 0], exp_pitch=[0, 0], exp_roll=[0, 0],
                 e=np.zeros((2, 5)))
    with pytest.raises(TypeError):
        TrialLog([0.0], [0.0], [0.0], [0.0], [0.0])  # keyword-only


def test_csv_reader_errors(tmp_path):
    p = tmp_path / "x.csv"
    good = "# a: 1\nt,fused_pitch\n0.0,0.1\n0.01,0.2\n"
    p.write_text(good)
    tab = read_csv_table(p)
    assert tab.header == {"a": 1} and tab.names == ["t", "fused_pitch"]
    assert tab.columns["fused_pitch"].tolist() == [0.1, 0.2] and tab.line_of(1) == 4
    cases = {
        "": "empty file",
        "# only: comments\n": "no column header",
        "t,x\n": "no data rows",
        "t,x\n0,1\n0.1\n0.2,3\n": "line 3: has 1 fields, expected 2",
        "t,x\n0,1\n0.1,2\n0.2,": "truncated file",
        "t,x\n0,1\n0.1,2\n0.2": "truncated file: last line 4 has 1 of 2 fields",
        "t,x\n0,1\n0.1,abc\n": "line 3, column 'x': 'abc' is not a number",
        "t,x\n0,1\n0.1,nan\n": "line 3, column 'x': value 'nan' is NaN",
        "t,t\n0,1\n": "duplicate column 't'",
    }
    for text, msg in cases.items():
        p.write_text(text)
        with pytest.raises(LogFormatError, match=msg) as ei:
            read_csv_table(p)
        assert str(p) in str(ei.value)
    with pytest.raises(LogFormatError, match="cannot read"):
        read_csv_table(tmp_path / "missing.csv")
    p.write_text("t,fused_pitch,fused_roll,exp_pitch\n0,0,0,0\n")
    with pytest.raises(LogFormatError, match="missing column 'exp_roll'"):
        TrialLog.load_csv(p)
