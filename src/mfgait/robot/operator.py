"""Real-trial backend ``operator``: a console for a supervised robot (thesis Sec. 6.1).

For each real experiment the console shows the parameters, the model's predicted real cost and
the simulated cost there, then blocks until the operator triggers the trial (Enter). Afterwards the
operator gives the result, one of

- a path to the trial's log file (CSV, costed by :mod:`mfgait.cost` exactly like a simulated log),
- a measured cost: a number, or ``cost <number>`` (the integral of |e_P|, without the penalty),
- ``fall``: the robot fell (a fall of the fall model, or with ``[cost] falls = "clip"`` the clipped cost J_max,
  Eq. 5.11/5.12),
- ``skip``: no result (the trial is marked failed, learning goes on); a skip before the trial declines the
  gains, which the learner counts as a real fall there (``mfgait.study.history.model_data``),
- ``abort``: stop (the trial is abandoned; rerun ``mfgait learn`` to go on).

Each result is shown with the value that will be stored and must be confirmed (Enter or ``y``): the value
comes from the learner's own computation (``stored_value``, :func:`mfgait.experiment.costing.real_value`), so
what is confirmed is what is stored, clipped or not.
Anything unrecognized re-prompts with a message; nothing is stored until a result is confirmed.
End of input (Ctrl-D, a closed pipe) is an abort.

With an answer *channel* (the study of ``mfgait learn``, see :mod:`mfgait.study.channel`) the console
also waits for answers from the dashboard (``mfgait dashboard``, possibly another process): whichever
comes first, the console's line or the dashboard's answer, is taken. The backend publishes its phase
and the request to the channel so the page shows what the console shows. A dashboard answer is
validated by the study when it is posted and was confirmed on the page, so it is not confirmed again;
an *approve* may carry edited gains (within the bounds), which the result then carries in
``RealResult.params``. With a channel, the end of a console input that is not a terminal (a closed
pipe, ``< /dev/null``) is an abort too, unless a dashboard serves the study (``dashboard_attached``, see
:mod:`mfgait.study.presence`): the backend then waits for the dashboard alone, and aborts when no dashboard
is left; Ctrl-D at a terminal always aborts.
"""

from __future__ import annotations

import dataclasses
import math
import queue
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol, TextIO

from mfgait.errors import AbortRequested, MfgaitError
from mfgait.robot.base import RealRequest, RealResult

LogCoster = Callable[[Path, str], tuple[float, dict]]
# (params, integral or None, fell) -> (the value the study is told, its attributes: at least "clipped", "j_max",
# "cost_known", "penalty"): the learner's own computation (mfgait.experiment.costing.real_value), so that what the
# operator confirms is what is stored
StoredValue = Callable[[dict[str, float], float | None, bool], tuple[float, dict]]

RESULT_HELP = (
    "  <path>        the trial's log file (CSV)\n"
    "  <number>      the measured cost (integral of |e_P|, without the penalty); also 'cost <number>'\n"
    "  fall          the robot fell\n"
    "  skip          no result: mark the trial failed and go on\n"
    "  abort         stop learning (the trial is abandoned)\n"
)


class AnswerChannel(Protocol):
    """Where dashboard answers come from: :class:`mfgait.study.channel.OperatorChannel` (``Study.channel``)."""

    def publish(self, trial: int, phase: str, request: dict | None = None, note: str | None = None) -> Any: ...

    def answers(self, trial: int) -> list[dict]: ...


def _default_log_coster(path: Path, plane: str) -> tuple[float, dict]:
    from mfgait.robot.logcost import cost_of_log_file

    return cost_of_log_file(path, plane)


class OperatorConsole:
    """The operator backend. ``stdin``/``stdout`` default to the process's streams (tests pass their own)."""

    name = "operator"

    def __init__(
        self,
        stdin: TextIO | None = None,
        stdout: TextIO | None = None,
        log_coster: LogCoster | None = None,
        j_max: Callable[[], float | None] | None = None,
        channel: AnswerChannel | None = None,
        penalty_of: Callable[[dict[str, float]], float] | None = None,
        poll_interval: float = 0.25,
        stored_value: StoredValue | None = None,
        dashboard_attached: Callable[[], bool] | None = None,
    ) -> None:
        self.inp = stdin if stdin is not None else sys.stdin
        self.out = stdout if stdout is not None else sys.stdout
        self.log_coster = log_coster or _default_log_coster
        self.j_max = j_max
        self.channel = channel
        self.penalty_of = penalty_of  # the penalty of edited gains (shown before storing)
        self.stored_value = stored_value
        self.dashboard_attached = dashboard_attached  # whether a dashboard serves the channel's study now
        self.poll_interval = float(poll_interval)
        self._lines: queue.Queue[str | None] | None = None  # console lines, read by a thread (with a channel)
        self._eof = False
        self._number: int | None = None  # the trial whose channel is polled
        self._consumed = 0

    # ------------------------------------------------------------------ i/o
    def _say(self, text: str = "") -> None:
        self.out.write(text + "\n")
        self.out.flush()

    def _read(self, prompt: str) -> str | dict:
        """The console's next line, or (with a channel) a dashboard answer (a dict), whichever comes first."""
        self.out.write(prompt)
        self.out.flush()
        if self.channel is None:
            line = self.inp.readline()
        else:
            got = self._wait_either()
            if isinstance(got, dict):
                self._say(f"[dashboard] {_describe(got)}")
                return got
            line = got
        if line == "":
            self._say("")
            raise AbortRequested("end of input at the operator prompt (treated as abort)")
        if not _isatty(self.inp):  # piped input is not echoed: end the prompt's line
            self._say(line.rstrip("\n"))
        return line.strip()

    def _wait_either(self) -> str | dict:
        if self._lines is None:
            self._lines = queue.Queue()
            threading.Thread(target=self._reader, args=(self._lines,), daemon=True,
                             name="operator-console").start()
        while True:
            answers = self.channel.answers(self._number)
            if len(answers) > self._consumed:
                self._consumed += 1
                return answers[self._consumed - 1]
            if self._eof:
                if not self._dashboard():
                    self._say("  (the dashboard has stopped and the console input is closed: abort)")
                    return ""
                time.sleep(self.poll_interval)
                continue
            try:
                line = self._lines.get(timeout=self.poll_interval)
            except queue.Empty:
                continue
            if line is None:
                if _isatty(self.inp):  # Ctrl-D at a terminal: the operator's abort, as without a channel
                    return ""
                self._say("")
                if not self._dashboard():
                    self._say("  (console input closed and no dashboard serves this study: abort; to answer from "
                              "the page, run `mfgait dashboard STUDY` first, or `mfgait learn ... --dashboard`)")
                    return ""
                self._eof = True
                self._say("  (console input closed: waiting for an answer from the dashboard)")
                continue
            return line

    def _dashboard(self) -> bool:
        return self.dashboard_attached is not None and bool(self.dashboard_attached())

    def _reader(self, lines: queue.Queue) -> None:
        try:
            while True:
                line = self.inp.readline()
                if line == "":
                    break
                lines.put(line)
        except (OSError, ValueError):
            pass
        lines.put(None)

    def _publish(self, phase: str, request: RealRequest | None = None, note: str | None = None) -> None:
        if self.channel is None:
            return
        shown = None
        if request is not None:
            shown = {
                "params": dict(request.params), "gains": dict(request.gains), "plane": request.plane,
                "predicted_real": request.predicted_real, "predicted_sim": request.predicted_sim,
                "predicted_real_band": request.predicted_real_band, "predicted_sim_band": request.predicted_sim_band,
                "penalty": request.penalty, "j_max": self.j_max() if self.j_max is not None else None,
                "n_real_done": request.n_real_done, "max_real": request.max_real, "protocol": request.protocol,
                "title": request.title, "p_fall": getattr(request, "p_fall", None),
                "fall_check": getattr(request, "fall_check", None),
                "fall_budget": getattr(request, "fall_budget", None),
                "clips": self._clips(request),
                "disturbance": getattr(request, "disturbance", None),
            }
        self.channel.publish(request.number if request is not None else self._number, phase, shown, note)

    def _clips(self, request: RealRequest) -> bool | None:
        """Whether a cost above J_max (and a fall) is stored as J_max (``[cost] falls = "clip"``); None: unknown."""
        if self.stored_value is None:
            return None
        return bool(self.stored_value(dict(request.params), None, True)[1].get("clipped"))

    def close(self) -> None:
        pass

    # ------------------------------------------------------------------ flow
    def run(self, request: RealRequest) -> RealResult:
        self._show(request)
        self._number, self._consumed = request.number, 0
        self._publish("proposed", request)
        edited: dict[str, float] | None = None
        while True:
            answer = self._read("Press Enter to start the trial, or type 'skip' (decline these gains: counted as a "
                                "real fall, the next proposals keep away from them) or 'abort': ")
            if isinstance(answer, dict):  # from the dashboard (validated by the study)
                if answer["action"] == "approve":
                    if answer.get("params") and answer["params"] != request.params:
                        edited = {k: float(v) for k, v in answer["params"].items()}
                    break
                if answer["action"] == "skip":
                    self._publish("done", note="skipped before the trial")
                    return RealResult(kind="skip", detail={"by": "dashboard", "when": "before the trial"})
                raise AbortRequested(f"aborted from the dashboard before real trial #{request.number}")
            answer = answer.lower()
            if answer in ("", "start", "go", "y", "yes"):
                break
            if answer == "skip":
                self._publish("done", note="skipped before the trial")
                return RealResult(kind="skip", detail={"by": "operator", "when": "before the trial"})
            if answer == "abort":
                raise AbortRequested(f"aborted by the operator before real trial #{request.number}")
            self._say(f"  not understood: {answer!r}. Press Enter to start, or type skip or abort.")
        if edited is not None:
            gains = {**request.gains, **edited}
            pen = self.penalty_of(edited) if self.penalty_of is not None else request.penalty
            # the model's predictions were for the proposed gains: not shown for the edited ones
            request = dataclasses.replace(request, params=edited, gains=gains, penalty=pen, predicted_real=None,
                                          predicted_sim=None, predicted_real_band=None, predicted_sim_band=None)
            self._say("  gains edited on the dashboard: "
                      + ", ".join(f"{k} = {v:.6g}" for k, v in edited.items()))
        self._publish("triggered", request)
        self._say(f"Trial #{request.number} triggered. Run it now; then give its result:")
        self._say(RESULT_HELP.rstrip("\n"))
        pending: dict | None = None
        while True:
            answer = pending if pending is not None else self._read("result> ")
            pending = None
            if isinstance(answer, dict):
                result = self._dashboard_result(request, answer)
            else:
                result = self._ask_result(request, answer)
                if result is not None and result.kind != "skip":
                    ok = self._confirm(request, result)
                    if isinstance(ok, dict):  # the dashboard answered while the console asked to confirm
                        pending = ok
                        continue
                    if not ok:
                        continue
            if result is None:
                continue
            if edited is not None:
                result.params = dict(edited)
            self._publish("done", note=f"result taken: {result.kind}"
                          + (f" {result.cost:.6g}" if result.cost is not None else ""))
            return result

    def _dashboard_result(self, request: RealRequest, answer: dict) -> RealResult | None:
        action = answer["action"]
        if action == "abort":
            raise AbortRequested(f"aborted from the dashboard during real trial #{request.number}")
        if action == "skip":
            return RealResult(kind="skip", detail={"by": "dashboard", "when": "after the trial"})
        if action == "fall":
            return RealResult(kind="fall", detail={"by": "dashboard"})
        if action == "cost":
            return RealResult(kind="cost", cost=float(answer["cost"]), detail={"by": "dashboard"})
        if action == "log":
            result = self._log_result(request, Path(answer["path"]))
            if result is None:
                self._publish("triggered", request, note=f"the log {answer['path']} was not used; give the result "
                              "again")
            else:
                result.detail["by"] = "dashboard"
            return result
        self._say(f"  the dashboard's answer {action!r} is not possible now; ignored.")
        return None

    def _show(self, r: RealRequest) -> None:
        budget = f" of at most {r.max_real}" if r.max_real else ""
        self._say("")
        title = r.title or f"real experiment #{r.number}"
        self._say(f"=== {title} (real experiments so far: {r.n_real_done}{budget}) ===")
        width = max(len(k) for k in r.params) if r.params else 0
        for k, v in r.params.items():
            self._say(f"  {k:<{width}} = {v:.6g}")
        others = {k: v for k, v in r.gains.items() if k not in r.params}
        if others:
            self._say("  fixed gains: " + ", ".join(f"{k}={v:g}" for k, v in others.items()))
        self._say(f"  predicted real cost: {_fmt_pred(r.predicted_real, r.predicted_real_band)}")
        if r.p_fall is not None:
            self._say(f"  predicted fall probability: {r.p_fall:.3f}")
        fc = getattr(r, "fall_check", None)
        if fc:
            self._say(f"  real falls so far: {fc['observed']} in {fc['n']} proposed real trials (the fall model "
                      f"expected {fc['expected']:.2f})")
            if fc.get("under_predicts"):
                self._say(f"  WARNING: that many falls had a probability of {fc['p_value']:.3g} under the fall model: "
                          "it under-predicts where this robot falls")
        fb = getattr(r, "fall_budget", None)
        if fb:
            self._say("  " + budget_text(fb))
        self._say(f"  simulated cost there: {_fmt_pred(r.predicted_sim, r.predicted_sim_band)}")
        if r.protocol:
            self._say("  protocol: " + ", ".join(f"{k} {v:g} s" for k, v in r.protocol.items()))
        dist = getattr(r, "disturbance", None)
        if dist:
            self._say(f"  DISTURBANCE ({dist.get('name')}): {dist.get('instruction')}")

    def _ask_result(self, request: RealRequest, answer: str) -> RealResult | None:
        low = answer.lower()
        if low == "":
            self._say("  please give a result (a log file path, a cost, fall, skip or abort).")
            return None
        if low == "abort":
            raise AbortRequested(f"aborted by the operator during real trial #{request.number}")
        if low == "skip":
            return RealResult(kind="skip", detail={"by": "operator", "when": "after the trial"})
        if low in ("fall", "fell", "fallen"):
            return RealResult(kind="fall", detail={"by": "operator"})
        words = answer.split()
        number_text = words[1] if len(words) == 2 and words[0].lower() == "cost" else answer
        value = _parse_number(number_text)
        if value is not None:
            if not math.isfinite(value):
                self._say(f"  the cost must be a finite number, got {number_text!r}.")
                return None
            if value < 0:
                self._say(f"  the cost is an integral of |e_P| and cannot be negative, got {value:g}.")
                return None
            return RealResult(kind="cost", cost=value, detail={"by": "operator", "entered": answer})
        if words and words[0].lower() == "cost":
            self._say(f"  'cost' needs one number after it, e.g. 'cost 12.5'; got {answer!r}.")
            return None
        path = Path(answer).expanduser()
        if not path.exists():
            self._say(
                f"  not understood: {answer!r} is not a number, not a command and no such file exists.\n"
                "  Give one of:\n" + RESULT_HELP.rstrip("\n")
            )
            return None
        return self._log_result(request, path)

    def _log_result(self, request: RealRequest, path: Path) -> RealResult | None:
        """The result from the trial's log file (costed by ``log_coster``), or None with a message."""
        if not path.is_file():
            self._say(f"  {path} is not a file.")
            return None
        try:
            cost, info = self.log_coster(path, request.plane)
        except MfgaitError as exc:
            self._say(f"  cannot use this log: {exc}")
            return None
        except (OSError, UnicodeDecodeError) as exc:
            self._say(f"  cannot read {path}: {exc}")
            return None
        if not math.isfinite(cost) or cost < 0:
            self._say(f"  the log gives an invalid cost ({cost!r}); not used.")
            return None
        if info.get("fell"):
            self._say("  the log says the robot fell: this is recorded as a fall.")
            return RealResult(kind="fall", cost=float(cost), log_path=str(path.resolve()), detail={"log": info})
        return RealResult(kind="cost", cost=float(cost), log_path=str(path.resolve()), detail={"log": info})

    def confirmation_text(self, request: RealRequest, result: RealResult) -> str:
        """What the operator confirms: the value the study will be told, from the same computation that tells it
        (``stored_value``), and whether it is clipped. Without ``stored_value`` (an evaluation, a calibration:
        their callers store cost + penalty as it is) the sum is shown unclipped."""
        if self.stored_value is None:
            if result.kind == "fall":
                return "a fall"
            total = result.cost + request.penalty
            src = f" from {result.log_path}" if result.log_path else ""
            return f"cost {result.cost:.4g}{src} + penalty {request.penalty:.4g} = {total:.4g}"
        value, attrs = self.stored_value(dict(request.params), result.cost, result.fell)
        jm = attrs.get("j_max")
        if result.kind == "fall":
            if attrs.get("clipped"):
                return f"a fall: stored cost J_max = {value:.4g}"
            return ("a fall (its cost is unknown: the fall model learns from it, the cost model leaves it out; "
                    f"J_max = {value:.4g} is stored for display only)")
        src = f" from {result.log_path}" if result.log_path else ""
        pen = float(attrs.get("penalty", request.penalty))
        total = result.cost + pen
        if attrs.get("clipped"):
            return f"cost {result.cost:.4g}{src} + penalty {pen:.4g} = {total:.4g}, clipped to J_max = {value:.4g}"
        text = f"cost {result.cost:.4g}{src} + penalty {pen:.4g} = {value:.4g}"
        if jm is not None and value > jm:
            text += f" (above J_max = {jm:.4g}; not clipped: with falls = \"constraint\" only a fall is J_max)"
        return text

    def _confirm(self, request: RealRequest, result: RealResult) -> bool | dict:
        text = self.confirmation_text(request, result)
        while True:
            answer = self._read(f"Store {text}? [Y/n] ")
            if isinstance(answer, dict):
                return answer
            answer = answer.lower()
            if answer in ("", "y", "yes"):
                return True
            if answer in ("n", "no"):
                self._say("  not stored; give the result again.")
                return False
            self._say(f"  please answer y or n, got {answer!r}.")


def _isatty(stream: TextIO) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


def _describe(answer: dict) -> str:
    act = answer.get("action")
    if act == "approve" and answer.get("params"):
        return "approve with edited gains " + ", ".join(f"{k}={v:g}" for k, v in answer["params"].items())
    if act == "cost":
        return f"cost {answer['cost']:g}"
    if act == "log":
        return f"log file {answer['path']}"
    return str(act)


def _parse_number(text: str) -> float | None:
    try:
        return float(text)
    except ValueError:
        return None


def budget_text(fb: dict) -> str:
    """The fall budget before a real trial, in words (``fb``: :meth:`mfgait.bo.fall_budget.BudgetState.to_dict`)."""
    txt = (f"fall budget: {fb['spent']:.2f} of {fb['budget']:g} expected falls spent, {fb['remaining']:.2f} left "
           f"for {fb['left']} real trials")
    if fb.get("surprise"):
        txt += f" (of it {fb['surprise']:.2f} for falls the model did not predict)"
    if fb.get("exhausted"):
        txt += f"; spent: real trials only where P(fall) <= {fb['p_certain']:.4f}"
    return txt


def fmt_band(band: tuple[float, float, float]) -> str:
    """A predicted cost as its median and central 90 % band."""
    median, lo, hi = band
    return f"{median:.4g} (90 % band {lo:.4g} to {hi:.4g})"


def _fmt_pred(pred: tuple[float, float] | None, band: tuple[float, float, float] | None = None) -> str:
    if band is not None:
        return fmt_band(band)
    if pred is None:
        return "n/a (no model prediction)"
    mean, std = pred
    return f"{mean:.4g} +- {std:.3g}"
