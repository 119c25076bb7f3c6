"""The evaluation of Sec. 6.2.3 end to end: set up from a study or gains, run the trials, write results.

:func:`setup_from_config_dict` reads what a study stores of its experiment config (``options["config"]``,
written by ``mfgait learn``) or a loaded config; :func:`run_evaluation` runs the trials and
:func:`write_results` writes ``evaluation.json`` and the figures.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from mfgait.cost.penalty import Penalty
from mfgait.errors import ConfigError
from mfgait.jsonsafe import to_jsonable
from mfgait.report import eval_figures as EF
from mfgait.report.eval_run import EvalSetup, plan_jobs, run_jobs
from mfgait.report.evaluation import PLANE_ANGLE, EvalTrace, group_stats, improvement, mean_abs_deviation
from mfgait.report.figures import THESIS_PENALTY
from mfgait.report.robustness import format_suite, suite_html
from mfgait.sim.protocol import TrialConfig


def gait_default_gains() -> dict[str, float]:
    """The gait's hand-tuned default gains, if the gait layer defines them."""
    for modname in ("mfgait.gait.feedback", "mfgait.gait", "mfgait.sim"):
        try:
            mod = __import__(modname, fromlist=["_"])
        except ImportError:
            continue
        for attr in ("DEFAULT_GAINS", "default_gains"):
            v = getattr(mod, attr, None)
            if callable(v):
                v = v()
            if isinstance(v, dict):
                return {str(k): float(x) for k, x in v.items()}
    return {}


def config_facts(cfg: dict[str, Any] | None, world: str) -> dict[str, Any]:
    """Plane, fixed gains, penalty, protocol, world overrides and parameter defaults of a config dict."""
    facts: dict[str, Any] = {"plane": "sagittal", "fixed_gains": {}, "penalty": None, "defaults": {},
                             "trial_protocol": None,
                             "walk_in_place": TrialConfig.walk_in_place, "walk_forward": TrialConfig.walk_forward,
                             "overrides": {}}
    if not cfg:
        return facts
    facts["plane"] = cfg.get("plane", "sagittal")
    facts["fixed_gains"] = {str(k): float(v) for k, v in (cfg.get("fixed_gains") or {}).items()}
    cost = cfg.get("cost") or {}
    params = cfg.get("parameters") or []
    tmax = cost.get("theta_max")
    if tmax is None and params:
        tmax = [float(p["high"]) for p in params]
    if cost:
        facts["penalty"] = {"s": float(cost.get("s", Penalty.s)), "gamma": float(cost.get("gamma", Penalty.gamma)),
                            "lam": float(cost.get("lam", Penalty.lam)), "theta_max": tmax}
        facts["walk_in_place"] = float(cost.get("walk_in_place", TrialConfig.walk_in_place))
        facts["walk_forward"] = float(cost.get("walk_forward", TrialConfig.walk_forward))
    facts["defaults"] = {p["name"]: float(p["default"]) for p in params if p.get("default") is not None}
    prot = cfg.get("protocol") or {}
    facts["trial_protocol"] = dict(prot) if prot.get("disturbances") else None
    section = "real" if world == "proxy" else "sim"
    facts["overrides"] = dict((cfg.get(section) or {}).get("world") or {})
    return facts


def resolve_defaults(names: list[str], config_defaults: dict[str, float], given: dict[str, float]) -> dict[str, float]:
    """Default values of the learned gains: given on the command line, else the config's, else the gait's."""
    gait = gait_default_gains()
    out = {}
    missing = []
    for n in names:
        if n in given:
            out[n] = given[n]
        elif n in config_defaults:
            out[n] = config_defaults[n]
        elif n in gait:
            out[n] = gait[n]
        else:
            missing.append(n)
    if missing:
        raise ConfigError(
            f"no default value for {', '.join(missing)} (not in the config's [parameters] defaults nor the gait's "
            f"default gains); give them with --default NAME=VALUE"
        )
    return out


def penalty_setup(facts_penalty: dict | None, names: list[str]) -> tuple[dict[str, Any], str]:
    if facts_penalty:
        p = dict(facts_penalty)
        if p.get("theta_max") is None:
            p["theta_max"] = [THESIS_PENALTY["theta_max"]] * len(names)
        return p, "the study's configuration"
    p = dict(THESIS_PENALTY)
    p["theta_max"] = [THESIS_PENALTY["theta_max"]] * len(names)
    return p, "thesis defaults (s 7.5, gamma 6, lambda 0.75, theta_max 4 per gain)"


def _paired(traces: list[EvalTrace], test: str, n: int | None = None) -> dict[str, list[EvalTrace]]:
    out: dict[str, list[EvalTrace]] = {"optimized": [], "default": []}
    for tr in traces:
        if tr.test == test:
            out[tr.group].append(tr)
    if n is not None:  # the trials shown as time series (a real trial told only a cost has none)
        out = {g: [tr for tr in v if len(tr.t) > 1][:n] for g, v in out.items()}
    return out


def summarize_traces(setup: EvalSetup, traces: list[EvalTrace]) -> dict[str, Any]:
    """All numbers of the evaluation (JSON-able)."""
    std = _paired(traces, "standard")
    stats = {g: group_stats(v) for g, v in std.items()}
    res: dict[str, Any] = {
        "setup": {k: v for k, v in setup.__dict__.items()},
        "standard": {g: s.to_dict() for g, s in stats.items()},
        "improvement_percent": {
            "with_penalty": improvement(stats["default"].mean_cost, stats["optimized"].mean_cost),
            "without_penalty": improvement(stats["default"].mean_integral, stats["optimized"].mean_integral),
        },
    }
    shown = _paired(traces, "standard", setup.traces)
    res["mean_abs_deviation_integral"] = {}
    for g, v in shown.items():
        if v:
            _, _, D = mean_abs_deviation(v)
            res["mean_abs_deviation_integral"][g] = float(D[-1])
    for test in ("long", "obstacle"):
        grp = _paired(traces, test)
        res[test] = {g: {"falls": int(sum(t.fell for t in v)), "trials": [t.summary() for t in v],
                         "mean_integral": float(np.nanmean([t.integral for t in v])) if v and any(
                             np.isfinite(t.integral) for t in v) else None}
                     for g, v in grp.items()}
    if setup.suite:
        res["suite"] = suite_summary(setup, traces)
    res["trials"] = [tr.summary() for tr in traces]
    return res


def suite_summary(setup: EvalSetup, traces: list[EvalTrace]) -> dict[str, Any]:
    """Per suite class and gain set: falls, recoveries, time to recover, deviation integral
    (:mod:`mfgait.report.robustness`)."""
    from mfgait.report.eval_run import SUITE_PREFIX, SUITE_SEED_STREAM
    from mfgait.report.robustness import class_stats
    from mfgait.sim.disturbance_classes import SUITE_CLASSES

    classes: dict[str, Any] = {}
    for name in setup.suite:
        per = {}
        for g, v in _paired(traces, SUITE_PREFIX + name).items():
            per[g] = class_stats([{**tr.extra, "fell": tr.fell} for tr in v],
                                 recovery=SUITE_CLASSES[name].onset_kind != "forward").to_dict()
        classes[name] = per
    return {"trials": setup.suite_trials, "seed": setup.seed + SUITE_SEED_STREAM, "classes": classes}


def write_results(out: Path, setup: EvalSetup, traces: list[EvalTrace]) -> dict[str, Any]:
    """Write ``evaluation.json`` and the figures into ``out``; return the results."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    res = summarize_traces(setup, traces)
    angle = PLANE_ANGLE[setup.plane]
    figs: dict[str, Path] = {}
    standard = _paired(traces, "standard")
    stats = {g: group_stats(v) for g, v in standard.items()}
    figs["costs"] = EF.fig_costs(out / "eval_costs.png", stats, f"{setup.plane} cost", standard)
    shown = _paired(traces, "standard", setup.traces)
    if shown["optimized"] or shown["default"]:
        figs["deviations"] = EF.fig_deviations(
            out / "eval_deviations.png", shown, angle, f"Fused {angle} deviation over time ({setup.world} world)")
        figs["mean_abs"] = EF.fig_mean_abs(out / "eval_mean_abs.png", shown, angle)
    if shown["optimized"] and shown["default"]:
        figs["phase"] = EF.fig_phase(out / "eval_phase.png", {g: v[0] for g, v in shown.items()}, angle)
    long = _paired(traces, "long", len(traces))
    if long["optimized"] or long["default"]:
        figs["long"] = EF.fig_deviations(
            out / "eval_long.png", long, angle, f"{setup.long_duration:g} s trials: fused {angle} deviation")
    obst = {g: v[0] for g, v in _paired(traces, "obstacle", len(traces)).items() if v}
    if obst:
        figs["obstacle"] = EF.fig_obstacle(out / "eval_obstacle.png", obst, angle)
    res["figures"] = {k: p.name for k, p in figs.items()}
    res = to_jsonable(res, nonfinite_to_none=True)
    (out / "evaluation.json").write_text(json.dumps(res, indent=2))
    write_html(out / "index.html", res)
    return res


FIGURE_TITLES = {
    "costs": "Mean cost with and without the penalty (cf. Fig. 6.6 right)",
    "deviations": "Deviation over time, default (top) and optimized (bottom) (cf. Fig. 6.7)",
    "phase": "Phase plots of the deviation, optimized (left) and default (right) (cf. Fig. 6.8)",
    "mean_abs": "Mean absolute deviation and its integral (cf. Fig. 6.9)",
    "long": "Long trials (cf. Fig. 6.10)",
    "obstacle": "Obstacle disturbance test: time plot with the contact marker and phase plot (cf. Fig. 6.12)",
}


def write_html(path: Path, res: dict[str, Any]) -> Path:
    """A page with the cost table and the evaluation figures."""
    import html

    e = html.escape
    s = res["setup"]
    rows = "".join(
        f"<tr><td>{e(g)}</td><td>{e(', '.join(f'{n} = {s[g][n]:.4g}' for n in s['param_names']))}</td>"
        f"<td>{st['n']}</td><td>{st['falls']}</td><td>{_f(st['mean_cost'])} &plusmn; {_f(st['std_cost'])}</td>"
        f"<td>{_f(st['mean_integral'])} &plusmn; {_f(st['std_integral'])}</td><td>{_f(st['penalty'])}</td></tr>"
        for g, st in ((g, res["standard"][g]) for g in ("default", "optimized"))
    )
    imp = res["improvement_percent"]
    figs = "".join(
        f"<figure><h2>{e(FIGURE_TITLES.get(k, k))}</h2><img src='{e(v)}' alt='{e(k)}'></figure>"
        for k, v in res["figures"].items()
    )
    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>mfgait evaluation</title>
<style>body {{ font-family: sans-serif; max-width: 1200px; margin: 1em auto; padding: 0 1em; }}
table {{ border-collapse: collapse; }} th, td {{ border: 1px solid #ccc; padding: 3px 8px; }}
img {{ max-width: 100%; }}</style></head><body>
<h1>Evaluation of learned gains (thesis Sec. 6.2.3)</h1>
<p>{e(s['source'])}; {e(s['world'])} world, {e(s['plane'])} plane; {s['trials']} trials per gain set on paired seeds
from {s['seed']}; penalty: {e(s['penalty_origin'])}.</p>
<table><tr><th>gains</th><th>values</th><th>trials</th><th>falls</th><th>cost (mean &plusmn; std)</th>
<th>without penalty</th><th>penalty</th></tr>{rows}</table>
<p>Improvement of the optimized over the default gains: {_p(imp['with_penalty'])} with the penalty,
{_p(imp['without_penalty'])} without.</p>
{suite_html(res["suite"]) if res.get("suite") else ""}
{figs}
</body></html>
"""
    path.write_text(page, encoding="utf-8")
    return path


def _f(v: float | None) -> str:
    return "-" if v is None else f"{v:.4g}"


def _p(v: float | None) -> str:
    return "-" if v is None else f"{v:.1f}%"


def run_evaluation(setup: EvalSetup, out: Path, workers: int = 1, progress=None) -> dict[str, Any]:
    """Run every trial of the evaluation and write its results."""
    traces = run_jobs(setup, plan_jobs(setup), workers=workers, progress=progress)
    return write_results(out, setup, traces)


def format_table(res: dict[str, Any]) -> str:
    """The evaluation's cost table as text."""
    lines = [f"{'gains':<12} {'n':>3} {'falls':>5} {'cost mean':>10} {'std':>8} {'no-penalty mean':>16} {'std':>8}"]
    for g in ("default", "optimized"):
        s = res["standard"][g]

        def f(v):
            return "-" if v is None else f"{v:.3f}"

        lines.append(f"{g:<12} {s['n']:>3} {s['falls']:>5} {f(s['mean_cost']):>10} {f(s['std_cost']):>8} "
                     f"{f(s['mean_integral']):>16} {f(s['std_integral']):>8}")
    imp = res["improvement_percent"]

    def p(v):
        return "-" if v is None else f"{v:.1f}%"

    lines.append(f"improvement of optimized over default: {p(imp['with_penalty'])} with penalty, "
                 f"{p(imp['without_penalty'])} without")
    for test in ("long", "obstacle"):
        if test in res and any(res[test][g]["trials"] for g in res[test]):
            lines.append(f"{test} trials: falls " + ", ".join(f"{g} {res[test][g]['falls']}/"
                                                                f"{len(res[test][g]['trials'])}" for g in res[test]))
    if res.get("suite"):
        lines.append(format_suite(res["suite"]))
    return "\n".join(lines)
