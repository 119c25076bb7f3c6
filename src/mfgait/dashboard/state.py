"""The study's state and its trial table as JSON values, read through :class:`mfgait.study.Study` only.

``study_state`` is what ``GET /api/study`` returns: settings, evaluations per source and state, the cost
used of the budget, the stop rule's state (raw and filtered KLD (5.14), (5.15) against eps), the time
per evaluation, the last recommendation, the best observed real trial (``best_real``: never one in which the
robot fell, :meth:`mfgait.study.Study.best_real`) and the pending trials with their operator channel.
``trial_rows`` is ``GET /api/trials``: one row per trial.
"""

from __future__ import annotations

import math
from datetime import UTC, datetime
from typing import Any

from mfgait.jsonsafe import to_jsonable
from mfgait.study import Study, Trial, TrialState, info_keys
from mfgait.study.channel import KEY as CHANNEL_KEY


def _num(v: Any) -> float | None:
    if isinstance(v, bool) or not isinstance(v, int | float):
        return None
    return float(v) if math.isfinite(float(v)) else None


def fell(t: Trial) -> bool | None:
    """Whether the robot fell: a real trial's ``fell``, a simulated one's ``falls`` > 0 (None: unknown)."""
    a = t.user_attrs
    if "fell" in a:
        return bool(a["fell"])
    if "falls" in a:
        return int(a["falls"]) > 0
    return None


def p_fall(t: Trial) -> float | None:
    """The fall model's probability at the trial's point, when the proposal stored one."""
    for where in (t.info, t.info.get("fall") if isinstance(t.info.get("fall"), dict) else {}):
        if _num(where.get("p_fall")) is not None:
            return _num(where["p_fall"])
    return None


def trial_row(t: Trial) -> dict[str, Any]:
    a = t.user_attrs
    return to_jsonable({
        "number": t.number,
        "source": t.source,
        "state": t.state,
        "origin": t.origin,
        "params": t.params,
        "value": t.value,
        "fell": fell(t),
        "falls": a.get("falls"),
        "reason": t.reason,
        "log_path": a.get("log_path"),
        "notes": a.get("notes", []),
        "seconds": _num(a.get("seconds")),
        "p_fall": p_fall(t),
        "kld_raw": _num(t.info.get(info_keys.KLD_RAW)),
        "kld_filtered": _num(t.info.get(info_keys.KLD_FILTERED)),
        "created": t.datetime_created,
        "finished": t.datetime_complete,
    })


def trial_rows(study: Study) -> list[dict[str, Any]]:
    return [trial_row(t) for t in study.trials]


def _timing(trials: list[Trial], source: str) -> dict[str, Any]:
    secs = [float(t.user_attrs["seconds"]) for t in trials
            if t.source == source and t.state == TrialState.COMPLETE and _num(t.user_attrs.get("seconds")) is not None]
    props = [float(t.info[info_keys.SECONDS_PROPOSE]) for t in trials
             if t.source == source and _num(t.info.get(info_keys.SECONDS_PROPOSE)) is not None]
    return {"n": len(secs), "mean": sum(secs) / len(secs) if secs else None, "last": secs[-1] if secs else None,
            "propose_mean": sum(props) / len(props) if props else None}


def study_state(study: Study) -> dict[str, Any]:
    """The ``GET /api/study`` document (see the module docstring)."""
    trials = study.trials
    done = [t for t in trials if t.state == TrialState.COMPLETE]
    counts = {s: {st: 0 for st in TrialState.ALL} for s in study.sources}
    for t in trials:
        counts.setdefault(t.source, {st: 0 for st in TrialState.ALL})[t.state] += 1
    stop = study.stop.to_dict()
    kld = [{"number": t.number, "raw": _num(t.info.get(info_keys.KLD_RAW)),
            "filtered": _num(t.info.get(info_keys.KLD_FILTERED))}
           for t in trials
           if t.info.get(info_keys.KLD_RAW) is not None or t.info.get(info_keys.KLD_FILTERED) is not None]
    last_rec = None
    for t in reversed(trials):
        if isinstance(t.info.get(info_keys.RECOMMENDATION), dict):
            last_rec = {"after_trials": t.info.get(info_keys.N_HISTORY), "at_trial": t.number,
                        **t.info[info_keys.RECOMMENDATION]}
            # the best observed real trial of that history, never a fall (also for records stored before falls
            # were left out of it)
            then = study.best_real([d for d in done if d.number < t.number])
            last_rec.update(best_observed_x=None if then is None else then.x.tolist(),
                            best_observed_y=None if then is None else then.value)
            if p_fall(t) is not None and "p_fall" not in last_rec:
                last_rec["proposal_p_fall"] = p_fall(t)
            break
    pending = []
    for t in trials:
        if t.state in TrialState.OPEN:
            row = trial_row(t)
            row["operator"] = t.user_attrs.get(CHANNEL_KEY)
            row["proposal"] = {k: t.info.get(k) for k in ("acq", "dH", "dH_selected", "p_fall") if k in t.info}
            pending.append(row)
    eps = stop.get("eps_kld")
    best = study.best_real(done)
    return to_jsonable({
        "name": study.name,
        "path": str(study.path),
        "method": study.method,
        "seed": study.seed,
        "created": study.created,
        "params": [{"name": n, "low": float(lo), "high": float(hi)}
                   for n, (lo, hi) in zip(study.param_names, study.bounds.tolist(), strict=True)],
        "sources": dict(study.sources),
        "counts": counts,
        "n_trials": len(trials),
        "n_complete": len(done),
        "n_real": sum(1 for t in done if t.source == "real"),
        "cost_used": study.total_cost(),
        "budget": {"max_cost": stop.get("max_cost"), "max_real": stop.get("max_real"),
                   "max_iter": stop.get("max_iter")},
        "stop": stop,
        "stop_reason": study.stop_reason,
        "kld": {"eps": eps, "last_raw": kld[-1]["raw"] if kld else None,
                "last_filtered": study.last_kld_filtered(), "series": kld},
        "timing": {s: _timing(trials, s) for s in study.sources},
        "recommendation": last_rec,
        "best_real": None if best is None else {"number": best.number, "value": best.value, "params": best.params},
        "pending": pending,
        "now": datetime.now(UTC).isoformat(timespec="seconds"),
    })
