"""`mfgait evaluate STUDY` on the real robot (operator backend): answers piped in, the same
protocol and figures, every trial committed to OUT/evaluation.db; SIGKILLed and rerun, it resumes."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from mfgait.study import Study

SRC = str(Path(__file__).resolve().parents[1] / "src")
ROOT = Path(__file__).resolve().parents[1]
N_JOBS = 8  # 2 standard + 1 long + 1 obstacle trial per gain set


def _study(tmp_path: Path, backend: str = "operator") -> Path:
    from mfgait.experiment.config import load_config
    from mfgait.experiment.learn import study_options

    text = (ROOT / "examples" / "foot2d.toml").read_text()
    cfg_path = tmp_path / "foot2d.toml"
    extra = '\ncommand = ["touch", "ran"]' if backend == "command" else ""
    cfg_path.write_text(text.replace('backend = "proxy"', f'backend = "{backend}"{extra}'))
    cfg = load_config(cfg_path, use_calibration=False)
    assert cfg.real.backend == backend
    path = tmp_path / "foot.db"
    with Study.create(path, {p.name: (p.low, p.high) for p in cfg.parameters}, {"real": 10.0}, method="random",
                      options=study_options(cfg, "random")) as st:
        for p, d, c in ((0.2, 0.3, 30.0), (0.45, 0.15, 21.0), (0.9, 0.9, 40.0)):
            st.add_trial({"FootAngleY.P": p, "FootAngleY.D": d}, "real", c)
    return path


def _logs(tmp_path: Path) -> list[Path]:
    """Real-format logs (TrialLog CSVs) of the fake trial of test_report_evaluate, for the operator to give."""
    sys.path.insert(0, str(Path(__file__).parent))
    from test_report_evaluate import fake_log

    out = []
    for k in range(N_JOBS):
        log = fake_log({"FootAngleY.P": 0.3 + 0.1 * (k % 2)}, k, {"walk_in_place": 3.0, "walk_forward": 10.0},
                       {"obstacles": True} if k >= 6 else None)
        out.append(log.save_csv(tmp_path / f"trial{k}.csv"))
    return out


def _answers(results: list[str]) -> str:
    return "".join(f"\n{r}\n" + ("" if r == "skip" else "y\n") for r in results)


def _cmd(study: Path, out: Path) -> list[str]:
    return [sys.executable, "-m", "mfgait.cli", "evaluate", str(study), "--trials", "2", "--traces", "1",
            "--obstacle-trials", "1", "--long-duration", "8", "--out", str(out)]


def _env() -> dict[str, str]:
    return dict(os.environ, PYTHONPATH=SRC, PYTHONUNBUFFERED="1", MPLBACKEND="Agg")


def _states(db: Path) -> list[str]:
    with Study.load(db) as s:
        return [t.state for t in s.trials]


def test_operator_evaluation_with_piped_answers_then_sigkill_and_resume(tmp_path):
    study = _study(tmp_path)
    logs = [str(p) for p in _logs(tmp_path)]
    out = tmp_path / "ev"
    db = out / "evaluation.db"
    # results of the 8 trials: logs for the time series, a measured cost, a fall, a skip
    results = [logs[0], logs[1], "12.5", logs[3], "fall", logs[5], logs[6], "skip"]
    first = subprocess.Popen(_cmd(study, out), stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                             stderr=subprocess.STDOUT, text=True, env=_env())
    try:
        first.stdin.write(_answers(results[:3]))
        first.stdin.flush()
        t0 = time.time()
        while time.time() - t0 < 120 and not (db.exists() and _states(db)[:3] == ["complete"] * 3):
            time.sleep(0.1)
        time.sleep(0.5)  # the fourth prompt is waiting for the operator now
        os.kill(first.pid, signal.SIGKILL)
        first.wait(30)
    finally:
        if first.poll() is None:
            first.kill()
    assert _states(db) == ["complete"] * 3 + ["running"] + ["waiting"] * 4
    assert not (out / "evaluation.json").exists()
    second = subprocess.run(_cmd(study, out), input=_answers(results[3:]), capture_output=True, text=True,
                            env=_env(), timeout=300)
    assert second.returncode == 0, second.stdout + second.stderr
    # the operator was asked only for the trials without a result, starting with the interrupted one
    assert "evaluation 1 of 8" not in second.stdout and second.stdout.count("=== evaluation ") == 5
    assert "=== evaluation 4 of 8: standard trial #2 with the default gains" in second.stdout
    assert "resumed real-robot evaluation" in second.stderr
    assert _states(db) == ["complete"] * 4 + ["fail", "complete", "complete", "fail"]
    res = json.loads((out / "evaluation.json").read_text())
    assert res["setup"]["world"] == "real"
    std = res["standard"]
    # standard trials: jobs 0-3 are (optimized, default) x 2; job 2's cost was typed in, the others are logs
    assert std["optimized"]["n"] == 2 and std["default"]["n"] == 2
    with Study.load(db) as s:
        told = {t.number: t for t in s.trials}
        pen = {g: res["standard"][g]["penalty"] for g in ("optimized", "default")}
        assert told[2].value == pytest.approx(12.5 + pen["optimized"])
        assert told[4].state == "fail" and told[4].user_attrs["fell"] is True  # a long trial fell, no cost
        assert told[7].reason == "skipped by the operator"
    assert std["optimized"]["costs"] == pytest.approx([told[0].value, told[2].value])
    assert std["default"]["mean_cost"] == pytest.approx(np.mean([told[1].value, told[3].value]))
    assert res["long"]["optimized"]["falls"] == 1
    assert set(res["figures"]) == {"costs", "deviations", "mean_abs", "phase", "long", "obstacle"}
    for name in res["figures"].values():
        assert (out / name).stat().st_size > 1000
    # a finished evaluation run again asks nothing and writes the same numbers
    third = subprocess.run(_cmd(study, out), input="", capture_output=True, text=True, env=_env(), timeout=300)
    assert third.returncode == 0 and "=== evaluation" not in third.stdout
    assert json.loads((out / "evaluation.json").read_text())["standard"] == std


def test_real_world_is_the_default_for_an_operator_study_and_end_of_input_stops_cleanly(tmp_path, capsys):
    from mfgait.cli import main

    study = _study(tmp_path)
    out = tmp_path / "ev"
    import io

    old = sys.stdin
    sys.stdin = io.StringIO(_answers(["3.5"]))
    try:
        code = main(_cmd(study, out)[3:])
    finally:
        sys.stdin = old
    assert code == 1
    err = capsys.readouterr().err
    assert "run the same command again" in err
    assert _states(out / "evaluation.db") == ["complete", "running"] + ["waiting"] * 6


def test_changed_setup_of_a_started_evaluation_is_refused(tmp_path, capsys):
    from mfgait.cli import main

    study = _study(tmp_path)
    out = tmp_path / "ev"
    import io

    old = sys.stdin
    sys.stdin = io.StringIO("")
    try:
        assert main(_cmd(study, out)[3:]) == 1
        argv = _cmd(study, out)[3:]
        argv[argv.index("--trials") + 1] = "3"
        assert main(argv) == 2
    finally:
        sys.stdin = old
    assert "this evaluation was started with trials = 2, now 3" in capsys.readouterr().err


def test_a_command_stored_in_a_study_is_not_run_without_the_config(tmp_path, capsys):
    from mfgait.cli import main

    study = _study(tmp_path, backend="command")
    out = tmp_path / "ev"
    assert main(_cmd(study, out)[3:]) == 2
    assert "give --config CONFIG" in capsys.readouterr().err
    assert not out.exists() and not Path("ran").exists()


ROBOT_SCRIPT = """
import json, sys
sys.path.insert(0, {testdir!r})
from test_report_evaluate import fake_log
job = json.load(open(sys.argv[-1]))
fake_log(job["gains"], job["seed"], job["protocol"], None).save_csv(job["log_path"])
"""


@pytest.mark.slow  # 8 script runs, each importing numpy
def test_command_backend_evaluation_with_the_config(tmp_path, capsys):
    from mfgait.cli import main

    script = tmp_path / "robot.py"
    script.write_text(ROBOT_SCRIPT.format(testdir=str(Path(__file__).parent)))
    study = _study(tmp_path, backend="command")
    cfg = tmp_path / "foot2d.toml"
    cfg.write_text(cfg.read_text().replace('command = ["touch", "ran"]',
                                           f"command = [{json.dumps(sys.executable)}, {json.dumps(str(script))}]"))
    out = tmp_path / "ev"
    assert main(_cmd(study, out)[3:] + ["--config", str(cfg)]) == 0, capsys.readouterr().err
    res = json.loads((out / "evaluation.json").read_text())
    assert res["setup"]["world"] == "real" and res["standard"]["optimized"]["n"] == 2
    assert _states(out / "evaluation.db") == ["complete"] * N_JOBS
    with Study.load(out / "evaluation.db") as s:
        assert {t.user_attrs["backend"] for t in s.trials} == {"command"}
        assert all(Path(t.user_attrs["log_path"]).is_file() for t in s.trials)
    assert "deviations" in res["figures"]
