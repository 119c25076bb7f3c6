"""The command backend, with a tiny Python script as the user's command."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

from mfgait.robot.command import CommandBackend, TrialFailed
from test_robot_operator import integral_coster, request

SCRIPT = r'''
import json, sys, os
import numpy as np
from mfgait.gait.trial_log import TrialLog
mode = sys.argv[1]
if mode == "stdin":
    doc = json.load(sys.stdin)
else:
    doc = json.load(open(sys.argv[-1]))
with open(os.path.join(os.path.dirname(doc["log_path"]), "seen.json"), "w") as fh:
    json.dump({"doc": doc, "env_log": os.environ.get("MFGAIT_LOG"), "argv": sys.argv}, fh)
kind = doc["gains"].get("ArmAngleY.P", 0.0)
if kind == 9.0:
    sys.stderr.write("servo 3 overheated\n"); sys.exit(3)
if kind == 8.0:
    sys.exit(10)
if kind == 7.0:
    sys.exit(0)  # no log
n = 100
t = 0.01 * np.arange(1, n + 1)
e = np.zeros((n, 6)); e[:, 0] = doc["params"]["FootAngleY.P"]
z = np.zeros(n)
TrialLog(t=t, fused_pitch=z, fused_roll=z, exp_pitch=z, exp_roll=z, e=e).save_csv(doc["log_path"])
if kind == 6.0:
    with open(doc["log_path"], "a") as fh: fh.write("1.5,nan\n")
'''


@pytest.fixture
def script(tmp_path) -> Path:
    p = tmp_path / "robot.py"
    p.write_text(SCRIPT)
    return p


def backend(tmp_path, script, via="file", extra=()):
    args = [sys.executable, str(script), via, *extra]
    return CommandBackend(args, tmp_path / "work", params_via=via, timeout=60, log_coster=integral_coster)


@pytest.mark.parametrize("via", ["file", "stdin"])
def test_command_gets_the_params_and_its_log_is_costed(tmp_path, script, via):
    b = backend(tmp_path, script, via)
    res = b.run(request(params={"FootAngleY.P": 0.25, "FootAngleY.D": 0.1}))
    assert res.kind == "cost"
    assert res.cost == pytest.approx(0.25 * 100 * 0.01, rel=1e-9)  # sum |e_P| dt
    seen = json.loads((tmp_path / "work" / "seen.json").read_text())
    assert seen["doc"]["params"] == {"FootAngleY.P": 0.25, "FootAngleY.D": 0.1}
    assert seen["doc"]["gains"]["ArmAngleY.P"] == 1.0
    assert seen["doc"]["trial"] == 7 and seen["doc"]["plane"] == "sagittal"
    assert seen["env_log"] == seen["doc"]["log_path"] == res.log_path
    if via == "file":
        assert seen["argv"][-1].endswith("trial-0007.json")


def test_placeholders_are_substituted(tmp_path, script):
    b = backend(tmp_path, script, "file", extra=("--log={log}", "{params}"))
    res = b.run(request())
    seen = json.loads((tmp_path / "work" / "seen.json").read_text())
    assert seen["argv"][-2] == f"--log={res.log_path}"
    assert seen["argv"][-1].endswith("trial-0007.json")


@pytest.mark.parametrize(
    "arm,match",
    [(9.0, "exited with status 3.*servo 3 overheated"), (7.0, "wrote no log"), (6.0, "bad log")],
)
def test_failures_have_a_clear_reason(tmp_path, script, arm, match):
    b = backend(tmp_path, script)
    with pytest.raises(TrialFailed, match=match):
        b.run(request(gains={"FootAngleY.P": 0.25, "ArmAngleY.P": arm}))


def test_exit_status_10_is_a_fall(tmp_path, script):
    res = backend(tmp_path, script).run(request(gains={"FootAngleY.P": 0.25, "ArmAngleY.P": 8.0}))
    assert res.kind == "fall" and res.cost is None


def test_missing_command_and_timeout(tmp_path):
    b = CommandBackend(["/no/such/robot-command"], tmp_path, log_coster=integral_coster)
    with pytest.raises(TrialFailed, match="command not found"):
        b.run(request())
    b = CommandBackend([sys.executable, "-c", "import time; time.sleep(5)"], tmp_path, timeout=0.5,
                       log_coster=integral_coster)
    with pytest.raises(TrialFailed, match="timed out"):
        b.run(request())


def test_stale_log_is_not_read_back(tmp_path, script):
    (tmp_path / "work").mkdir()
    stale = tmp_path / "work" / "trial-0007.csv"
    stale.write_text("old")
    with pytest.raises(TrialFailed, match="wrote no log"):
        backend(tmp_path, script).run(request(gains={"ArmAngleY.P": 7.0}))
    assert not stale.exists()


ANGLES_SCRIPT = r'''
import json, sys
import numpy as np
from mfgait.gait.trial_log import TrialLog
doc = json.load(open(sys.argv[-1]))
t = 0.01 * np.arange(1, 401)
pitch = 0.05 * np.sin(2 * np.pi * t) + doc["params"]["FootAngleY.P"] * 0.02
z = np.zeros_like(t)
TrialLog(t=t, fused_pitch=pitch, fused_roll=z, exp_pitch=z, exp_roll=z).save_csv(doc["log_path"])
'''


def test_learn_with_the_command_backend_costs_the_log_with_mfgait_cost(tmp_path):
    """End to end: the default log coster (mfgait.cost.read_log + log_integral) and the stored value."""
    import io
    import math

    from mfgait.cost import log_file_integral
    from mfgait.experiment.config import parse_config
    from mfgait.experiment.learn import learn, open_study
    from mfgait.study import Study

    script = tmp_path / "robot.py"
    script.write_text(ANGLES_SCRIPT)
    data = {
        "experiment": {"name": "cmd"},
        "parameters": {"FootAngleY.P": [0.0, 2.0], "FootAngleY.D": [0.0, 2.0]},
        "sim": {"runner": "mfgait.experiment.toy:toy_runner", "workers": 1},
        "real": {"backend": "command", "command": [sys.executable, str(script)], "timeout": 60},
        "sources": {"sim": 1.0, "real": 3.0},
        "cost": {"s": 0.027, "gamma": 12.0, "psi_j": 0.089},
        "model": {"mu_sim": 0.02, "mu_eps": 0.03},
        "stop": {"eps_kld": "none", "max_iter": 1, "max_real": 1},
    }
    cfg = parse_config(data, tmp_path / "cmd.toml")
    study, _ = open_study(cfg, tmp_path / "cmd.db", "mfes")
    study.enqueue({"FootAngleY.P": 1.0, "FootAngleY.D": 0.5}, "real")
    study.close()
    learn(cfg, tmp_path / "cmd.db", "mfes", out=io.StringIO())
    trial = Study.load(tmp_path / "cmd.db").trials[0]
    log_path = Path(trial.user_attrs["log_path"])
    assert log_path.parent == tmp_path / "cmd-trials"
    integral = log_file_integral(log_path, "sagittal")
    nu = 0.027 / (1 + math.exp(-12.0 * (math.hypot(1.0, 0.5) - 0.75 * math.hypot(2.0, 2.0))))
    assert integral > 0
    assert trial.value == pytest.approx(min(integral + nu, 0.02 + 0.03 + 0.089), rel=1e-12)
