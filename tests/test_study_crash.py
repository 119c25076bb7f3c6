"""Crash safety: a study loop SIGKILLed between tells loses nothing and resumes with the same proposals."""

import os
import signal
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from mfgait.bo import ModelSpec
from mfgait.study import Study, TrialState

LOOP = textwrap.dedent(
    """
    import sys, time
    sys.path.insert(0, {testdir!r})
    from test_study_crash import objective, make_study
    path, method, k, mode = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4]
    study = make_study(path, method)
    for _ in range(k):
        t = study.ask()
        study.tell(t, objective(t.params, t.source))
    if mode == "after_ask":
        t = study.ask()
        print("ASKED", t.number, flush=True)
    print("READY", flush=True)
    time.sleep(600)
    """
)

PARAMS = {"x0": (0.0, 1.0), "x1": (0.0, 1.0)}
SPEC = ModelSpec(lengthscales=[0.3, 0.3], std_sim=1.0, std_err=0.5, noise_sim=0.01, noise_real=0.01)


def objective(params, source):
    x0, x1 = params["x0"], params["x1"]
    base = (x0 - 0.6) ** 2 + (x1 - 0.3) ** 2
    return float(base + (0.2 * np.sin(5 * x0) if source == "sim" else 0.0))


# small proposal settings: this test is about storage and determinism, not about proposal quality
FAST = {"n_candidates": 64, "n_representers": 20, "n_local": 1, "local_maxiter": 5}


def make_study(path, method):
    s = Study.create(path, PARAMS, {"sim": 1.0, "real": 3.0}, method=method, model=SPEC, seed=123,
                     options=FAST if method != "random" else {})
    s.enqueue({"x0": 0.2, "x1": 0.8}, "real")
    if method == "mfes":
        s.enqueue({"x0": 0.7, "x1": 0.1}, "sim")
    return s


def _reference(tmp_path, method, n_asks):
    """The uninterrupted run: the trials it makes in its first ``n_asks`` asks."""
    s = make_study(tmp_path / "reference.db", method)
    out = []
    for _ in range(n_asks):
        t = s.ask()
        out.append(s.tell(t, objective(t.params, t.source)))
    s.close()
    return out


def _run_and_kill(path, method, k, mode):
    proc = subprocess.Popen(
        [sys.executable, "-c", LOOP.format(testdir=os.path.dirname(__file__)), str(path), method, str(k), mode],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    lines = []
    try:
        while True:
            line = proc.stdout.readline()
            if not line:
                raise AssertionError(f"study loop ended early: {proc.stderr.read()}")
            lines.append(line.split())
            if line.startswith("READY"):
                break
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    return lines


@pytest.mark.parametrize("method", ["random", "mfes", pytest.param("es", marks=pytest.mark.slow),
                                    pytest.param("ei", marks=pytest.mark.slow)])
@pytest.mark.parametrize("mode", ["after_tell", "after_ask"])
def test_sigkill_between_tells_loses_nothing(tmp_path, method, mode):
    k = 4
    path = tmp_path / "killed.db"
    lines = _run_and_kill(path, method, k, mode)
    ref = _reference(tmp_path, method, k + 2)

    s = Study.load(path)
    trials = s.trials
    done = [t for t in trials if t.state == TrialState.COMPLETE]
    assert len(done) == k  # every tell survived
    for got, want in zip(done, ref[:k], strict=True):
        assert (got.number, got.source, got.params, got.value) == (want.number, want.source, want.params, want.value)
    if mode == "after_ask":
        asked = int(lines[0][1])
        assert [t.number for t in s.pending()] == [asked]  # the pending trial survived
        again = s.ask()
        assert again.number == asked
    else:
        assert s.pending() == []
        again = s.ask()
    # the next proposal equals the uninterrupted run's
    assert (again.number, again.source, again.params) == (ref[k].number, ref[k].source, ref[k].params)
    s.tell(again, objective(again.params, again.source))
    after = s.ask()
    assert (after.source, after.params) == (ref[k + 1].source, ref[k + 1].params)
    s.close()
