"""``[protocol]``: disturbances drawn per trial in both worlds, seeded and stored with the trial; a killed and
resumed study draws the same ones; the real backends get them (proxy runs them, the operator is told, the
command gets them in its JSON); bad sections are refused with the file and the key."""

from __future__ import annotations

import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from mfgait.errors import ConfigError
from mfgait.experiment.config import load_config
from mfgait.experiment.sim_eval import REAL_STREAM, SIM_STREAM, trial_seed
from mfgait.robot.base import RealRequest
from mfgait.sim.disturbance_classes import draw_disturbance, draw_protocol
from mfgait.study import Study, TrialState

ROOT = Path(__file__).resolve().parents[1]

CONFIG = """
[experiment]
name = "robust"
seed = 3

[parameters]
"FootAngleY.P" = [0.0, 4.0]
"FootAngleY.D" = [0.0, 4.0]

[sim]
trials = 2
workers = 1
runner = "mfgait.experiment.toy:toy_runner"
world = { delay = DELAY }

[real]
backend = "proxy"
world = { delay = DELAY }

[sources]
sim = 1.0
real = 1.5   # cheap real trials: the test wants both sources

[model]
mu_sim = 30.0
mu_eps = -10.0

[safety]
p_fall_real = 1.0   # real trials anywhere: the test wants both sources

[stop]
eps_kld = "none"
max_iter = 8
max_real = 3
PROTOCOL
"""

PROTOCOL = """
[protocol]
disturbances = ["none", "strip_5mm", "push_10N"]
weights = [1, 2, 1]
"""


def write_cfg(tmp_path: Path, protocol: str = PROTOCOL, delay: float = 0.0, name: str = "robust.toml") -> Path:
    p = tmp_path / name
    p.write_text(CONFIG.replace("PROTOCOL", protocol).replace("DELAY", repr(delay)))
    return p


def learn(cfg: Path, db: Path) -> None:
    from mfgait.cli import main

    assert main(["learn", str(cfg), "--study", str(db), "--no-calibration"]) == 0


def stored_draws(db: Path) -> dict[int, list]:
    """Per complete trial: the disturbances of its simulated runs, or the real trial's."""
    out = {}
    with Study.load(db) as s:
        for t in s.trials:
            if t.state != TrialState.COMPLETE:
                continue
            a = t.user_attrs
            if t.source == "sim":
                out[t.number] = [r["extra"].get("disturbance") for r in a["runs"]]
            else:
                out[t.number] = [a["detail"].get("disturbance"), a["detail"]["trial"]["extra"].get("disturbance")]
    return out


def test_parse_protocol_and_errors(tmp_path):
    cfg = load_config(write_cfg(tmp_path), use_calibration=False)
    assert cfg.protocol.disturbances == ["none", "strip_5mm", "push_10N"] and cfg.protocol.weights == [1, 2, 1]
    assert cfg.to_dict()["protocol"] == {"disturbances": ["none", "strip_5mm", "push_10N"], "weights": [1.0, 2.0, 1.0]}
    flat = load_config(write_cfg(tmp_path, protocol="", name="flat.toml"), use_calibration=False)
    assert not flat.protocol.active and flat.protocol.draw(5) is None
    for text, msg in (
        ('[protocol]\ndisturbances = ["strip_4mm"]', "unknown disturbance class 'strip_4mm'"),
        ('[protocol]\ndisturbances = ["long_25s"]', "changes the trial length"),
        ('[protocol]\ndisturbances = ["none", "push_5N"]\nweights = [1]', "expected 2 numbers"),
        ('[protocol]\ndisturbances = ["none", "push_5N"]\nweights = [0, 0]', "not all 0"),
        ('[protocol]\ndisturbances = "push_5N"', "expected a list of class names"),
        ('[protocol]\ndisturbance = ["push_5N"]', r"\[protocol\] disturbance = .*unknown key"),
        ('[protocol]\ndisturbances = ["push_5N", "push_5N"]', "named twice"),
    ):
        path = write_cfg(tmp_path, protocol=text, name="bad.toml")
        with pytest.raises(ConfigError, match=msg) as exc:
            load_config(path, use_calibration=False)
        assert str(path) in str(exc.value) and "[protocol]" in str(exc.value)


def test_draw_protocol_follows_the_weights():
    names, w = ["none", "strip_5mm", "push_10N"], [1.0, 2.0, 1.0]
    draws = [draw_protocol(names, w, s) for s in range(4000)]
    assert draws[17] == draw_protocol(names, w, 17)  # seeded
    freq = np.array([sum(d.name == n for d in draws) for n in names]) / len(draws)
    # binomial std at n = 4000 is <= 0.008: 4 sigma
    assert np.allclose(freq, np.array(w) / 4.0, atol=0.032)
    assert all(d == draw_disturbance(d.name, s) for s, d in enumerate(draws[:50]))
    assert all(draw_protocol(names, [0.0, 1.0, 0.0], s).name == "strip_5mm" for s in range(50))


def test_learn_draws_store_and_replay(tmp_path):
    cfg_path = write_cfg(tmp_path)
    cfg = load_config(cfg_path, use_calibration=False)
    db = tmp_path / "a.db"
    learn(cfg_path, db)
    draws = stored_draws(db)
    with Study.load(db) as s:
        trials = {t.number: t for t in s.trials}
    assert any(t.source == "real" for t in trials.values()) and any(t.source == "sim" for t in trials.values())
    for number, ds in draws.items():
        if trials[number].source == "sim":
            want = [cfg.protocol.draw(trial_seed(cfg.seed, SIM_STREAM, number, k)) for k in range(cfg.sim.trials)]
            assert ds == want
        else:
            want = cfg.protocol.draw(trial_seed(cfg.seed, REAL_STREAM, number))
            assert ds == [want, want]
    names = {d["name"] for ds in draws.values() for d in ds}
    assert len(names) >= 2
    # the cost is the disturbed one: a strip run costs more than the flat toy bowl (offset 20 + 2 per mm)
    with Study.load(db) as s:
        for t in s.trials:
            if t.source == "sim" and t.state == TrialState.COMPLETE:
                for r in t.user_attrs["runs"]:
                    if r["extra"]["disturbance"]["name"] == "strip_5mm" and not r["fell"]:
                        assert r["cost"] >= 10.0 - 1.0  # offset 20 + bowl >= 0 + 10 - noise, x 0.5 only on a fall
    # the cost model takes each trial's class as an input (bo.covariate_offsets): the proposals record the
    # fitted offsets, one per protocol class, and the strip's is above the undisturbed one's
    with Study.load(db) as s:
        assert s.options["disturbance_class"]["classes"] == cfg.protocol.disturbances
        offs = [t.info["covariate_offsets"] for t in s.trials if "covariate_offsets" in t.info]
    assert offs and all(len(o["sim"]) == len(cfg.protocol.disturbances) for o in offs)
    last = dict(zip(cfg.protocol.disturbances, offs[-1]["sim"], strict=True))
    assert last["strip_5mm"] > last["none"], last
    # the same config again: the same study, trial by trial
    db2 = tmp_path / "b.db"
    learn(cfg_path, db2)
    assert stored_draws(db2) == draws
    with Study.load(db) as a, Study.load(db2) as b:
        assert [(t.params, t.value) for t in a.trials] == [(t.params, t.value) for t in b.trials]


def test_flat_protocol_stores_nothing_new(tmp_path):
    """Without [protocol] a study's trials are what they were: no disturbance anywhere in the stored trials."""
    cfg_path = write_cfg(tmp_path, protocol="", name="flat.toml")
    db = tmp_path / "flat.db"
    learn(cfg_path, db)
    with Study.load(db) as s:
        text = json.dumps([t.user_attrs for t in s.trials])
    assert "disturbance" not in text


def test_killed_and_resumed_study_draws_the_same(tmp_path):
    cfg_path = write_cfg(tmp_path, delay=0.4)
    full = tmp_path / "full.db"
    learn(cfg_path, full)
    want = stored_draws(full)
    db = tmp_path / "killed.db"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "mfgait.cli", "learn", str(cfg_path), "--study", str(db),
                             "--no-calibration"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    try:
        t0 = time.time()
        while time.time() - t0 < 120:
            if db.exists():
                try:
                    with Study.load(db) as s:
                        if sum(t.state == TrialState.COMPLETE for t in s.trials) >= 3:
                            break
                except Exception:  # the file is being created
                    pass
            time.sleep(0.05)
        else:
            raise AssertionError("the study did not reach 3 complete trials")
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    partial = stored_draws(db)
    assert 3 <= len(partial) < len(want)
    learn(cfg_path, db)
    assert stored_draws(db) == want


def test_proxy_backend_runs_the_disturbance_and_a_fall_is_a_fall():
    """(1.5, 0.7) walks the flat proxy trial of seed 31000 but falls on the 5 mm strip drawn for it (the
    suite's draw, docs/RESULTS.md (H): this gain set trips on the strip)."""
    from mfgait.robot.proxy import ProxyBackend

    be = ProxyBackend(None, {}, {"walk_in_place": 3.0, "walk_forward": 10.0}, "sagittal")
    gains = {"FootAngleY.P": 1.5, "FootAngleY.D": 0.7, "ArmAngleY.P": 1.0, "ArmAngleY.D": 0.5}
    req = RealRequest(number=0, params={}, gains=gains, plane="sagittal", seed=31000)
    assert be.run(req).kind == "cost"
    strip = draw_disturbance("strip_5mm", 31000).to_dict()
    strip["world"]["obstacles"][0]["x"] = 0.6  # reached in the 10 s forward walk
    res = be.run(RealRequest(number=1, params={}, gains=gains, plane="sagittal", seed=31000, disturbance=strip))
    assert res.kind == "fall"
    assert res.detail["trial"]["extra"]["disturbance"] == strip


def test_operator_and_command_are_told(tmp_path):
    from mfgait.robot.command import CommandBackend
    from mfgait.robot.operator import OperatorConsole

    d = draw_disturbance("push_10N", 4).to_dict()
    req = RealRequest(number=2, params={"FootAngleY.P": 0.5}, gains={"FootAngleY.P": 0.5}, plane="sagittal",
                      seed=4, disturbance=d)
    out = io.StringIO()
    con = OperatorConsole(io.StringIO("skip\n"), out)
    assert con.run(req).kind == "skip"
    assert f"DISTURBANCE (push_10N): {d['instruction']}" in out.getvalue()
    cmd = CommandBackend([sys.executable, "-c", "import sys; sys.exit(10)"], tmp_path)
    assert cmd.run(req).kind == "fall"
    doc = json.loads((tmp_path / "trial-0002.json").read_text())
    assert doc["disturbance"] == d


def test_evaluate_standard_trials_follow_the_protocol(tmp_path):
    """A study with [protocol] is evaluated under it: every standard trial draws from its seed, the same for
    both gain sets; without [protocol] nothing is drawn."""
    from mfgait.report.eval_run import EvalSetup, Job, plan_jobs, protocol_disturbance

    prot = {"disturbances": ["none", "strip_5mm", "push_10N"], "weights": [1.0, 2.0, 1.0]}
    setup = EvalSetup(["FootAngleY.P"], {"FootAngleY.P": 1.0}, {"FootAngleY.P": 0.5}, {}, trials=6, traces=0,
                      obstacle_trials=0, trial_protocol=prot)
    std = [j for j in plan_jobs(setup) if j.test == "standard"]
    for j in std:
        d = protocol_disturbance(setup, j)
        assert d["draw"] == draw_protocol(prot["disturbances"], prot["weights"], j.seed).to_dict()
    assert protocol_disturbance(setup, Job("default", "long", 0, 5)) is None
    flat = EvalSetup(["FootAngleY.P"], {"FootAngleY.P": 1.0}, {"FootAngleY.P": 0.5}, {})
    assert all(protocol_disturbance(flat, j) is None for j in plan_jobs(flat))
    from mfgait.report.eval_report import config_facts

    cfg = load_config(write_cfg(tmp_path), use_calibration=False).to_dict()
    assert config_facts(cfg, "proxy")["trial_protocol"] == cfg["protocol"]
