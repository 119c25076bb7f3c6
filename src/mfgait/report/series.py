"""Numbers derived from a study for the report: counts per source, KLD series and stop marker, running best.

Everything is a function of :class:`~mfgait.report.data.StudyData` alone, so the figures and the summary table
show exactly what the database holds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mfgait.bo.stopping import kld_filter
from mfgait.report.data import StudyData, TrialRecord
from mfgait.study import info_keys

SOURCES = ("sim", "real")


def cumulative_counts(trials: list[TrialRecord]) -> dict[str, np.ndarray]:
    """Cumulative number of complete evaluations per source after each complete trial (Fig. 6.6 left)."""
    done = [t for t in trials if t.is_complete]
    out = {}
    for s in SOURCES:
        out[s] = np.cumsum([1 if t.source == s else 0 for t in done]).astype(int)
    out["total"] = np.arange(1, len(done) + 1, dtype=int)
    return out


def state_counts(trials: list[TrialRecord]) -> dict[str, dict[str, int]]:
    """Number of trials per source and state, e.g. ``{"real": {"complete": 3, "fail": 1}}``."""
    out: dict[str, dict[str, int]] = {}
    for t in trials:
        out.setdefault(t.source, {}).setdefault(t.state, 0)
        out[t.source][t.state] += 1
    return out


def _raw_kld(info: dict) -> float | None:
    for key in ("kld_raw", "dH_selected"):
        v = info.get(key)
        if v is not None:
            try:
                f = float(v)
            except (TypeError, ValueError):
                continue
            if math.isfinite(f):
                return f
    return None


@dataclass
class KLDSeries:
    """Raw E[dH(theta_t)] and filtered KLD_t (5.14, 5.15) of the complete trials that carry a KLD value.

    ``iterations`` counts complete evaluations (sim and real) up to and including each such trial: the
    ``n_iter`` of :meth:`mfgait.bo.StopRule.check` as :meth:`mfgait.study.Study.should_stop` applies it.
    ``stop_iteration`` is the first of them with iteration >= min_iter and KLD_t < eps (None if never).
    """

    iterations: np.ndarray
    trial_numbers: np.ndarray
    sources: list[str]
    raw: np.ndarray
    filtered: np.ndarray
    eps: float | None
    min_iter: int
    stop_iteration: int | None
    stop_trial_number: int | None
    filtered_from_storage: bool


def kld_series(data: StudyData, eps: float | None = None) -> KLDSeries:
    """The KLD series of a study; ``eps`` overrides the study's threshold (to show where it would stop).

    The filtered values stored by the study are used when every trial has one; otherwise the filter (5.15)
    is applied here to the raw values with the stop rule's velocity v.
    """
    rule = data.stop_rule
    v = float(getattr(rule, "v", 0.9) if rule is not None else 0.9)
    min_iter = int(getattr(rule, "min_iter", 0) if rule is not None else 0)
    # the stop's wait for real experiments (StopRule.min_real) in a study with a real source
    has_real = "real" in (data.costs or {"real": 1.0})
    min_real = int(getattr(rule, "min_real", 0) if rule is not None else 0) if has_real else 0
    if eps is None and rule is not None:
        eps = getattr(rule, "eps_kld", None)
    rows = []
    n_real = 0
    for n_done, t in enumerate(data.complete(), start=1):
        n_real += t.source == "real"
        raw = _raw_kld(t.info)
        if raw is not None:
            rows.append((n_done, t.number, raw, t.info.get(info_keys.KLD_FILTERED), t.source, n_real))
    raw = np.array([r[2] for r in rows], dtype=float)
    stored = [r[3] for r in rows]
    from_storage = bool(rows) and all(s is not None for s in stored)
    if from_storage:
        filtered = np.array(stored, dtype=float)
    else:
        form = str(getattr(rule, "filter", "smooth") if rule is not None else "smooth")
        filtered = np.array(kld_filter(list(raw), v, form), dtype=float) if rows else np.zeros(0)
    iters = np.array([r[0] for r in rows], dtype=int)
    numbers = np.array([r[1] for r in rows], dtype=int)
    stop = stop_number = None
    if eps is not None:
        for i, num, f, nr in zip(iters, numbers, filtered, [r[5] for r in rows], strict=True):
            if i >= min_iter and nr >= min_real and f < eps:
                stop, stop_number = int(i), int(num)
                break
    return KLDSeries(
        iterations=iters,
        trial_numbers=numbers,
        sources=[r[4] for r in rows],
        raw=raw,
        filtered=filtered,
        eps=None if eps is None else float(eps),
        min_iter=min_iter,
        stop_iteration=stop,
        stop_trial_number=stop_number,
        filtered_from_storage=from_storage,
    )


def sim_falls(t: TrialRecord) -> tuple[int, int]:
    """(k, N): k of the N simulated runs of an averaged evaluation fell (user_attrs ``falls``, ``run_costs``)."""
    k = int(t.user_attrs.get("falls") or 0)
    runs = t.user_attrs.get("run_costs") or t.user_attrs.get("runs") or []
    return k, max(len(runs), k)


def trial_fell(t: TrialRecord) -> bool:
    """Whether a real trial's robot fell (user_attrs ``fell``; a sim standing in for real stores both)."""
    return bool(t.user_attrs.get("fell")) or (t.source == "real" and sim_falls(t)[0] > 0)


def running_best(trials: list[TrialRecord], source: str) -> tuple[np.ndarray, np.ndarray]:
    """(trial numbers, best cost so far) over the complete trials of ``source``; for the real source without the
    trials in which the robot fell (:func:`trial_fell`: a fall is never the best observed real trial)."""
    done = [t for t in trials if t.is_complete and t.source == source and not (source == "real" and trial_fell(t))]
    if not done:
        return np.zeros(0, dtype=int), np.zeros(0)
    nums = np.array([t.number for t in done], dtype=int)
    best = np.minimum.accumulate(np.array([t.cost for t in done], dtype=float))
    return nums, best


@dataclass
class Summary:
    """The numbers in the report's summary table."""

    n_trials: int
    per_source: dict[str, dict[str, int]]
    complete_per_source: dict[str, int]
    total_cost: float  # sum of u_i over complete evaluations (the study's cost budget measure)
    stop_reason: str | None
    recommendation: dict | None
    best_real: dict | None  # {"number", "cost", "params"}: the lowest-cost real trial that did not fall
    real_falls: int = 0  # real trials in which the robot fell (user_attrs "fell")
    sim_falls: int = 0  # simulated runs that fell, over all sim evaluations (user_attrs "falls")

    def to_dict(self) -> dict:
        return {
            "real_falls": self.real_falls,
            "sim_falls": self.sim_falls,
            "n_trials": self.n_trials,
            "per_source": self.per_source,
            "complete_per_source": self.complete_per_source,
            "total_cost": self.total_cost,
            "stop_reason": self.stop_reason,
            "recommendation": self.recommendation,
            "best_real": self.best_real,
        }


def latest_recommendation(data: StudyData) -> dict | None:
    """The recommendation stored with the latest trial that has one."""
    for t in sorted(data.trials, key=lambda t: t.number, reverse=True):
        rec = t.info.get(info_keys.RECOMMENDATION)
        if isinstance(rec, dict) and rec.get("x") is not None:
            return rec
    return None


def summarize(data: StudyData, recommendation: dict | None = None) -> Summary:
    """Summary of a study; ``recommendation`` (e.g. recomputed from the GP) wins over the stored one."""
    complete = {s: 0 for s in SOURCES}
    for t in data.trials:
        if t.is_complete:
            complete[t.source] = complete.get(t.source, 0) + 1
    total = float(sum(complete[s] * float(data.costs.get(s, 0.0)) for s in complete))
    real = [t for t in data.trials if t.is_complete and t.source == "real" and not trial_fell(t)]  # never a fall
    best = None
    if real:
        b = min(real, key=lambda t: (t.cost, t.number))
        best = {"number": b.number, "cost": b.cost, "params": dict(b.params)}
    real_falls = sum(1 for t in data.trials if t.source == "real" and t.user_attrs.get("fell"))
    sim_falls = sum(int(t.user_attrs.get("falls") or 0) for t in data.trials if t.source == "sim")
    return Summary(
        real_falls=real_falls,
        sim_falls=sim_falls,
        n_trials=len(data.trials),
        per_source=state_counts(data.trials),
        complete_per_source=complete,
        total_cost=total,
        stop_reason=data.stop_reason,
        recommendation=recommendation if recommendation is not None else latest_recommendation(data),
        best_real=best,
    )
