"""The dashboard builds its polled documents once per version of the study file (mfgait.dashboard.cache), and
never serves one older than a write: writes by this process, by another connection and by another process."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time

import pytest

from mfgait.study import Study

try:
    from starlette.testclient import TestClient

    from mfgait.dashboard import state
    from mfgait.dashboard.app import create_app
except ImportError as exc:  # the [dashboard] extra is optional, but CI installs it
    if os.environ.get("CI"):
        raise
    pytest.skip(f"the dashboard stack is not installed ({exc})", allow_module_level=True)


@pytest.fixture
def db(tmp_path):
    path = tmp_path / "s.db"
    with Study.create(path, {"x": (0.0, 1.0), "y": (0.0, 1.0)}, {"sim": 1.0, "real": 3.0}, seed=1) as s:
        for i in range(6):
            t = s.ask({"x": i / 6, "y": 0.5}, "sim" if i % 2 else "real")
            s.tell(t, 1.0 + i, user_attrs={"fell": False} if t.source == "real" else {"falls": 0})
    return path


def _app(*args, **kw):
    """The app, its model requests waiting for the model however long it takes on a loaded machine."""
    return create_app(*args, model_wait=600.0, **kw)


def _client(app):
    return TestClient(app, base_url="http://127.0.0.1:8750", headers={"X-Mfgait-Token": app.page_token})


def _counting(monkeypatch, name):
    calls = {"n": 0}
    real = getattr(state, name)

    def counted(*a, **k):
        calls["n"] += 1
        return real(*a, **k)

    monkeypatch.setattr(state, name, counted)
    return calls


def test_polls_between_writes_are_served_from_one_build(db, monkeypatch):
    st = _counting(monkeypatch, "study_state")
    app = _app(db)
    builds = app.dashboard.docs.builds
    with _client(app) as c:
        first = [c.get("/api/trials").content for _ in range(5)]
        studies = [c.get("/api/study").json() for _ in range(5)]
        assert len(set(first)) == 1 and builds["trials"] == 1
        assert st["n"] == 1 and len({s["n_trials"] for s in studies}) == 1 and all("now" in s for s in studies)
        # 20 clients at once after a write: one build, every answer the new one
        with Study.load(db) as s:
            s.annotate(0, "a write from another connection", by="test")
        out: list[bytes] = []
        threads = [threading.Thread(target=lambda: out.append(c.get("/api/trials").content)) for _ in range(20)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        assert len(set(out)) == 1 and b"a write from another connection" in out[0]
        assert builds["trials"] == 2  # the one build after the write


def test_a_write_is_seen_at_the_next_request(db):
    with _client(_app(db)) as c:
        assert c.get("/api/study").json()["n_trials"] == 6
        with Study.load(db) as s:  # another connection of this process
            s.ask({"x": 0.9, "y": 0.9}, "sim")
        assert c.get("/api/study").json()["n_trials"] == 7
        assert [r["state"] for r in c.get("/api/trials").json()][-1] == "running"
        # the dashboard's own write (a note through its endpoint)
        assert c.post("/api/trials/6/note", json={"text": "mine"}).status_code == 200
        assert c.get("/api/trials").json()[6]["notes"][0]["text"] == "mine"
        # another process tells the pending trial
        code = ("import sys; from mfgait.study import Study\n"
                "with Study.load(sys.argv[1]) as s: s.tell(6, 0.25, user_attrs={'falls': 0})\n")
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
        subprocess.run([sys.executable, "-c", code, str(db)], check=True, env=env, timeout=60)
        doc = c.get("/api/study").json()
        assert doc["n_complete"] == 7 and doc["pending"] == []
        assert c.get("/api/trials").json()[6]["value"] == 0.25
        assert c.get("/api/model").json()["n_history"] == 7


def _settled_model(c):
    """The /api/model answer once it is no longer updating (or the last one after 10 s of polling)."""
    for _ in range(200):
        m = c.get("/api/model").json()
        if not m.get("updating"):
            break
        time.sleep(0.05)
    return m


def test_a_slow_model_is_built_off_the_request_path(db, monkeypatch):
    """A new history's model is built once in the background; meanwhile /api/model answers at once (before the
    first build: kind none with the reason; later: the previous history's, marked updating)."""
    from mfgait.dashboard import model

    gate = threading.Event()
    builds = {"n": 0}
    real = model.model_view

    def slow(study):
        builds["n"] += 1
        gate.wait(60)
        return real(study)

    monkeypatch.setattr(model, "model_view", slow)
    with _client(create_app(db, model_wait=0.1)) as c:
        t0 = time.perf_counter()
        first = [c.get("/api/model").json() for _ in range(5)]
        assert time.perf_counter() - t0 < 30 and builds["n"] == 1
        assert all(m["kind"] == "none" and m["updating"] and "being computed" in m["reason"] for m in first)
        assert c.get("/api/study").json()["n_trials"] == 6  # the other endpoints do not wait for it
        gate.set()
        m = _settled_model(c)
        assert m["kind"] == "grid" and m["n_history"] == 6 and builds["n"] == 1
        gate.clear()
        with Study.load(db) as s:
            s.tell(s.ask({"x": 0.95, "y": 0.1}, "sim"), 3.0, user_attrs={"falls": 0})
        m = c.get("/api/model").json()
        assert m["updating"] and m["updating_to"] == 7 and m["n_history"] == 6 and m["kind"] == "grid"
        gate.set()
        m = _settled_model(c)
        assert m["n_history"] == 7 and builds["n"] == 2


def test_model_views_are_built_one_at_a_time_and_at_most_a_quarter_of_the_time(db, monkeypatch):
    """A study that grows faster than its model view is built gets one build at a time, each for the newest
    history, with a pause of DUTY times the last build's duration between them."""
    from mfgait.dashboard import model

    spans, running = [], {"n": 0, "max": 0}
    real = model.model_view

    def slow(study):
        running["n"] += 1
        running["max"] = max(running["max"], running["n"])
        t0 = time.monotonic()
        time.sleep(0.3)
        out = real(study)
        spans.append((t0, time.monotonic()))
        running["n"] -= 1
        return out

    monkeypatch.setattr(model, "model_view", slow)
    cache = model.ModelCache(wait=0.05)
    # until three builds have finished (not a fixed window: on a loaded machine a build takes seconds), at most 2 min
    t_end, t_min = time.monotonic() + 120.0, time.monotonic() + 6.0
    i = 0
    while time.monotonic() < t_end and (len(spans) < 3 or time.monotonic() < t_min):
        # a new complete trial every 50 ms, and a poll after each
        with Study.load(db) as s:
            s.tell(s.ask({"x": (i % 10) / 10, "y": 0.3}, "sim"), 2.0, user_attrs={"falls": 0})
            key = model.history_key(s)
        cache.get_for(key, lambda: Study.load(db))
        i += 1
    assert running["max"] == 1 and len(spans) >= 2
    # each pause is DUTY times the build before it, so the builds fill at most 1 / (1 + DUTY) of the time
    for (a0, a1), (b0, _) in zip(spans, spans[1:], strict=False):
        assert b0 - a1 >= model.DUTY * (a1 - a0) * 0.9


def test_a_snapshot_answers_every_read_of_the_trials_from_one_read(db):
    with Study.load(db) as s, Study.load(db) as other:
        before = s.trials
        with s.snapshot():
            assert s.trials == before and s.complete_trials() == [t for t in before if t.state == "complete"]
            assert s.trial(before[2].number) == before[2]
            other.tell(other.ask({"x": 0.5, "y": 0.9}, "sim"), 4.0, user_attrs={"falls": 0})
            assert s.trials == before  # one consistent view for the whole block
        assert len(s.trials) == len(before) + 1


def test_a_document_is_not_rebuilt_when_no_trial_changed(db, monkeypatch):
    """The file touched and its WAL checkpointed by another connection (no trial changed): every document is
    served as it was, none rebuilt; a change of the stop reason (a setting of the study page) rebuilds."""
    import sqlite3

    st = _counting(monkeypatch, "study_state")
    app = _app(db)
    with _client(app) as c:
        trials = c.get("/api/trials").content
        assert c.get("/api/study").json()["n_trials"] == 6
        assert st["n"] == 1
        builds = app.dashboard.docs.builds
        assert builds["trials"] == 1 and builds["study"] == 1
        con = sqlite3.connect(db)
        con.execute("PRAGMA wal_checkpoint(TRUNCATE)").fetchone()
        con.close()
        os.utime(db)  # a new modification time (a backup tool, a copy back)
        assert c.get("/api/study").json()["n_trials"] == 6 and st["n"] == 1  # not built again
        assert c.get("/api/trials").content == trials and builds["trials"] == 1 and builds["study"] == 1
        with Study.load(db) as s:
            s._store.record_stop_reason("stopped by the test")
        assert c.get("/api/study").json()["stop_reason"] == "stopped by the test" and st["n"] == 2


def test_after_a_commit_only_the_changed_trials_are_read_and_encoded(tmp_path, monkeypatch):
    from row_reads import count_row_reads

    path = tmp_path / "big.db"
    with Study.create(path, {"x": (0.0, 1.0), "y": (0.0, 1.0)}, {"sim": 1.0, "real": 3.0}, seed=1) as s:
        for i in range(60):
            s.add_trial({"x": i / 60, "y": 0.5}, "sim", 1.0 + i, user_attrs={"falls": 0})
    app = _app(path)
    dash = app.dashboard
    with _client(app) as c:
        assert len(c.get("/api/trials").json()) == 60 and c.get("/api/study").json()["n_trials"] == 60
        encoded = dash._rows.encoded
        with Study.load(path) as s:
            s.tell(s.ask({"x": 0.5, "y": 0.9}, "sim"), 0.5, user_attrs={"falls": 0})
            s.annotate(3, "looked at it")
        calls = count_row_reads(monkeypatch)
        rows = c.get("/api/trials").json()
        assert c.get("/api/study").json()["n_trials"] == 61
        assert len(rows) == 61 and rows[3]["notes"][0]["text"] == "looked at it" and rows[60]["value"] == 0.5
        assert calls["n"] == 2  # trials 60 and 3, once for both documents (not 61 per document)
        assert dash._rows.encoded - encoded == 2
