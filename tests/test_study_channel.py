"""The study's operator channel (mfgait.study.channel) and notes: validation, phases, no lost or stale answers."""

from __future__ import annotations

import math

import pytest

from mfgait.errors import StorageError
from mfgait.study import Study, StudyInputError


@pytest.fixture
def study(tmp_path):
    s = Study.create(tmp_path / "c.db", {"x": (0.0, 1.0), "y": (-1.0, 1.0)}, {"sim": 1.0, "real": 3.0}, seed=1)
    yield s
    s.close()


def _pending_real(s: Study):
    return s.ask({"x": 0.25, "y": 0.5}, "real")


def test_answers_are_validated_against_the_phase_and_the_bounds(study):
    t = _pending_real(study)
    with pytest.raises(StudyInputError, match="no operator backend is waiting"):
        study.channel.answer(t, {"action": "approve"})
    study.channel.publish(t, "proposed", {"params": t.params})
    before = study.trial(t.number).user_attrs
    bad = [
        ({"action": "cost", "cost": 1.0}, "not possible now"),
        ({"action": "launch"}, "not possible now"),
        ({"action": "approve", "params": {"x": 1.5, "y": 0.0}}, "outside its bounds"),
        ({"action": "approve", "params": {"x": 0.5}}, "'y' is missing"),
        ({"action": "approve", "params": {"x": 0.5, "y": 0.0, "z": 1}}, "unknown parameter 'z'"),
        ({"action": "approve", "params": {"x": "a", "y": 0.0}}, "must be a number"),
        ({"action": "skip", "params": {"x": 0.5, "y": 0.0}}, "only for approve"),
        ({"action": "approve", "extra": 1}, "unknown field 'extra'"),
        ("approve", "JSON object"),
    ]
    for answer, msg in bad:
        with pytest.raises(StudyInputError, match=msg):
            study.channel.answer(t, answer)
    assert study.trial(t.number).user_attrs == before  # a refused answer changes nothing
    stored = study.channel.answer(t, {"action": "approve", "params": {"x": 0.5, "y": -0.25}})
    assert stored["params"] == {"x": 0.5, "y": -0.25} and stored["by"] == "dashboard"
    study.channel.publish(t, "triggered", {"params": stored["params"]})
    for answer, msg in [({"action": "cost", "cost": -1.0}, "cannot be negative"),
                        ({"action": "cost", "cost": math.nan}, "finite"),
                        ({"action": "cost", "cost": True}, "finite number"),
                        ({"action": "cost"}, "finite number"),
                        ({"action": "log"}, "needs 'path'"),
                        ({"action": "approve"}, "not possible now")]:
        with pytest.raises(StudyInputError, match=msg):
            study.channel.answer(t, answer)
    study.channel.answer(t, {"action": "cost", "cost": 2.5})
    assert [a["action"] for a in study.channel.answers(t)] == ["approve", "cost"]


def test_a_republished_proposal_drops_the_answers_of_an_earlier_run(study):
    t = _pending_real(study)
    study.channel.publish(t, "proposed", {"params": t.params})
    study.channel.answer(t, {"action": "approve"})
    assert len(study.channel.answers(t)) == 1
    study.channel.publish(t, "proposed", {"params": t.params})  # the learn process restarted
    assert study.channel.answers(t) == []
    assert len(study.trial(t.number).user_attrs["operator"]["answers"]) == 1  # kept, for the record


def test_only_a_pending_real_trial_has_a_channel(study):
    sim = study.ask({"x": 0.5, "y": 0.0}, "sim")
    with pytest.raises(StudyInputError, match="only a real trial"):
        study.channel.publish(sim, "proposed", {})
    study.tell(sim, 1.0)
    with pytest.raises(StudyInputError, match="not pending"):
        study.channel.publish(sim, "proposed", {})
    t = _pending_real(study)
    with pytest.raises(StudyInputError, match="unknown operator phase"):
        study.channel.publish(t, "ready", {})
    study.channel.publish(t, "proposed", {})
    study.tell(t, 3.0)
    with pytest.raises(StudyInputError, match="is complete, not pending"):
        study.channel.answer(t, {"action": "approve"})


def test_answers_from_another_connection_reach_the_backend(study, tmp_path):
    t = _pending_real(study)
    study.channel.publish(t, "proposed", {"params": t.params})
    with Study.load(study.path) as other:  # the dashboard's own connection
        other.channel.answer(t.number, {"action": "skip"})
    assert [a["action"] for a in study.channel.answers(t.number)] == ["skip"]
    # the backend's next publish keeps the answer (read-modify-write inside one transaction)
    study.channel.publish(t, "done", note="skipped")
    assert study.trial(t.number).user_attrs["operator"]["answers"][0]["action"] == "skip"


def test_notes_on_any_trial_change_nothing_else(study):
    t = study.ask({"x": 0.5, "y": 0.0}, "sim")
    done = study.tell(t, 1.25, user_attrs={"seconds": 2.0})
    for bad, msg in [("", "non-empty"), ("   ", "non-empty"), (None, "non-empty"), ("x" * 2001, "at most 2000")]:
        with pytest.raises(StudyInputError, match=msg):
            study.annotate(t, bad)
    study.annotate(t, "  the left foot slipped  ", by="me")
    after = study.annotate(t.number, "second")
    assert [n["text"] for n in after.user_attrs["notes"]] == ["the left foot slipped", "second"]
    assert after.user_attrs["notes"][0]["by"] == "me"
    assert (after.value, after.state, after.params, after.user_attrs["seconds"]) == (
        done.value, done.state, done.params, 2.0)
    with pytest.raises(Exception, match="no trial number 9"):
        study.annotate(9, "x")


def test_validate_params_is_the_ask_check(study):
    assert study.validate_params({"x": 1, "y": -1}) == {"x": 1.0, "y": -1.0}
    with pytest.raises(StudyInputError, match="outside its bounds"):
        study.validate_params({"x": 1.01, "y": 0})


def test_storage_refuses_non_studies_without_writing(tmp_path):
    empty = tmp_path / "empty.db"
    empty.write_bytes(b"")
    text = tmp_path / "text.db"
    text.write_text("not a database at all, just some text that is long enough\n" * 20)
    for p in (empty, text):
        before = p.read_bytes()
        with pytest.raises(StorageError, match="not an SQLite database file"):
            Study.load(p)
        assert p.read_bytes() == before
        assert sorted(x.name for x in tmp_path.iterdir() if x.name.startswith(p.name)) == [p.name]
