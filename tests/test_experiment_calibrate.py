"""mfgait calibrate (Sec. 5.2) with the analytic toy source."""

from __future__ import annotations

import io
import math

import numpy as np
import pytest

from mfgait.cli import main
from mfgait.experiment.calibrate import estimate, run_calibration, write_calibration
from mfgait.experiment.config import calibration_path_for, load_config
from mfgait.experiment.sim_eval import CALIBRATE_STREAM, trial_seed
from mfgait.experiment.study_setup import make_real_backend, make_sim_batch
from mfgait.experiment.toy import toy_runner

CONFIG = """
[experiment]
name = "cal"
seed = 4

[parameters]
"FootAngleY.P" = { bounds = [0.0, 4.0], default = 1.0 }
"FootAngleY.D" = { bounds = [0.0, 4.0], default = 0.5 }

[sim]
trials = 2
workers = 1
runner = "mfgait.experiment.toy:toy_runner"

[real]
backend = "proxy"

[sources]
sim = 1.0
real = 10.0

[cost]
psi_j = 25.0

[model]
kappa = 0.5

[calibrate]
sim_evals = 4
real_evals = 3
spread_evals = 6
"""


def test_estimates_follow_the_documented_formulas(tmp_path):
    path = tmp_path / "cal.toml"
    path.write_text(CONFIG)
    cfg = load_config(path)
    out = io.StringIO()
    sim, real = make_sim_batch(cfg), make_real_backend(cfg, tmp_path / "x.db")
    cal = run_calibration(cfg, sim, real, out)
    sim.close()
    assert len(cal.sim) == 4 and len(cal.real) == 3 and len(cal.spread) == 6
    assert cal.default == {"FootAngleY.P": 1.0, "FootAngleY.D": 0.5}
    # the penalty's s is the thesis's ratio 7.5 / 16.28 times the default cost (the mean real integral at the
    # default gains); psi_j is given absolutely in CONFIG and stays 25
    fn = toy_runner("sim", {}, {}, "sagittal")
    logistic = 1 / (1 + math.exp(-6.0 * (math.hypot(1.0, 0.5) - 0.75 * math.hypot(4.0, 4.0))))
    assert cal.s == pytest.approx(7.5 / 16.28 * cal.default_cost, rel=1e-12) and cal.psi_j == 25.0
    nu0 = cal.s * logistic
    assert cal.default_cost == pytest.approx(np.mean(cal.real) - nu0, rel=1e-12)
    # the default-gain sim values are N-trial means of the toy cost plus the (tiny) penalty
    seeds = [trial_seed(4, CALIBRATE_STREAM, 0, r) for r in range(2)]
    assert cal.sim[0] == pytest.approx(np.mean([fn(cal.default, s).cost for s in seeds]) + nu0, rel=1e-12)
    sim_, real_ = np.array(cal.sim), np.array(cal.real)
    m = cal.model
    assert m["mu_sim"] == pytest.approx(sim_.mean())
    assert m["mu_eps"] == pytest.approx(real_.mean() - sim_.mean())
    assert m["noise_sim"] == pytest.approx(max(sim_.std(ddof=1), 0.01 * sim_.mean()))
    assert m["noise_real"] == pytest.approx(max(np.std(real_ - sim_[:3], ddof=1), 0.01 * real_.mean()))
    spread_std = np.std(np.concatenate([cal.spread, sim_]), ddof=1)
    assert m["s_tot"] == pytest.approx(spread_std / 0.5)  # s_sim = kappa s_tot (5.13)
    assert estimate(cfg, cal) == m
    # the toy's proxy is cheaper than its sim at the default: mu_eps < 0
    assert m["mu_eps"] < 0
    text = out.getvalue()
    assert "sim  4/4" in text and "real 3/3" in text and "spread 6/6" in text
    # written next to the config and merged by load_config
    written = write_calibration(cfg, cal)
    assert written == calibration_path_for(path)
    merged = load_config(path)
    assert merged.calibration_path == written
    for key, value in m.items():
        assert getattr(merged.model, key) == pytest.approx(value, rel=1e-15)
    assert merged.cost.default_cost == pytest.approx(cal.default_cost, rel=1e-15)
    assert merged.cost.s == pytest.approx(cal.s, rel=1e-12) and merged.cost.psi_j == 25.0
    assert merged.cost.scaled_by == "default_cost"
    # without the calibration file the ratio applies to the thesis's default cost: its own s = 7.5
    plain = load_config(path, use_calibration=False)
    assert plain.cost.s == pytest.approx(7.5) and plain.cost.scaled_by == "thesis"


def test_calibrate_command(tmp_path, capsys):
    path = tmp_path / "cal.toml"
    path.write_text(CONFIG)
    assert main(["calibrate", str(path)]) == 0
    captured = capsys.readouterr().out
    assert "estimates: mu_sim = " in captured and "wrote" in captured
    assert calibration_path_for(path).is_file()
    bad = tmp_path / "bad.toml"
    bad.write_text(CONFIG.replace("trials = 2", "trials = -2"))
    assert main(["calibrate", str(bad)]) == 2
    assert "[sim] trials = -2" in capsys.readouterr().err


def test_calibrate_with_the_sim_as_real_source(tmp_path):
    """[real] backend = "sim": the "real" evaluations are N-trial sim evaluations on their own seeds."""
    path = tmp_path / "cal.toml"
    path.write_text(CONFIG.replace('backend = "proxy"', 'backend = "sim"'))
    cfg = load_config(path)
    sim, real = make_sim_batch(cfg), make_real_backend(cfg, tmp_path / "x.db")
    try:
        cal = run_calibration(cfg, sim, real, io.StringIO())
    finally:
        sim.close()
        real.close()
    assert len(cal.real) == 3
    fn = toy_runner("sim", {}, {}, "sagittal")
    nu0 = cal.s / (1 + math.exp(-6.0 * (math.hypot(1.0, 0.5) - 0.75 * math.hypot(4.0, 4.0))))
    raw = []
    for k in range(3):
        seeds = [trial_seed(4, CALIBRATE_STREAM, 1000 + k, r) for r in range(2)]
        raw.append(np.mean([fn(cal.default, s).cost for s in seeds]))
    assert cal.default_cost == pytest.approx(np.mean(raw), rel=1e-12)  # measured before the penalty
    assert cal.s == pytest.approx(7.5 / 16.28 * np.mean(raw), rel=1e-12)
    for k, v in enumerate(cal.real):
        seeds = [trial_seed(4, CALIBRATE_STREAM, 1000 + k, r) for r in range(2)]
        assert v == pytest.approx(np.mean([fn(cal.default, s).cost for s in seeds]) + nu0, rel=1e-12)
    assert cal.real != cal.sim[:3]  # other seeds than the sim evaluations
    assert cal.model["mu_eps"] == pytest.approx(np.mean(cal.real) - np.mean(cal.sim))
