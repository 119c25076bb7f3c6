"""The study file's change counter (the column ``changed``, set by triggers: mfgait.study.storage) and the
in-memory mirror that reads only the changed trials (mfgait.study.mirror.TrialMirror)."""

from __future__ import annotations

import shutil
import sqlite3
from pathlib import Path

import pytest

from mfgait.study import Study, TrialState, storage
from mfgait.study.mirror import TrialMirror
from row_reads import count_row_reads

OLD = Path(__file__).parent / "data" / "schema2_study.db"


def _new(path: Path, n: int = 4, seed: int = 1) -> Study:
    s = Study.create(path, {"x": (0.0, 1.0), "y": (0.0, 1.0)}, {"sim": 1.0, "real": 3.0}, seed=seed)
    for i in range(n):
        s.tell(s.ask({"x": i / n, "y": 0.5}, "sim"), 1.0 + i, user_attrs={"falls": 0})
    return s


def _changed(path: Path) -> dict[int, int]:
    con = sqlite3.connect(path)
    try:
        return dict(con.execute("SELECT number, changed FROM trials"))
    finally:
        con.close()


def test_every_write_moves_the_counter_of_the_written_trial_only(tmp_path):
    path = tmp_path / "s.db"
    with _new(path) as s:
        _, last, count = s.changes_since(-1)
        assert count == 4 and sorted(_changed(path).values())[-1] == last

        def step(write) -> list[int]:
            nonlocal last
            before = _changed(path)
            write()
            rows, newest, _ = s.changes_since(last)
            after = _changed(path)
            moved = sorted(n for n in after if after[n] != before.get(n))
            assert [t.number for t in rows] == moved and newest > last
            assert all(after[n] > last for n in moved)
            last = newest
            return moved

        assert step(lambda: s.ask({"x": 0.9, "y": 0.9}, "sim")) == [4]  # insert
        assert step(lambda: s.tell(4, 0.5, user_attrs={"falls": 0})) == [4]  # finish
        assert step(lambda: s.annotate(1, "a note")) == [1]  # user_attrs
        assert step(lambda: s.exclude(2, "sensor glitch")) == [2]
        assert step(lambda: s.enqueue({"x": 0.2, "y": 0.2}, "sim")) == [5]
        assert step(lambda: s.ask()) == [5]  # claimed: waiting -> running
        assert step(lambda: s.fail(5, "crashed")) == [5]
        assert step(lambda: s.add_trial({"x": 0.3, "y": 0.3}, "real", 2.0, user_attrs={"fell": False})) == [6]
        # reads move nothing
        _ = s.trials, s.complete_trials(), s.best_real(), s.total_cost()
        assert s.changes_since(last) == ([], last, 7)


def test_a_write_by_another_program_moves_the_counter_too(tmp_path):
    """The counter is kept by triggers in the file, not by mfgait's code: a hand edit is seen as a change."""
    path = tmp_path / "s.db"
    with _new(path) as s:
        _, last, _ = s.changes_since(-1)
        con = sqlite3.connect(path)
        con.execute("UPDATE trials SET reason = 'edited by hand' WHERE number = 3")
        con.commit()
        con.close()
        rows, newest, _ = s.changes_since(last)
        assert [t.number for t in rows] == [3] and rows[0].reason == "edited by hand" and newest == last + 1


def test_an_upgraded_schema_2_file_gets_the_counter(tmp_path):
    path = tmp_path / "old.db"
    shutil.copy(OLD, path)
    with Study.load(path) as s:
        rows, last, count = s.changes_since(-1)
        assert [t.number for t in rows] == list(range(count)) and rows == s.trials
        assert _changed(path) == {n: n + 1 for n in range(count)} and last == count
        t = s.pending()[0] if s.pending() else s.ask({n: 0.5 for n in s.param_names}, "sim")
        s.tell(t, 0.5)
        assert [r.number for r in s.changes_since(last)[0]] == [t.number]


def test_a_read_only_old_file_has_no_counter_and_a_mirror_reads_it_whole(tmp_path, monkeypatch):
    path = tmp_path / "old.db"
    shutil.copy(OLD, path)
    monkeypatch.setattr(storage, "not_writable_reason", lambda p: "read-only for the test")
    with Study.load(path) as s:
        assert s.changes_since(-1) is None
        m = TrialMirror()
        assert m.refresh(s) and m.trials == s.trials
        assert not m.refresh(s)  # same trials: no change reported
        assert m.rows_read == 2 * len(s.trials)


def test_a_mirror_reads_only_the_trials_changed_since_its_last_refresh(tmp_path, monkeypatch):
    path = tmp_path / "s.db"
    with _new(path, n=40) as writer, Study.load(path) as reader:
        m = TrialMirror()
        assert m.refresh(reader) and len(m.trials) == 40
        rows = count_row_reads(monkeypatch)
        v, old = m.version, list(m.trials)
        assert not m.refresh(reader) and m.version == v and rows["n"] == 0  # nothing changed: nothing read
        writer.tell(writer.ask({"x": 0.95, "y": 0.05}, "sim"), 9.0, user_attrs={"falls": 0})
        writer.annotate(7, "looked at it")
        rows["n"], read = 0, m.rows_read
        assert m.refresh(reader) and m.version == v + 1
        # trial 40 (inserted and told) and trial 7, not the 41 trials
        assert rows["n"] == 2 and m.rows_read - read == 2
        assert m.trials == reader.trials
        # the trials that did not change are the very same objects (a reader may cache by identity)
        assert all(m.trials[i] is old[i] for i in range(40) if i != 7) and m.trials[7] is not old[7]


def test_a_mirror_follows_any_mix_of_writes_and_a_replaced_file(tmp_path):
    path = tmp_path / "s.db"
    m = TrialMirror()
    with _new(path, n=5) as s:
        m.refresh(s)
        s.enqueue({"x": 0.1, "y": 0.9}, "sim")
        s.exclude(0, "bad run")
        m.refresh(s)
        s.ask()
        s.annotate(3, "x")
        s.fail(5, "no")
        m.refresh(s)
        assert m.trials == s.trials and [t.state for t in m.trials][5] == TrialState.FAIL
    # another study under the same name, with fewer trials and fewer changes: the mirror starts again
    for p in tmp_path.glob("s.db*"):
        p.unlink()
    with _new(path, n=2, seed=2) as other:
        assert m.refresh(other) and m.trials == other.trials and len(m.trials) == 2
        with other.snapshot(m):
            assert other.trials == m.trials


def test_a_snapshot_refuses_a_mirror_of_another_study(tmp_path):
    with _new(tmp_path / "a.db") as a, _new(tmp_path / "b.db", seed=2) as b:
        m = TrialMirror()
        m.refresh(a)
        with pytest.raises(ValueError, match="does not hold this study's trials"):
            b.snapshot(m)
