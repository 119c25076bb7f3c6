"""The operator channel of a pending real trial: answers from another process (the dashboard) to the
operator backend of ``mfgait learn``, kept in the trial's ``user_attrs["operator"]``.

The backend *publishes* its phase (``proposed``: waiting for approve/edit/skip/abort; ``triggered``: the
trial is running, waiting for its result; ``done``: a result was taken) with what the operator must see
(the request). Anyone may then *post an answer*; an answer is validated against the phase and the study
(an edit must stay within the bounds, a cost must be a finite number >= 0) before it is stored, and the
backend polls for answers it has not consumed yet.

:class:`OperatorChannel` (a study's ``Study.channel``) is the channel on a study file: every publish and
answer is one read-modify-write of the trial's ``user_attrs`` inside one write transaction of the
:class:`~mfgait.study.storage.StudyStore`, so two processes never lose each other's update. The functions
below it are the rules, with no storage. :func:`add_note` appends an annotation the same way.

Stored layout::

    user_attrs["operator"] = {"phase": ..., "request": {...}, "note": str | None, "since": k,
                              "updated": iso-time, "answers": [{"action": ..., ..., "by": ..., "at": ...}]}

``since`` is the number of answers that existed when the backend last (re)published ``proposed``: older
answers belong to an earlier run of the trial (before a crash) and are never consumed again.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Mapping
from typing import Any

from mfgait.jsonsafe import to_jsonable
from mfgait.study.storage import StudyStore, encode
from mfgait.study.trial import StudyInputError, Trial, TrialState, now_iso

KEY = "operator"
PHASES = ("proposed", "triggered", "done")
ACTIONS: dict[str, tuple[str, ...]] = {
    "proposed": ("approve", "skip", "abort"),
    "triggered": ("cost", "fall", "log", "skip", "abort"),
    "done": (),
}
MAX_NOTE = 2000


class ChannelError(ValueError):
    """An answer or a published state is invalid (the caller wraps it into a StudyInputError)."""


Resolve = Callable[[Trial | int], Trial]


def _modify(store: StudyStore, trial: Trial, update: Callable[[str, dict], dict], open_only: bool) -> None:
    """``update(source, user_attrs)`` -> new user_attrs of ``trial``, in one write transaction; with
    ``open_only`` the trial must still be pending. A ChannelError becomes a StudyInputError naming the trial."""
    def step(state: str, source: str, attrs: dict) -> str:
        if open_only and state != TrialState.RUNNING:
            raise StudyInputError(f"{store.path}: trial {trial.number} is {state}, not pending; "
                                  "there is nothing to answer")
        try:
            new = update(source, attrs)
        except ChannelError as exc:
            raise StudyInputError(f"{store.path}: trial {trial.number}: {exc}") from None
        return encode(to_jsonable(new), "user_attrs", store.path)

    store.update_user_attrs(trial.number, step)


class OperatorChannel:
    """The operator channel of one study's pending real trials (the ``AnswerChannel`` of
    :class:`mfgait.robot.operator.OperatorConsole`). ``resolve`` gives the stored trial of a Trial or number
    (refusing another study's trial); ``check_params`` is the study's bounds check of an edit."""

    def __init__(self, store: StudyStore, resolve: Resolve, check_params: Callable[[Any], dict[str, float]]
                 ) -> None:
        self._store = store
        self._resolve = resolve
        self._check_params = check_params

    def publish(self, trial_or_number: Trial | int, phase: str, request: dict | None = None,
                note: str | None = None) -> Trial:
        """The operator backend's side: its phase for a pending real trial and what the operator is shown."""
        t = self._resolve(trial_or_number)

        def update(source: str, attrs: dict) -> dict:
            if source != "real":
                raise ChannelError("only a real trial has an operator")
            attrs[KEY] = publish(attrs.get(KEY), phase, request, note, now_iso())
            return attrs

        _modify(self._store, t, update, open_only=True)
        return self._resolve(t.number)

    def answer(self, trial_or_number: Trial | int, answer: Mapping[str, Any], by: str = "dashboard") -> dict:
        """Post an operator's answer for a pending real trial (validated against the backend's phase and the
        study's bounds; refused with StudyInputError otherwise). Returns the stored answer."""
        t = self._resolve(trial_or_number)
        stored: dict = {}

        def update(source: str, attrs: dict) -> dict:
            state = attrs.get(KEY)
            ans = check_answer(state, answer, self._check_params)
            ans.update({"by": str(by), "at": now_iso()})
            state["answers"] = [*state.get("answers", []), ans]
            stored.update(ans)
            return attrs

        _modify(self._store, t, update, open_only=True)
        return stored

    def answers(self, trial_or_number: Trial | int) -> list[dict]:
        """The answers posted since the backend last published ``proposed`` (what it has to consume)."""
        return new_answers(self._resolve(trial_or_number).user_attrs.get(KEY))


def add_note(store: StudyStore, trial: Trial, text: str, by: str) -> None:
    """Append a note (:func:`check_note`) to ``trial``'s ``user_attrs["notes"]``, in one write transaction."""
    def update(source: str, attrs: dict) -> dict:
        note = check_note(text)
        attrs["notes"] = [*attrs.get("notes", []), {"text": note, "by": str(by), "at": now_iso()}]
        return attrs

    _modify(store, trial, update, open_only=False)


def publish(state: Mapping[str, Any] | None, phase: str, request: Mapping[str, Any] | None, note: str | None,
            now: str) -> dict[str, Any]:
    """The channel after the backend publishes ``phase``; ``proposed`` starts a new exchange (``since``)."""
    if phase not in PHASES:
        raise ChannelError(f"unknown operator phase {phase!r}; phases are {', '.join(PHASES)}")
    out = dict(state or {})
    answers = list(out.get("answers") or [])
    out["answers"] = answers
    if phase == "proposed":
        out["since"] = len(answers)
    out.setdefault("since", 0)
    out["phase"] = phase
    if request is not None:
        out["request"] = dict(request)
    out["note"] = note
    out["updated"] = now
    return out


def new_answers(state: Mapping[str, Any] | None) -> list[dict[str, Any]]:
    """The answers posted since the backend last published ``proposed``, oldest first."""
    if not state:
        return []
    return list((state.get("answers") or [])[int(state.get("since", 0)):])


def check_answer(state: Mapping[str, Any] | None, answer: Any,
                 check_params: Callable[[Mapping[str, Any]], dict[str, float]]) -> dict[str, Any]:
    """A validated, normalized copy of ``answer`` for the channel's current phase (ChannelError otherwise).

    Actions: ``approve`` (optional ``params``: an edit, checked by ``check_params``, i.e. the study's own
    bounds check), ``skip``, ``abort``; after the trial: ``cost`` (``cost``: finite, >= 0: the integral of
    |e_P| without the penalty), ``fall``, ``log`` (``path``: the trial's log file, costed by the backend).
    """
    if not state or state.get("phase") not in PHASES:
        raise ChannelError("no operator backend is waiting for this trial (is `mfgait learn` running with "
                           "[real] backend = \"operator\"?)")
    if not isinstance(answer, Mapping):
        raise ChannelError(f"an answer must be a JSON object with an 'action', got {answer!r}")
    phase = state["phase"]
    action = answer.get("action")
    allowed = ACTIONS[phase]
    if action not in allowed:
        now = f"the trial is {phase}; allowed now: {', '.join(allowed)}" if allowed else "the result is taken"
        raise ChannelError(f"action {action!r} is not possible now ({now})")
    known = {"action", "params", "cost", "path", "comment"}
    extra = [k for k in answer if k not in known]
    if extra:
        raise ChannelError(f"unknown field {extra[0]!r} in the answer (fields: {', '.join(sorted(known))})")
    out: dict[str, Any] = {"action": action}
    if action == "approve" and answer.get("params") is not None:
        out["params"] = check_params(answer["params"])
    elif answer.get("params") is not None:
        raise ChannelError(f"'params' is only for approve (an edit), not for {action!r}")
    if action == "cost":
        c = answer.get("cost")
        if isinstance(c, bool) or not isinstance(c, numbers.Real) or not math.isfinite(float(c)):
            raise ChannelError(f"the cost must be a finite number, got {c!r}")
        if float(c) < 0:
            raise ChannelError(f"the cost is an integral of |e_P| and cannot be negative, got {float(c):g}")
        out["cost"] = float(c)
    elif answer.get("cost") is not None:
        raise ChannelError(f"'cost' is only for the action cost, not for {action!r}")
    if action == "log":
        p = answer.get("path")
        if not isinstance(p, str) or not p:
            raise ChannelError(f"action log needs 'path' (the trial's log file), got {p!r}")
        out["path"] = p
    comment = answer.get("comment")
    if comment is not None:
        if not isinstance(comment, str) or len(comment) > MAX_NOTE:
            raise ChannelError(f"'comment' must be a string of at most {MAX_NOTE} characters")
        out["comment"] = comment
    return out


def check_note(text: Any) -> str:
    """An annotation: a non-empty string of at most MAX_NOTE characters (stripped)."""
    if not isinstance(text, str) or not text.strip():
        raise ChannelError(f"a note must be a non-empty string, got {text!r}")
    text = text.strip()
    if len(text) > MAX_NOTE:
        raise ChannelError(f"a note may have at most {MAX_NOTE} characters, got {len(text)}")
    return text
