"""A study's history as the optimizer sees it: the cost data, the fall data and the filtered KLD, from trials.

Plain functions of a list of :class:`~mfgait.study.trial.Trial` (no storage, no study object), shared by the
proposals of :class:`mfgait.study.Study` and the snapshots of :mod:`mfgait.study.model_view`, so that a view
splits a history exactly as the proposal made at that moment did.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from mfgait.bo import FallData
from mfgait.bo.choices import FALL_MODES
from mfgait.bo.fall_budget import BudgetState
from mfgait.bo.fall_budget import state as budget_state
from mfgait.study import info_keys
from mfgait.study.trial import Trial


def fall_mode(options: Mapping[str, Any]) -> str:
    """``options["falls"]``: ``"constraint"`` (falls are a learned constraint, a fallen trial's cost is unknown)
    or ``"clip"`` (every told value is a cost, the thesis; also every study without the option)."""
    mode = options.get("falls", "clip")
    return mode if mode in FALL_MODES else "clip"


def fall_outcome(t: Trial) -> tuple[int, int] | None:
    """``(k, n)``: k of the trial's n runs fell, from its user_attrs (``falls`` with ``n_runs`` or ``runs`` for
    an averaged simulation, ``fell`` for a single trial), or None when the trial says nothing about falls."""
    ua = t.user_attrs
    if "falls" in ua and ua.get("falls") is not None:
        n = ua.get("n_runs")
        if n is None and isinstance(ua.get("runs"), list):
            n = len(ua["runs"])
        if n is not None and int(n) >= 1:
            return min(int(ua["falls"]), int(n)), int(n)
    if "fell" in ua and ua.get("fell") is not None:
        return int(bool(ua["fell"])), 1
    return None


def probe_outcome(t: Trial) -> tuple[int, int] | None:
    """``(k, n)``: k of the simulated trial's n robustness probes fell (``probe_falls`` of ``probe_n``), or None."""
    ua = t.user_attrs
    if t.source != "sim" or ua.get("probe_falls") is None or not ua.get("probe_n"):
        return None
    n = int(ua["probe_n"])
    return min(int(ua["probe_falls"]), n), n


def is_declined(t: Trial) -> bool:
    """A real trial the operator skipped before running it (``user_attrs["declined"]``, a failed trial): the
    operator judged the gains unsafe or impossible, which the model counts as a real fall (:func:`model_data`)."""
    return t.source == "real" and t.state == "fail" and t.user_attrs.get("declined") is True


def declined_at(trials: Sequence[Trial], moment: str | None = None) -> list[Trial]:
    """The declined real trials (:func:`is_declined`) of ``trials`` finished before ``moment`` (all if None)."""
    return [t for t in trials if is_declined(t) and (moment is None or (t.datetime_complete or "") < moment)]


def has_cost(t: Trial) -> bool:
    """Whether a complete trial enters the cost data in ``constraint`` mode (not when all its runs fell)."""
    o = fall_outcome(t)
    return o is None or o[0] < o[1]


def model_data(done: Sequence[Trial], d: int, mode: str, declined: Sequence[Trial] = ()
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, FallData | None]:
    """(X, delta, y) of the cost model and the fall data of the complete trials ``done`` (d parameters).

    ``clip`` mode: every complete trial with its told value, no fall data (the thesis). ``constraint``
    mode: a trial whose runs all fell (a fallen real trial, a simulation batch with k = n) has an unknown
    cost and is left out of (X, delta, y); every trial with a fall outcome (:func:`fall_outcome`) enters
    the fall data; a partly fallen simulation batch enters both (its told value is the cost of the runs
    that did not fall, see ``mfgait.experiment.costing``); the robustness probes of simulated trials
    (:func:`probe_outcome`) are the fall data's ``probe``.

    ``declined``: real trials the operator skipped before running them (:func:`is_declined`), counted as a real
    fall there: in ``constraint`` mode a real fall outcome (1 of 1) of the fall model, so the real queries keep
    off that neighbourhood as off a fall; in ``clip`` mode, which has no fall model, a real cost J_max (the
    thesis's value of a fall, 5.11/5.12, stored with the skip as ``j_max``), which makes the neighbourhood
    expensive for the real source. A study without declined trials is split exactly as before."""
    keep = cost_trials(done, mode, declined)
    if mode != "constraint":
        outs = []
    else:
        pairs = [(t, fall_outcome(t)) for t in done]
        outs = [(t, o) for t, o in pairs if o is not None] + [(t, (1, 1)) for t in declined]
    X = np.array([t.x for t in keep], dtype=float).reshape(-1, d)
    delta = np.array([t.delta for t in keep], dtype=int)
    y = np.array([float(t.user_attrs["j_max"]) if is_declined(t) else t.value for t in keep], dtype=float)
    if mode != "constraint":
        return X, delta, y, None
    probes = [(t, o) for t in done if (o := probe_outcome(t)) is not None]
    probe = None
    if probes:
        probe = FallData(np.array([t.x for t, _ in probes], dtype=float).reshape(-1, d), np.zeros(len(probes)),
                         np.array([o[0] for _, o in probes], dtype=float),
                         np.array([o[1] for _, o in probes], dtype=float))
    falls = FallData(np.array([t.x for t, _ in outs], dtype=float).reshape(-1, d),
                     np.array([t.delta for t, _ in outs], dtype=int),
                     np.array([o[0] for _, o in outs], dtype=float), np.array([o[1] for _, o in outs], dtype=float),
                     probe)
    return X, delta, y, falls


def offsets_protocol(options: Mapping[str, Any]) -> tuple[tuple[str, ...], tuple[float, ...]] | None:
    """``options["disturbance_class"]`` as (classes, weights), or None when the study has none (the cost
    model then does not take the disturbance class as an input)."""
    o = options.get("disturbance_class")
    if not isinstance(o, Mapping) or not o.get("classes"):
        return None
    classes = tuple(str(c) for c in o["classes"])
    weights = o.get("weights") or [1.0] * len(classes)
    return classes, tuple(float(w) for w in weights)


def cost_trials(done: Sequence[Trial], mode: str, declined: Sequence[Trial] = ()) -> list[Trial]:
    """The trials of the cost data (X, delta, y) of :func:`model_data`, in its order: in ``clip`` mode every
    complete trial and the declined ones that stored a J_max; in ``constraint`` mode those whose cost is known
    (not every run fell)."""
    if mode != "constraint":
        return list(done) + [t for t in declined if isinstance(t.user_attrs.get("j_max"), int | float)]
    return [t for t in done if (o := fall_outcome(t)) is None or o[0] < o[1]]


def trial_classes(t: Trial, mode: str) -> list[str]:
    """The disturbance classes (``[protocol]``) of the runs that make up trial ``t``'s told cost: a simulated
    batch's runs (in ``constraint`` mode those that did not fall), a real trial's one disturbance (the one its
    request asked for); [] when the trial stored none (the flat protocol, a declined trial)."""
    ua = t.user_attrs
    if isinstance(ua.get("runs"), list):
        runs = [r for r in ua["runs"] if isinstance(r, Mapping)]
        if mode == "constraint":
            runs = [r for r in runs if not r.get("fell")]
        names = [((r.get("extra") or {}).get("disturbance") or {}).get("name") for r in runs]
        return [str(n) for n in names if n is not None]
    detail = ua.get("detail")
    if isinstance(detail, Mapping):
        d = detail.get("disturbance")
        if not isinstance(d, Mapping):
            d = ((detail.get("trial") or {}).get("extra") or {}).get("disturbance")
        if isinstance(d, Mapping) and d.get("name") is not None:
            return [str(d["name"])]
    return []


def disturbance_covariates(trials: Sequence[Trial], mode: str, classes: Sequence[str], weights: Sequence[float]
                           ) -> np.ndarray:
    """Per trial and protocol class: the share of the trial's costed runs that drew the class, minus the
    class's protocol weight (weights normalized), the covariates of :mod:`mfgait.bo.covariate_offsets` (0: the
    protocol's expected cost). A trial with no class stored, or only classes outside the protocol, gets 0."""
    w = np.asarray(weights, dtype=float)
    w = w / w.sum()
    index = {c: i for i, c in enumerate(classes)}
    C = np.zeros((len(trials), len(classes)))
    for row, t in enumerate(trials):
        names = [n for n in trial_classes(t, mode) if n in index]
        if names:
            for n in names:
                C[row, index[n]] += 1.0 / len(names)
            C[row] -= w
    return C


def cost_covariates(protocol: tuple[Sequence[str], Sequence[float]] | None, done: Sequence[Trial], mode: str,
                    declined: Sequence[Trial] = ()) -> np.ndarray | None:
    """The covariates of the cost data of :func:`model_data` (its rows, in its order) under ``protocol``
    ((classes, weights), :func:`offsets_protocol`; :func:`disturbance_covariates`), None without one."""
    if protocol is None:
        return None
    return disturbance_covariates(cost_trials(done, mode, declined), mode, *protocol)


def study_covariates(options: Mapping[str, Any], done: Sequence[Trial], mode: str, declined: Sequence[Trial] = ()
                     ) -> np.ndarray | None:
    """:func:`cost_covariates` when the study's option ``disturbance_class`` makes the cost model take each
    trial's disturbance class as an input (:mod:`mfgait.bo.covariate_offsets`); None without it."""
    return cost_covariates(offsets_protocol(options), done, mode, declined)


def fall_budget_state(options: Mapping[str, Any], done: Sequence[Trial], max_real: int | None) -> BudgetState | None:
    """The fall budget's state (:mod:`mfgait.bo.fall_budget`) after the complete trials ``done``, or None when
    the study has no budget (option ``fall_budget``; the fall constraint only).

    Spent: the stored ``p_fall`` of the real trials proposed under the fall constraint, plus the falls'
    surprise; real trials left: ``max_real`` of the stop rule minus the real trials made (without
    ``max_real``: the budget's default horizon)."""
    b = options.get("fall_budget")
    if b is None or options.get("falls") != "constraint":
        return None
    real = [t for t in done if t.source == "real" and t.info.get(info_keys.P_FALL) is not None]
    n_real = sum(1 for t in done if t.source == "real")
    left = None if max_real is None else max(0, int(max_real) - n_real)
    return budget_state(float(b), [float(t.info[info_keys.P_FALL]) for t in real],
                        [bool(t.user_attrs.get("fell")) for t in real], left, max_real)


def last_kld_filtered(done: Sequence[Trial]) -> float | None:
    """The filtered KLD (5.14), (5.15) stored by the newest of the complete trials ``done`` that has one."""
    for t in reversed(done):
        if t.info.get(info_keys.KLD_FILTERED) is not None:
            return float(t.info[info_keys.KLD_FILTERED])
    return None
