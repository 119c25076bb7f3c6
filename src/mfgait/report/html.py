"""The report's ``index.html``: a summary table, the figures with thesis-style captions, the trial list."""

from __future__ import annotations

import html
from pathlib import Path

from mfgait.report.data import StudyData, TrialRecord
from mfgait.report.series import sim_falls
from mfgait.study import info_keys

CAPTIONS = {
    "posterior_final": (
        "GP posterior after the last iteration (cf. Fig. 6.3)",
        "Real experiments red, simulations blue; purple surface: posterior mean of the real cost; grey mesh: "
        "lower bound mean - 2 std; green: the minimum estimate (recommendation). Right: the mean seen from above "
        "with posterior-std contours.",
    ),
    "posterior_sequence": (
        "GP posterior over iterations (cf. Fig. 6.4, 6.5)",
        "Top: the queries in parameter space over the current posterior mean, on one colour scale for all "
        "iterations. Middle: the posterior used by the optimizer (sim and real data). Bottom: the hypothetical "
        "posterior from the real experiments alone (the prior before the first one). The 3-D panels share one "
        "z range.",
    ),
    "queries": (
        "Queries in parameter space",
        "Pairwise projections of the evaluated parameters: simulations blue, real experiments red, the "
        "recommendation green.",
    ),
    "kld": (
        "Expected KL divergence (cf. Fig. 5.3)",
        "Raw E[dH] of each iteration, marked by the source it queried (sim blue, real red), and the saturated "
        "filter (5.14), (5.15); the dashed line is the threshold, the grey band the iterations before min_iter "
        "(no stop there) and the magenta line the iteration where the KLD criterion stops (or would stop).",
    ),
    "evaluations": ("Evaluations per source (cf. Fig. 6.6 left)", "Cumulative complete evaluations per source."),
    "costs": (
        "Cost of each trial",
        "Observed cost of each complete trial by source, with the best so far. Black x: a real trial whose robot "
        "fell (stored as J_max); black ring: a simulated evaluation in which k of its N runs fell (labelled k/N); "
        "dashed: J_max of a source; dotted: trials without a cost (failed, abandoned ...).",
    ),
    "penalty": ("Penalty function (cf. Fig. 5.2)", "The smooth penalty nu (5.6) against large parameter norms."),
}
ORDER = ["posterior_final", "posterior_sequence", "queries", "kld", "evaluations", "costs", "penalty"]


def _fmt(v, digits: int = 4) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.{digits}g}"
    if isinstance(v, list):
        return "[" + ", ".join(_fmt(x, digits) for x in v) + "]"
    return str(v)


def _params(names: list[str], x) -> str:
    if x is None:
        return "-"
    if isinstance(x, dict):
        x = [x[n] for n in names]
    return ", ".join(f"{n} = {float(v):.4g}" for n, v in zip(names, x, strict=True))


ORIGIN_NOTE = {"user": "point given by the user", "enqueued": "enqueued by the user"}


def fell_text(t: TrialRecord) -> str:
    """The fall flag of a trial: "yes"/"no" for a real trial, "k/N runs" for an averaged simulation, else "-"."""
    attrs = t.user_attrs
    if t.source == "sim" and ("falls" in attrs or "run_costs" in attrs):
        k, n = sim_falls(t)
        return f"{k}/{n} runs" if n else "-"
    if "fell" in attrs:
        return "yes" if attrs["fell"] else "no"
    if "falls" in attrs:
        k, n = sim_falls(t)
        return f"{k}/{n} runs" if n else "-"
    return "-"


def log_file(t: TrialRecord) -> str | None:
    """The log file a trial's cost was computed from, if the study stored one."""
    for key in ("log_path", "log_file", "log"):
        v = t.user_attrs.get(key)
        if isinstance(v, str) and v:
            return v
    return None


def trial_notes(t: TrialRecord) -> list[str]:
    """Why a trial is in its state and what else a reader should know: the study's reason (fail, abandoned,
    any other state that records one), a skip, a cost clipped to J_max, a re-run, a user-chosen point."""
    notes: list[str] = []
    if t.reason:
        notes.append(str(t.reason))
    attrs = t.user_attrs
    if attrs.get("skipped") and not any("skipped" in n for n in notes):
        notes.append("skipped by the operator")
    if t.state == "complete" and attrs.get("clipped") and not attrs.get("fell"):
        notes.append("cost clipped to J_max (5.12)")
    if attrs.get("rerun"):
        notes.append("re-run")
    if t.origin in ORIGIN_NOTE:
        notes.append(ORIGIN_NOTE[t.origin])
    if t.info.get(info_keys.NOTE):
        notes.append(str(t.info[info_keys.NOTE]))
    return notes


def trial_table(data: StudyData) -> str:
    """The trial list as an HTML table: number, source, state, cost, fell, log file, reason / notes, parameters.

    Each row carries the classes ``source-<source>`` and ``state-<state>``, so trials without a cost
    (failed, abandoned, excluded ...) are greyed by the page's style whatever their state is called."""
    e = html.escape
    rows = []
    for t in data.trials:
        log = log_file(t)
        log_cell = f"<code>{e(log)}</code>" if log else "-"
        notes = "; ".join(trial_notes(t)) or "-"
        rows.append(
            f"<tr class='source-{e(t.source)} state-{e(t.state)}'><td>{t.number}</td>"
            f"<td class='{e(t.source)}'>{e(t.source)}</td><td>{e(t.state)}</td><td>{e(_fmt(t.cost))}</td>"
            f"<td>{e(fell_text(t))}</td><td>{log_cell}</td><td>{e(notes)}</td>"
            f"<td>{e(_params(data.param_names, t.params))}</td></tr>"
        )
    head = ("<tr><th>#</th><th>source</th><th>state</th><th>cost</th><th>fell</th><th>log file</th>"
            "<th>reason / notes</th><th>parameters</th></tr>")
    return f"<table class='trials'>{head}{''.join(rows)}</table>"


def write_index(path: Path, data: StudyData, summary: dict, figures: dict[str, Path]) -> Path:
    """Write the HTML page tying the figures together."""
    e = html.escape
    names = data.param_names
    rows = _summary_rows(names, summary)
    notes = "".join(f"<p class='note'>{e(n)}</p>" for n in summary.get("notes", []))
    figs = []
    for key in ORDER:
        if key not in figures:
            continue
        title, cap = CAPTIONS[key]
        figs.append(
            f"<figure><h2>{e(title)}</h2><img src='{e(figures[key].name)}' alt='{e(title)}'>"
            f"<figcaption>{e(cap)}</figcaption></figure>"
        )
    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>mfgait report: {e(Path(data.path).name)}</title>
<style>
body {{ font-family: sans-serif; max-width: 1400px; margin: 1em auto; padding: 0 1em; }}
table {{ border-collapse: collapse; margin: 1em 0; }}
th, td {{ border: 1px solid #ccc; padding: 3px 8px; text-align: left; vertical-align: top; font-size: 0.9em; }}
img {{ max-width: 100%; }}
figure {{ margin: 2em 0; }}
figcaption {{ color: #444; font-size: 0.9em; }}
.note {{ background: #fff3cd; padding: 0.5em; }}
td.sim {{ color: #1f77b4; }} td.real {{ color: #d62728; }}
table.trials tr:not(.state-complete) td {{ color: #777; background: #f4f4f4; }}
</style></head><body>
<h1>mfgait study report</h1>
<p>Study <code>{e(data.path)}</code>, method <b>{e(data.method)}</b>, parameters {e(", ".join(names))}.</p>
{notes}
<table>{"".join(rows)}</table>
{"".join(figs)}
<h2>Trials</h2>
{trial_table(data)}
</body></html>
"""
    path = Path(path)
    path.write_text(page, encoding="utf-8")
    return path


def _summary_rows(names: list[str], summary: dict) -> list[str]:
    """The summary table's rows: trials and evaluations per source, falls, cost, stop reason, recommendation,
    best observed real trial, KLD."""
    e = html.escape
    rows = []
    per = summary.get("per_source", {})
    for src in sorted(per):
        states = ", ".join(f"{k} {v}" for k, v in sorted(per[src].items()))
        rows.append(f"<tr><th>trials: {e(src)}</th><td>{e(states)}</td></tr>")
    comp = summary.get("complete_per_source", {})
    rows.append(
        "<tr><th>complete evaluations</th><td>"
        + e(", ".join(f"{k} {v}" for k, v in comp.items()))
        + f" (total {sum(comp.values())})</td></tr>"
    )
    rows.append(
        f"<tr><th>falls</th><td>{summary.get('real_falls', 0)} real trial(s); {summary.get('sim_falls', 0)} "
        "simulated run(s)</td></tr>"
    )
    rows.append(f"<tr><th>total cost (sum of u_i)</th><td>{e(_fmt(summary.get('total_cost')))}</td></tr>")
    rows.append(f"<tr><th>stop reason</th><td>{e(summary.get('stop_reason') or 'not stopped (in progress)')}</td></tr>")
    fb = summary.get("fall_budget")
    if fb:
        rows.append(f"<tr><th>fall budget</th><td>{e(_fmt(fb['spent'], 2))} of {e(_fmt(fb['budget'], 2))} expected "
                    f"real falls spent, {e(_fmt(fb['remaining'], 2))} left (predicted P(fall) of the real trials made"
                    + (f", {e(_fmt(fb['surprise'], 2))} of it for falls the model did not predict" if fb.get("surprise")
                       else "") + ")</td></tr>")
    rec = summary.get("recommendation")
    if rec:
        if rec.get("mean") is None:
            pred = "no model prediction (the method has no GP)"
        else:
            pred = f"predicted real cost {e(_fmt(rec.get('mean')))} &plusmn; {e(_fmt(rec.get('std')))}"
        if rec.get("p_fall") is not None:
            pred += f", predicted probability of a fall {e(_fmt(rec.get('p_fall'), 2))}"
        rows.append(
            f"<tr><th>recommendation</th><td>{e(_params(names, rec.get('x')))}<br>{pred} "
            f"<small>({e(str(rec.get('origin', '')))})</small></td></tr>"
        )
    else:
        rows.append("<tr><th>recommendation</th><td>none yet</td></tr>")
    best = summary.get("best_real")
    if best:
        rows.append(
            f"<tr><th>best observed real</th><td>cost {e(_fmt(best['cost']))} at trial {best['number']}: "
            f"{e(_params(names, best['params']))}</td></tr>"
        )
    else:
        rows.append("<tr><th>best observed real</th><td>no real experiment yet</td></tr>")
    kld = summary.get("kld", {})
    if kld.get("iterations"):
        rows.append(
            f"<tr><th>KLD</th><td>last raw {e(_fmt(kld.get('last_raw')))}, last filtered "
            f"{e(_fmt(kld.get('last_filtered')))}, threshold {e(_fmt(kld.get('eps')))}, stop iteration "
            f"{e(_fmt(kld.get('stop_iteration')))}</td></tr>"
        )
    return rows
