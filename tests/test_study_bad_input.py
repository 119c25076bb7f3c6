"""Bad input gives a clear error (an MfgaitError naming the study file) and leaves the stored study unchanged."""

import sqlite3

import pytest

from mfgait.errors import MfgaitError, StorageError, TrialStateError
from mfgait.study import Study, StudyInputError

PARAMS = {"kp": (0.0, 1.0), "kd": (-1.0, 1.0)}


def dump(path):
    """Every row of every table of the database (read through a separate connection)."""
    conn = sqlite3.connect(str(path))
    try:
        return list(conn.iterdump())
    finally:
        conn.close()


@pytest.fixture
def study(tmp_path):
    s = Study.create(tmp_path / "s.db", PARAMS, {"sim": 1.0, "real": 3.0}, method="random", seed=1)
    t = s.ask()
    s.tell(t, 0.5, user_attrs={"fell": True})
    s.ask()  # one pending trial (number 1)
    yield s
    s.close()


BAD_CALLS = {
    "nan cost": lambda s: s.tell(1, float("nan")),
    "inf cost": lambda s: s.tell(1, float("inf")),
    "-inf cost": lambda s: s.tell(1, float("-inf")),
    "string cost": lambda s: s.tell(1, "0.3"),
    "bool cost": lambda s: s.tell(1, True),
    "unknown trial": lambda s: s.tell(7, 0.1),
    "negative trial": lambda s: s.tell(-1, 0.1),
    "already told": lambda s: s.tell(0, 0.1),
    "fail a told trial": lambda s: s.fail(0, "late"),
    "abandon a told trial": lambda s: s.abandon(0, "late"),
    "bad user_attrs": lambda s: s.tell(1, 0.1, user_attrs={"obj": object()}),
    "non-str user_attrs keys": lambda s: s.tell(1, 0.1, user_attrs={1: 2}),
    "param above bound": lambda s: s.ask(params={"kp": 1.5, "kd": 0.0}, source="real"),
    "param below bound": lambda s: s.enqueue({"kp": 0.5, "kd": -1.01}, "sim"),
    "nan param": lambda s: s.enqueue({"kp": float("nan"), "kd": 0.0}, "sim"),
    "missing param": lambda s: s.enqueue({"kp": 0.5}, "sim"),
    "unknown param": lambda s: s.enqueue({"kp": 0.5, "kd": 0.0, "ki": 0.0}, "sim"),
    "unknown source": lambda s: s.ask(params={"kp": 0.5, "kd": 0.0}, source="hardware"),
    "no source for two": lambda s: s.enqueue({"kp": 0.5, "kd": 0.0}),
    "import with nan": lambda s: s.add_trial({"kp": 0.5, "kd": 0.0}, "real", float("nan")),
}


@pytest.mark.parametrize("case", sorted(BAD_CALLS))
def test_bad_call_is_refused_and_changes_nothing(study, case):
    before = dump(study.path)
    with pytest.raises(MfgaitError) as info:
        BAD_CALLS[case](study)
    assert str(study.path) in str(info.value)
    assert dump(study.path) == before
    # and the study is still usable afterwards
    assert study.pending()[0].number == 1
    study.tell(1, 0.25)


def test_error_types_and_messages(study):
    with pytest.raises(StudyInputError, match="finite"):
        study.tell(1, float("nan"))
    with pytest.raises(TrialStateError, match="no trial number 9"):
        study.tell(9, 1.0)
    with pytest.raises(TrialStateError, match="already told cost 0.5"):
        study.tell(0, 1.0)
    with pytest.raises(StudyInputError, match=r"'kp' = 1.5 is outside its bounds \[0.0, 1.0\]"):
        study.enqueue({"kp": 1.5, "kd": 0.0}, "real")
    with pytest.raises(StudyInputError, match="unknown source 'hardware'"):
        study.enqueue({"kp": 0.5, "kd": 0.0}, "hardware")


def test_nonexistent_path(tmp_path):
    p = tmp_path / "nope.db"
    with pytest.raises(StorageError, match="no such study file") as info:
        Study.load(p)
    assert str(p) in str(info.value)
    assert not p.exists()  # loading does not create a file


def test_non_sqlite_file(tmp_path):
    p = tmp_path / "notes.db"
    p.write_text("this is not a database\n")
    with pytest.raises(StorageError, match="not an SQLite database") as info:
        Study.load(p)
    assert str(p) in str(info.value)
    assert p.read_text() == "this is not a database\n"


def test_foreign_sqlite_file(tmp_path):
    p = tmp_path / "optuna.db"
    conn = sqlite3.connect(str(p))
    conn.execute("CREATE TABLE studies (id INTEGER)")
    conn.execute("INSERT INTO studies VALUES (1)")
    conn.commit()
    conn.close()
    before = p.read_bytes()
    with pytest.raises(StorageError, match="not an mfgait study") as info:
        Study.load(p)
    assert str(p) in str(info.value)
    assert p.read_bytes() == before


def test_foreign_file_with_a_meta_table(tmp_path):
    p = tmp_path / "other.db"
    conn = sqlite3.connect(str(p))
    conn.execute("CREATE TABLE meta (key TEXT, value TEXT)")
    conn.execute("CREATE TABLE trials (x)")
    conn.execute("INSERT INTO meta VALUES ('app', 'someone-else')")
    conn.commit()
    conn.close()
    with pytest.raises(StorageError, match="someone-else"):
        Study.load(p)


def test_corrupt_study_file(tmp_path):
    p = tmp_path / "s.db"
    s = Study.create(p, PARAMS, {"real": 1.0}, method="random")
    for _ in range(30):
        s.tell(s.ask(), 1.0, user_attrs={"pad": "x" * 500})
    s.close()
    data = bytearray(p.read_bytes())
    data[100:] = bytes(len(data) - 100)  # keep the magic header, zero everything else
    p.write_bytes(bytes(data))
    with pytest.raises(StorageError) as info:
        Study.load(p)
    assert str(p) in str(info.value)
    assert "Traceback" not in str(info.value)


def test_newer_schema_is_refused(tmp_path):
    p = tmp_path / "s.db"
    Study.create(p, PARAMS, {"real": 1.0}, method="random").close()
    conn = sqlite3.connect(str(p))
    conn.execute("UPDATE meta SET value = '99' WHERE key = 'schema_version'")
    conn.commit()
    conn.close()
    with pytest.raises(StorageError, match="schema version '99'"):
        Study.load(p)


def test_create_refuses_existing_file_and_bad_settings(tmp_path):
    p = tmp_path / "s.db"
    p.write_text("keep me")
    with pytest.raises(StorageError, match="already exists"):
        Study.create(p, PARAMS, {"real": 1.0})
    assert p.read_text() == "keep me"
    q = tmp_path / "q.db"
    bad = [
        dict(params={}, sources={"real": 1.0}),
        dict(params={"a": (1.0, 0.0)}, sources={"real": 1.0}),
        dict(params={"a": (0.0, float("inf"))}, sources={"real": 1.0}),
        dict(params=PARAMS, sources={"sim": 1.0}),
        dict(params=PARAMS, sources={"sim": 1.0, "real": 0.0}),
        dict(params=PARAMS, sources={"real": 1.0, "hardware": 2.0}),
        dict(params=PARAMS, sources={"real": 1.0}, method="cma"),
        dict(params=PARAMS, sources={"real": 1.0}, stop={"v": 2.0}),
        dict(params=PARAMS, sources={"real": 1.0}, model={"lengthscales": [0.1]}),
        dict(params=PARAMS, sources={"real": 1.0}, model={"no_such_field": 1}),
        dict(params=PARAMS, sources={"real": 1.0}, seed=-1),
    ]
    for kw in bad:
        with pytest.raises(MfgaitError):
            Study.create(q, **kw)
        assert not q.exists()
    with pytest.raises(StorageError, match="does not exist"):
        Study.create(tmp_path / "no" / "dir" / "s.db", PARAMS, {"real": 1.0})
