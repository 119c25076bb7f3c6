"""Build a study report: figures, ``summary.json`` and ``index.html`` in one directory.

:func:`build_report` works on a study in progress and on an empty one: figures that need data say so in the
image instead of failing, and the page tells how many trials there are.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mfgait.jsonsafe import to_jsonable
from mfgait.report import figures as F
from mfgait.report.data import StudyData
from mfgait.report.html import write_index
from mfgait.report.posterior import posterior_snapshot, snapshot_iterations
from mfgait.report.series import cumulative_counts, kld_series, summarize
from mfgait.study import info_keys

MIN_FOR_SURFACES = 1


@dataclass
class Report:
    out: Path
    figures: dict[str, Path] = field(default_factory=dict)
    summary: dict = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)


def study_recommendation(data: StudyData) -> dict | None:
    """The study's recommendation.

    For a loaded study this is :meth:`mfgait.study.Study.recommend` (what its next ``ask`` would store: the
    optimizer's own models, with the fall constraint in ``constraint`` mode). Random Search returns its best
    real point (Algorithm 1) among the trials that did not fall. When the study's own models find no point
    safe enough now (a recomputed recommendation without ``x``, e.g. after a real fall), there is none: an
    older stored one is what the models no longer accept, and must not be shown or evaluated as the study's.
    Only without a recomputed one (data built by hand): the recommendation stored with the newest trial that
    has one. It is never recomputed here with another model than the optimizer's.
    """
    now = data.extra.get("recommendation_now")
    if isinstance(now, dict) and now.get("x") is not None:
        return dict(now, origin="recomputed by the study from all complete trials")
    if isinstance(now, dict) and data.method != "random":
        return None
    if data.method == "random":
        best = summarize(data).best_real  # never a trial in which the robot fell
        if best is None:
            return None
        x = [float(best["params"][n]) for n in data.param_names]
        return {"x": x, "mean": None, "std": None, "best_observed_x": x, "best_observed_y": float(best["cost"]),
                "origin": f"best real trial without a fall, #{best['number']} (Random Search)"}
    for t in sorted(data.trials, key=lambda t: t.number, reverse=True):
        stored = t.info.get(info_keys.RECOMMENDATION)
        if isinstance(stored, dict) and stored.get("x") is not None:
            return dict(stored, origin=f"stored with trial {t.number}")
    return None


def build_report(
    data: StudyData,
    out: str | Path,
    snapshots: int = 5,
    kld_threshold: float | None = None,
    resolution: int = 35,
    progress=None,
) -> Report:
    """Write every figure of the report, ``summary.json`` and ``index.html`` into ``out``."""
    say = progress or (lambda msg: print(msg, file=sys.stderr))
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rep = Report(out=out)
    n_done = len(data.complete())
    if n_done < 3:
        rep.notes.append(
            f"The study has {len(data.trials)} trial(s), {n_done} complete: the figures are mostly empty so far."
        )

    rec = study_recommendation(data)
    summary = summarize(data, rec)
    series = kld_series(data, kld_threshold)
    counts = cumulative_counts(data.trials)

    say("report: penalty, KLD, evaluations, costs")
    pen, origin = F.penalty_params(data)
    rep.figures["penalty"] = F.fig_penalty(out / "penalty.png", pen, origin, data, rec.get("x") if rec else None)
    rep.figures["kld"] = F.fig_kld(out / "kld.png", series)
    rep.figures["evaluations"] = F.fig_evaluations(out / "evaluations.png", counts)
    rep.figures["costs"] = F.fig_costs(out / "costs.png", data)
    if data.dim == 2 and n_done >= MIN_FOR_SURFACES and data.model_after is None:
        rep.notes.append("The report data has no study file: no GP posterior surfaces.")
    elif data.dim == 2 and n_done >= MIN_FOR_SURFACES:
        iters = snapshot_iterations(n_done, snapshots)
        say(f"report: GP posterior at iterations {iters}")
        snaps = [posterior_snapshot(data, k, resolution) for k in iters]
        rep.figures["posterior_sequence"] = F.fig_posterior_sequence(out / "posterior_sequence.png", data, snaps)
        rep.figures["posterior_final"] = F.fig_posterior_final(out / "posterior_final.png", data, snaps[-1])
    elif data.dim == 2:
        rep.notes.append("No complete trial yet: no GP posterior surfaces.")
    else:
        rep.notes.append(f"The study has {data.dim} parameters: GP posterior surfaces are drawn for 2D studies only.")
        if data.dim >= 3:
            rep.figures["queries"] = F.fig_queries_pairs(out / "queries.png", data, rec.get("x") if rec else None)

    rep.summary = to_jsonable(
        {
            "study": data.path,
            "method": data.method,
            "param_names": data.param_names,
            "bounds": np.asarray(data.bounds).tolist(),
            "costs": data.costs,
            **summary.to_dict(),
            "fall_budget": data.extra.get("fall_budget"),
            "kld": {
                "iterations": len(series.raw),
                "eps": series.eps,
                "min_iter": series.min_iter,
                "stop_iteration": series.stop_iteration,
                "stop_trial_number": series.stop_trial_number,
                "last_raw": float(series.raw[-1]) if len(series.raw) else None,
                "last_filtered": float(series.filtered[-1]) if len(series.filtered) else None,
            },
            "cumulative": {k: v.tolist() for k, v in counts.items()},
            "figures": {k: p.name for k, p in rep.figures.items()},
            "notes": rep.notes,
        }
    , nonfinite_to_none=True)
    (out / "summary.json").write_text(json.dumps(rep.summary, indent=2))
    write_index(out / "index.html", data, rep.summary, rep.figures)
    return rep
