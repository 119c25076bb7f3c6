"""A study file written before the ``fitted_spec`` column (schema 2, ``tests/data/schema2_study.db``, made by
``tests/data/make_schema2_study.py`` with the mfgait of that time) opens, is upgraded, and resumes as that
version resumed it: the pending trial comes back, the newest fit is the same warm start, and the next proposal
is the one recorded in ``schema2_study_next.json``. Read-only, the same file is read without an upgrade."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import sqlite3
from pathlib import Path

import pytest

from mfgait.errors import StorageError
from mfgait.study import Study, TrialState, storage

DATA = Path(__file__).parent / "data"
OLD = DATA / "schema2_study.db"
NEXT = json.loads((DATA / "schema2_study_next.json").read_text())


def objective(params: dict, source: str) -> float:
    """The fixture's cost (``make_schema2_study.objective``)."""
    x0, x1 = params["x0"], params["x1"]
    return float((x0 - 0.6) ** 2 + (x1 - 0.3) ** 2 + (0.1 * x0 if source == "sim" else 0.0))


def _version(path: Path) -> str:
    con = sqlite3.connect(path)
    try:
        return con.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone()[0]
    finally:
        con.close()


def _columns(path: Path) -> dict[int, str | None]:
    con = sqlite3.connect(path)
    try:
        return dict(con.execute("SELECT number, fitted_spec FROM trials"))
    finally:
        con.close()


#: ModelSpec fields added after the fixture was written (5a7171f), with the value an old spec reads back as
NEW_SPEC_FIELDS = {"evidence": None, "coupling": "shared", "rho": 1.0, "lengthscales_err": None,
                   "coupling_evidence": None}


def _as_old(spec: dict | None) -> dict | None:
    """A spec dict as the fixture's version wrote it: the newer fields, at their read-back value, left out."""
    if spec is None:
        return None
    out = {k: v for k, v in spec.items() if not (k in NEW_SPEC_FIELDS and v == NEW_SPEC_FIELDS[k])}
    if isinstance(out.get("fit_start"), dict):
        out["fit_start"] = _as_old(out["fit_start"])
    return out


def test_the_fixture_is_a_schema_2_file():
    assert _version(OLD) == "2"
    con = sqlite3.connect(OLD)
    cols = [r[1] for r in con.execute("PRAGMA table_info(trials)")]
    con.close()
    assert "fitted_spec" not in cols


def test_a_schema_2_study_is_upgraded_and_resumes_as_it_did(tmp_path):
    path = tmp_path / "old.db"
    shutil.copy(OLD, path)
    with Study.load(path) as s:
        assert _as_old(s.model_for_fit().to_dict()) == NEXT["model_for_fit_before"]
        before = s.trials
        pending = s.ask()
        assert pending.number == NEXT["pending"] and pending.state == TrialState.RUNNING
        s.tell(pending, objective(pending.params, pending.source))
        assert s.trial(pending.number).value == NEXT["pending_value"]
        nxt = s.ask()
    assert _version(path) == str(storage.SCHEMA_VERSION)
    # the column holds each proposal's own fitted_spec, and nothing for the other trials
    stored = _columns(path)
    for t in before:
        spec = t.info.get("fitted_spec")
        assert (json.loads(stored[t.number]) if stored[t.number] is not None else None) == spec
    assert sum(v is not None for v in stored.values()) == sum("fitted_spec" in t.info for t in before) + 1
    # the next proposal is the one the old version made (same machine: bit for bit)
    want = NEXT["next"]
    assert (nxt.number, nxt.source) == (want["number"], want["source"])
    assert nxt.params == want["params"]
    assert _as_old(nxt.info["fitted_spec"]) == want["fitted_spec"]
    assert nxt.info["recommendation"] == want["recommendation"]
    with Study.load(path) as s:  # the new trial's fit is what the next warm start reads
        assert _as_old(s.model_for_fit().fit_start) == want["fitted_spec"]


def test_a_read_only_schema_2_study_is_read_as_it_is(tmp_path, monkeypatch):
    """Not writable (an archived study): opened read-only, not upgraded, not changed; the newest fit is found
    in the stored info instead of the column and is the same warm start."""
    path = tmp_path / "old.db"
    shutil.copy(OLD, path)
    before = hashlib.sha256(path.read_bytes()).hexdigest()
    real_access = os.access
    monkeypatch.setattr(storage.os, "access",
                        lambda p, mode, **kw: False if mode & os.W_OK else real_access(p, mode, **kw))
    with Study.load(path) as s:
        assert s.read_only
        assert _as_old(s.model_for_fit().to_dict()) == NEXT["model_for_fit_before"]
        assert _as_old(s.fitted_model().to_dict()) == NEXT["model_for_fit_before"]["fit_start"]
        assert len(s.trials) == NEXT["pending"] + 1 and s.pending()[0].number == NEXT["pending"]
        assert s.ask().number == NEXT["pending"]  # the pending trial again: nothing written
        with pytest.raises(StorageError, match="read-only"):
            s.ask(new=True)  # a new proposal would be written
    assert hashlib.sha256(path.read_bytes()).hexdigest() == before
    assert _version(path) == "2"
