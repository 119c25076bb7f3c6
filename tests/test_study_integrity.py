"""A study refuses foreign trials, claims enqueued trials atomically, keeps
every commit in the .db file itself, opens archived (read-only) studies for reading, validates its model at
creation and names the trial of a damaged row."""

from __future__ import annotations

import dataclasses
import hashlib
import multiprocessing as mp
import os
import shutil
import signal
import sqlite3
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from mfgait.errors import StorageError, TrialStateError
from mfgait.study import Study, StudyInputError, TrialState, storage

SRC = str(Path(__file__).resolve().parents[1] / "src")
PARAMS = {"x": (0.0, 1.0), "y": (0.0, 1.0)}
SOURCES = {"sim": 1.0, "real": 3.0}


def _study(path: Path, **kw) -> Study:
    return Study.create(path, PARAMS, SOURCES, method="random", seed=1, **kw)


# ---------------------------------------------------------------------------------------------- item 3
def test_tell_refuses_a_trial_of_another_study(tmp_path):
    a, b = _study(tmp_path / "a.db"), _study(tmp_path / "b.db")
    ta = a.ask({"x": 0.1, "y": 0.2}, "real")
    tb = b.ask({"x": 0.9, "y": 0.8}, "sim")
    assert ta.number == tb.number == 0
    with pytest.raises(TrialStateError, match="another study"):
        b.tell(ta, 5.0)
    assert b.trial(0).state == TrialState.RUNNING and b.trial(0).value is None
    # a hand-made Trial without an id, whose parameters or source are not the stored ones, is refused too
    forged = dataclasses.replace(tb, study_id=None, params={"x": 0.5, "y": 0.5})
    with pytest.raises(TrialStateError, match="not this study's trial #0"):
        b.tell(forged, 1.0)
    with pytest.raises(TrialStateError, match="not this study's trial"):
        b.fail(dataclasses.replace(tb, study_id=None, source="real"), "x")
    assert b.tell(tb, 2.0).value == 2.0 and a.tell(ta, 1.0).value == 1.0
    assert a.study_id and b.study_id and a.study_id != b.study_id
    assert Study.load(tmp_path / "a.db").study_id == a.study_id


# ---------------------------------------------------------------------------------------------- item 4
def test_two_connections_never_claim_the_same_waiting_trial(tmp_path):
    """Two writers see the same waiting trial; the second claim must not return the trial the first took."""
    path = tmp_path / "s.db"
    a = _study(path)
    a.enqueue({"x": 0.1, "y": 0.1}, "real")
    a.enqueue({"x": 0.2, "y": 0.2}, "real")
    b = Study.load(path)
    got_a = []
    real_waiting = b.waiting

    def waiting_then_other_claims():  # b reads the waiting list, then a claims before b writes
        out = real_waiting()
        got_a.append(a.ask(new=True).number)
        return out

    b.waiting = waiting_then_other_claims
    got_b = b.ask(new=True).number
    if not got_a:  # the claim does not read the waiting list first: let a claim now
        got_a.append(a.ask(new=True).number)
    assert sorted([got_a[0], got_b]) == [0, 1]


def _claimer(path: str, n: int, q) -> None:
    s = Study.load(path)
    out = []
    for _ in range(n):
        t = s.ask(new=True)
        out.append(t.number)
    q.put(out)


def test_processes_claim_each_enqueued_trial_exactly_once(tmp_path):
    path = tmp_path / "s.db"
    s = _study(path)
    for k in range(24):
        s.enqueue({"x": k / 24, "y": 0.5}, "real")
    ctx = mp.get_context("spawn")
    q = ctx.Queue()
    procs = [ctx.Process(target=_claimer, args=(str(path), 8, q)) for _ in range(3)]
    for p in procs:
        p.start()
    got = [q.get(timeout=60) for _ in procs]
    for p in procs:
        p.join(60)
    numbers = sorted(n for g in got for n in g)
    assert numbers == list(range(24))


# ---------------------------------------------------------------------------------------------- item 5
def _copy_db_only(path: Path, dest_dir: Path) -> Path:
    dest_dir.mkdir()
    return Path(shutil.copy2(path, dest_dir / path.name))


def test_the_db_file_alone_holds_a_told_trial_while_the_study_is_open(tmp_path):
    path = tmp_path / "s.db"
    s = _study(path)
    t = s.ask({"x": 0.3, "y": 0.4}, "real")
    s.tell(t, 7.5)
    copy = _copy_db_only(path, tmp_path / "copy")
    with Study.load(copy) as c:
        assert [(x.state, x.value) for x in c.trials] == [("complete", 7.5)]


KILLED = textwrap.dedent(
    """
    import sys, time
    from mfgait.study import Study
    s = Study.create(sys.argv[1], {"x": (0.0, 1.0)}, {"real": 1.0}, method="random", seed=0)
    for k in range(5):
        t = s.ask({"x": k / 10})
        s.tell(t, float(k))
    print("READY", flush=True)
    time.sleep(600)
    """
)


def test_the_db_file_alone_holds_every_trial_after_sigkill(tmp_path):
    path = tmp_path / "s.db"
    proc = subprocess.Popen([sys.executable, "-c", KILLED, str(path)], stdout=subprocess.PIPE, text=True,
                            env=dict(os.environ, PYTHONPATH=SRC))
    try:
        assert proc.stdout.readline().strip() == "READY"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(30)
    finally:
        if proc.poll() is None:
            proc.kill()
    copy = _copy_db_only(path, tmp_path / "copy")
    with Study.load(copy) as c:
        assert [t.value for t in c.trials] == [0.0, 1.0, 2.0, 3.0, 4.0]


# ---------------------------------------------------------------------------------------------- item 9
def test_not_writable_study_opens_read_only_and_refuses_writes_clearly(tmp_path, monkeypatch):
    path = tmp_path / "s.db"
    with _study(path) as s:
        s.tell(s.ask({"x": 0.3, "y": 0.4}, "real"), 2.0)
        s.ask({"x": 0.5, "y": 0.5}, "sim")
    before = hashlib.sha256(path.read_bytes()).hexdigest()
    real_access = os.access
    monkeypatch.setattr(storage.os, "access",
                        lambda p, mode, **kw: False if mode & os.W_OK else real_access(p, mode, **kw))
    with Study.load(path) as s:
        assert s.read_only and "read-only" in s.read_only
        assert [t.state for t in s.trials] == ["complete", "running"]
        assert s.should_stop() is None
        with pytest.raises(StorageError, match="read-only"):
            s.tell(1, 3.0)
        with pytest.raises(StorageError, match="read-only"):
            s.ask({"x": 0.1, "y": 0.1}, "real")
    assert hashlib.sha256(path.read_bytes()).hexdigest() == before


def _make_read_only(*paths: Path) -> list[Path]:
    """Make files/folders genuinely read-only for this process: ``chattr +i`` (root ignores chmod, not the
    immutable flag), or chmod when not root. Returns what to undo; skips the test when neither works."""
    if os.geteuid() != 0:
        for p in paths:
            os.chmod(p, 0o555 if p.is_dir() else 0o444)
        return []
    if shutil.which("chattr") is None:
        pytest.skip("running as root without chattr: cannot make a file read-only")
    done = []
    for p in paths:
        r = subprocess.run(["chattr", "+i", str(p)], capture_output=True, text=True)
        if r.returncode != 0:
            _undo(done)
            pytest.skip(f"chattr +i is not possible here ({r.stderr.strip()})")
        done.append(p)
    return done


def _undo(paths: list[Path]) -> None:
    for p in paths:
        subprocess.run(["chattr", "-i", str(p)], capture_output=True)


def test_archived_study_in_a_read_only_folder_can_be_reported(tmp_path, capsys):
    from mfgait.cli import main

    folder = tmp_path / "archive"
    folder.mkdir()
    path = folder / "s.db"
    with _study(path) as s:
        for k in range(4):
            s.tell(s.ask({"x": k / 4, "y": 0.5}, "real"), float(k))
    before = sorted(p.name for p in folder.iterdir())
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    locked = _make_read_only(path, folder)
    try:
        assert not os.access(path, os.W_OK) and not os.access(folder, os.W_OK)
        assert main(["report", str(path), "--out", str(tmp_path / "report")]) == 0
        assert (tmp_path / "report" / "index.html").exists()
        assert sorted(p.name for p in folder.iterdir()) == before  # no -wal/-shm made, nothing written
        with Study.load(path) as s:
            assert [t.value for t in s.trials] == [0.0, 1.0, 2.0, 3.0]
            with pytest.raises(StorageError, match="read-only"):  # a clear error, not an OperationalError
                s.ask({"x": 0.1, "y": 0.1}, "real")
        assert hashlib.sha256(path.read_bytes()).hexdigest() == digest
    finally:
        _undo(locked)


def test_read_only_study_file_in_a_writable_folder(tmp_path):
    path = tmp_path / "s.db"
    with _study(path) as s:
        s.tell(s.ask({"x": 0.3, "y": 0.5}, "real"), 1.0)
    locked = _make_read_only(path)
    try:
        with Study.load(path) as s:
            assert s.trial(0).value == 1.0
            with pytest.raises(StorageError, match="study file is read-only"):
                s.tell(s.ask({"x": 0.1, "y": 0.1}, "real"), 2.0)
    finally:
        _undo(locked)


# ---------------------------------------------------------------------------------------------- item 10
@pytest.mark.parametrize("model, field", [
    ({"lengthscales": [-0.1, 0.3]}, "lengthscales[0]"),
    ({"lengthscales": [0.1, float("nan")]}, "lengthscales[1]"),
    ({"noise_real": -1.0}, "noise_real"),
    ({"noise_sim": float("inf")}, "noise_sim"),
    ({"std_err": -2.0}, "std_err"),
    ({"alpha": 0.0}, "alpha"),
    ({"kernel": "matern32"}, "kernel"),
    ({"mean_sim": float("nan")}, "mean_sim"),
    ({"lengthscales": ["a", 1.0]}, "lengthscales[0]"),
])
def test_create_refuses_invalid_model(tmp_path, model, field):
    path = tmp_path / "s.db"
    with pytest.raises(StudyInputError, match=field.replace("[", r"\[").replace("]", r"\]")):
        Study.create(path, PARAMS, SOURCES, model=model)
    assert not path.exists()


def test_create_refuses_overflowing_bounds(tmp_path):
    path = tmp_path / "s.db"
    with pytest.raises(StudyInputError, match="'x'.*overflows"):
        Study.create(path, {"x": (-1e308, 1e308)}, SOURCES)
    assert not path.exists()


# ---------------------------------------------------------------------------------------------- item 11
@pytest.mark.parametrize("column, text", [("params", '{"x": 0.1, '), ("info", "not json"),
                                          ("user_attrs", "[1, 2]"), ("raw", "{"), ("params", '{"x": "a", "y": 1}')])
def test_damaged_trial_row_is_a_storage_error_naming_the_trial(tmp_path, column, text):
    path = tmp_path / "s.db"
    with _study(path) as s:
        s.tell(s.ask({"x": 0.3, "y": 0.4}, "real"), 2.0, raw={"a": 1})
        s.tell(s.ask({"x": 0.5, "y": 0.4}, "real"), 3.0, raw={"a": 2})
    con = sqlite3.connect(path)
    con.execute(f"UPDATE trials SET {column} = ? WHERE number = 1", (text,))
    con.commit()
    con.close()
    with Study.load(path) as s, pytest.raises(StorageError, match=f"trial 1: column '{column}'") as err:
        s.trials  # noqa: B018
    assert str(path) in str(err.value)
    r = subprocess.run([sys.executable, "-m", "mfgait.cli", "report", str(path), "--out", str(tmp_path / "rep")],
                       capture_output=True, text=True, env=dict(os.environ, PYTHONPATH=SRC), timeout=120)
    assert r.returncode == 2 and "trial 1" in r.stderr and "Traceback" not in r.stderr


# ------------------------------------------------------------------------------------------ schema 1 -> current
#: the trials table of schema version 1 (before the state ``excluded`` and the column ``fitted_spec``)
V1_TRIALS = """CREATE TABLE trials (
    number INTEGER PRIMARY KEY,
    state TEXT NOT NULL CHECK (state IN ('waiting', 'running', 'complete', 'fail', 'abandoned')),
    source TEXT NOT NULL, params TEXT NOT NULL, origin TEXT NOT NULL, value REAL, created TEXT NOT NULL,
    started TEXT, finished TEXT, info TEXT NOT NULL DEFAULT '{}', user_attrs TEXT NOT NULL DEFAULT '{}',
    raw TEXT, reason TEXT)"""


def test_version_1_file_is_upgraded_when_opened_for_writing(tmp_path):
    path = tmp_path / "s.db"
    with _study(path) as s:
        s.tell(s.ask({"x": 0.3, "y": 0.4}, "real"), 2.0)
    con = sqlite3.connect(path, isolation_level=None)
    con.executescript("ALTER TABLE trials RENAME TO t2; DROP INDEX trials_state; DROP INDEX trials_fitted;"
                      + V1_TRIALS + "; INSERT INTO trials SELECT " + storage._V2_COLUMNS + " FROM t2; DROP TABLE t2;"
                      "UPDATE meta SET value = '1' WHERE key = 'schema_version';"
                      "DELETE FROM meta WHERE key = 'study_id';")
    con.close()
    with Study.load(path) as s:
        assert s.study_id is not None and s.trial(0).study_id == s.study_id
        assert s.trial(0).value == 2.0
        s.exclude(0, "the robot was hit by a cable")
        assert s.trial(0).state == "excluded"
    con = sqlite3.connect(path)
    assert con.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone()[0] == str(
        storage.SCHEMA_VERSION)
    assert con.execute("SELECT number, changed FROM trials").fetchall() == [(0, 2)]  # number + 1, then excluded
    con.close()
