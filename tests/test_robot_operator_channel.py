"""The operator console with the study's answer channel: the console's line or the dashboard's answer, whichever
comes first; the dashboard's answers are those the study validated."""

from __future__ import annotations

import io
import os
import threading
import time

import pytest

from mfgait.errors import AbortRequested
from mfgait.robot.operator import OperatorConsole
from mfgait.study import Study
from test_robot_operator import integral_coster, request, write_log


class BlockingInput(io.TextIOBase):
    """A console nobody types into (readline blocks until closed), or one that was closed."""

    def __init__(self, closed: bool = False) -> None:
        self._r, self._w = os.pipe()
        if closed:
            os.close(self._w)
        self._f = os.fdopen(self._r, "r")

    def readline(self, *a):  # noqa: D401
        return self._f.readline()


@pytest.fixture
def study(tmp_path):
    s = Study.create(tmp_path / "op.db", {"FootAngleY.P": (0.0, 1.0), "FootAngleY.D": (0.0, 1.0)},
                     {"sim": 1.0, "real": 3.0})
    yield s
    s.close()


def run_in_thread(console, req, path):
    """The backend in a thread with its own Study connection (a connection belongs to its thread)."""
    box = {}

    def target():
        own = Study.load(path)
        console.channel = own.channel
        try:
            box["result"] = console.run(req)
        except BaseException as exc:  # noqa: BLE001
            box["error"] = exc
        finally:
            own.close()

    th = threading.Thread(target=target, daemon=True)
    th.start()
    return th, box


def wait_phase(path, number, phase, timeout=20.0):
    t0 = time.time()
    while time.time() - t0 < timeout:
        with Study.load(path) as s:
            ch = s.trial(number).user_attrs.get("operator") or {}
        if ch.get("phase") == phase:
            return ch
        time.sleep(0.05)
    raise AssertionError(f"phase {phase} not reached")


def test_dashboard_approves_with_an_edit_and_gives_the_cost(study):
    t = study.ask({"FootAngleY.P": 0.25, "FootAngleY.D": 0.125}, "real")
    out = io.StringIO()
    c = OperatorConsole(BlockingInput(), out, log_coster=integral_coster, j_max=lambda: 40.0, channel=study.channel,
                        penalty_of=lambda p: 10 * p["FootAngleY.P"], poll_interval=0.02)
    req = request(number=t.number)
    req.fall_check = {"n": 4, "observed": 1, "expected": 0.12, "p_value": 0.11, "under_predicts": False}
    th, box = run_in_thread(c, req, study.path)
    ch = wait_phase(study.path, t.number, "proposed")
    assert ch["request"]["penalty"] == 0.5 and ch["request"]["j_max"] == 40.0
    assert ch["request"]["fall_check"] == req.fall_check  # shown by the dashboard's operator panel
    study.channel.answer(t, {"action": "approve", "params": {"FootAngleY.P": 0.75, "FootAngleY.D": 0.5}})
    ch = wait_phase(study.path, t.number, "triggered")
    assert ch["request"]["params"] == {"FootAngleY.P": 0.75, "FootAngleY.D": 0.5}
    assert ch["request"]["penalty"] == 7.5  # the penalty of the edited gains
    study.channel.answer(t, {"action": "cost", "cost": 3.25})
    th.join(20)
    res = box["result"]
    assert (res.kind, res.cost, res.params) == ("cost", 3.25, {"FootAngleY.P": 0.75, "FootAngleY.D": 0.5})
    assert res.detail["by"] == "dashboard"
    assert wait_phase(study.path, t.number, "done")["note"].startswith("result taken: cost 3.25")
    text = out.getvalue()
    assert "[dashboard] approve with edited gains FootAngleY.P=0.75" in text and "[dashboard] cost 3.25" in text


def test_the_console_still_answers_and_the_page_follows(study):
    t = study.ask({"FootAngleY.P": 0.25, "FootAngleY.D": 0.125}, "real")
    c = OperatorConsole(io.StringIO("\n12.75\n\n"), io.StringIO(), log_coster=integral_coster, j_max=lambda: 40.0,
                        channel=study.channel, poll_interval=0.02)
    res = c.run(request(number=t.number))
    assert (res.kind, res.cost, res.params) == ("cost", 12.75, None)
    ch = study.trial(t.number).user_attrs["operator"]
    assert ch["phase"] == "done" and ch["answers"] == []


def test_a_closed_console_waits_for_the_dashboard_which_can_abort(study):
    t = study.ask({"FootAngleY.P": 0.25, "FootAngleY.D": 0.125}, "real")
    out = io.StringIO()
    c = OperatorConsole(BlockingInput(closed=True), out, log_coster=integral_coster, poll_interval=0.02,
                        dashboard_attached=lambda: True)  # a dashboard serves the study
    th, box = run_in_thread(c, request(number=t.number), study.path)
    wait_phase(study.path, t.number, "proposed")
    time.sleep(0.3)
    assert th.is_alive()  # end of input is not an abort while the dashboard can answer
    study.channel.answer(t, {"action": "abort"})
    th.join(20)
    assert isinstance(box["error"], AbortRequested) and "dashboard" in str(box["error"])
    assert "console input closed" in out.getvalue()


def test_a_dashboard_log_is_costed_by_the_backend_and_a_bad_one_is_refused(study, tmp_path):
    t = study.ask({"FootAngleY.P": 0.25, "FootAngleY.D": 0.125}, "real")
    good, expected = write_log(tmp_path / "good.csv")
    bad = tmp_path / "bad.csv"
    bad.write_text("t,fused_pitch\n0.01,abc\n")
    c = OperatorConsole(BlockingInput(), io.StringIO(), log_coster=integral_coster, poll_interval=0.02)
    th, box = run_in_thread(c, request(number=t.number), study.path)
    wait_phase(study.path, t.number, "proposed")
    study.channel.answer(t, {"action": "approve"})
    wait_phase(study.path, t.number, "triggered")
    study.channel.answer(t, {"action": "log", "path": str(bad)})
    t0 = time.time()
    while "was not used" not in ((study.trial(t.number).user_attrs["operator"].get("note")) or ""):
        assert time.time() - t0 < 20
        time.sleep(0.05)
    study.channel.answer(t, {"action": "log", "path": str(good)})
    th.join(20)
    res = box["result"]
    assert res.kind == "cost" and res.cost == pytest.approx(expected) and res.log_path == str(good.resolve())


class TtyEof(io.StringIO):
    def isatty(self):
        return True


def test_ctrl_d_at_a_terminal_still_aborts_with_a_channel(study):
    t = study.ask({"FootAngleY.P": 0.25, "FootAngleY.D": 0.125}, "real")
    c = OperatorConsole(TtyEof(""), io.StringIO(), log_coster=integral_coster, channel=study.channel,
                        poll_interval=0.02)
    with pytest.raises(AbortRequested, match="end of input"):
        c.run(request(number=t.number))
