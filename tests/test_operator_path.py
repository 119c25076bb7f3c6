"""The operator's path through the public commands: `mfgait learn` with the operator console (scripted console
input) or the command backend (a fake robot script), then `mfgait evaluate` and `mfgait report`."""

from __future__ import annotations

import math
import subprocess
import time

import pytest

from mfgait.study import Study
from operator_path import learn_process, run_cli, write_config


def nu(p, d, s=7.5, gamma=6.0, lam=0.75, theta_max=(4.0, 4.0)):
    """Eq. (5.6), written out."""
    return s / (1.0 + math.exp(-gamma * (math.hypot(p, d) - lam * math.hypot(*theta_max))))


@pytest.mark.parametrize("falls", ["constraint", "clip"])
def test_the_confirmed_value_is_the_stored_value(tmp_path, capsys, falls):
    cfg = write_config(tmp_path / "toy.toml", cost={"falls": falls}, stop={"max_iter": 1, "max_real": 1})
    db = tmp_path / "s.db"
    code, out, _ = run_cli(["learn", cfg, "--study", db, "--method", "random"], "\n60\n\n", capsys)
    assert code == 0, out
    with Study.load(db) as s:
        t = s.trials[0]
    total = 60.0 + nu(*t.params.values())
    prompt = next(line for line in out.splitlines() if "Store cost" in line)
    if falls == "clip":  # J_max (5.11) = 30 - 10 + 25
        assert t.value == pytest.approx(45.0) and t.user_attrs["clipped"] is True
        assert f"= {total:.4g}, clipped to J_max = 45?" in prompt
    else:  # a walked trial's cost is not clipped with the fall constraint: shown as stored
        assert t.value == pytest.approx(total, rel=1e-12) and t.user_attrs["clipped"] is False
        assert "clipped to" not in prompt and f"= {t.value:.4g} (above J_max = 45; not clipped" in prompt


def test_end_of_input_aborts_when_no_dashboard_serves_the_study(tmp_path):
    cfg = write_config(tmp_path / "toy.toml", stop={"max_iter": 1, "max_real": 1})
    db, log = tmp_path / "s.db", tmp_path / "out.txt"
    p = learn_process(cfg, db, "--method", "random", out=log)
    try:
        code = p.wait(timeout=120)
    except subprocess.TimeoutExpired:
        p.kill()
        pytest.fail("learn waited for a dashboard that does not exist: " + log.read_text())
    text = log.read_text()
    assert code == 1, text
    assert "no dashboard serves this study: abort" in text and "aborted by the operator" in text
    with Study.load(db) as s:
        assert [t.state for t in s.trials] == ["abandoned"]  # an abort (docs: the trial is abandoned)


def test_end_of_input_waits_for_the_dashboard_that_serves_the_study(tmp_path):
    from mfgait.study.presence import serving

    cfg = write_config(tmp_path / "toy.toml", stop={"max_iter": 1, "max_real": 1})
    db, log = tmp_path / "s.db", tmp_path / "out.txt"

    def phase(s):
        return ((s.trials[0].user_attrs.get("operator") or {}).get("phase")) if s.trials else None

    def wait_for(want, p):
        t0 = time.monotonic()
        while time.monotonic() - t0 < 120:
            assert p.poll() is None, log.read_text()
            if db.exists():
                with Study.load(db) as s:
                    if phase(s) == want:
                        return
            time.sleep(0.1)
        pytest.fail(f"no phase {want}: " + log.read_text())

    with serving(db):  # this test process is the dashboard: it answers through the study, as the page does
        p = learn_process(cfg, db, "--method", "random", out=log)
        try:
            wait_for("proposed", p)
            with Study.load(db) as s:
                s.operator_answer(0, {"action": "approve"})
            wait_for("triggered", p)
            with Study.load(db) as s:
                s.operator_answer(0, {"action": "cost", "cost": 3.0})
            assert p.wait(timeout=120) == 0, log.read_text()
        finally:
            if p.poll() is None:
                p.kill()
    assert "waiting for an answer from the dashboard" in log.read_text()
    with Study.load(db) as s:
        assert s.trials[0].state == "complete" and s.trials[0].user_attrs["integral"] == 3.0
    assert not list(tmp_path.glob("s.db-dashboard.*"))  # the presence file went with the dashboard
