"""Statistics of the comparison and the peer section of ``benchmarks/RESULTS.md``.

The section lives between the markers ``<!-- peers:begin -->`` and ``<!-- peers:end -->``; rewriting it
leaves the rest of the file (mfgait's own sections, written by the bench work) byte for byte unchanged.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

BEGIN = "<!-- peers:begin -->"
END = "<!-- peers:end -->"


def regret_at(trace: dict, budget: float) -> float:
    """Inference regret of the recommendation held when the cumulative cost first reaches ``budget``.

    That is the regret after the last observation whose cumulative cost is <= ``budget``; before the
    first observation it is the regret of the initial design's recommendation (``regret0``), or NaN
    when the trace has none.
    """
    costs = np.asarray(trace["cost"], dtype=float)
    k = int(np.searchsorted(costs, budget + 1e-9, side="right"))
    if k == 0:
        return float(trace.get("regret0", math.nan))
    return float(trace["regret"][k - 1])


def n_real_at(trace: dict, budget: float) -> int:
    """Real evaluations (initial design included) made with cumulative cost <= ``budget``."""
    costs = np.asarray(trace["cost"], dtype=float)
    k = int(np.searchsorted(costs, budget + 1e-9, side="right"))
    if k == 0:
        return int(trace.get("init_n_real", 0))
    return int(trace["n_real"][k - 1])


def quartiles(values: list[float]) -> tuple[float, float, float]:
    """(25th percentile, median, 75th percentile), linear interpolation as numpy's default; NaN if empty."""
    v = np.asarray([x for x in values if np.isfinite(x)], dtype=float)
    if v.size == 0:
        return (math.nan, math.nan, math.nan)
    q25, q50, q75 = np.percentile(v, [25, 50, 75])
    return float(q25), float(q50), float(q75)


def summarize(runs: dict[str, list[dict]], budgets: list[float]) -> dict:
    """Per method: regret quartiles at each budget, median real evaluations and seconds per proposal."""
    out = {}
    for method, traces in runs.items():
        secs = [s for t in traces for s in t.get("seconds", [])]
        cpus = [s for t in traces for s in t.get("cpu_s", [])]
        out[method] = {
            "n_seeds": len(traces),
            "regret": {str(b): quartiles([regret_at(t, b) for t in traces]) for b in budgets},
            "n_real": float(np.median([n_real_at(t, budgets[-1]) for t in traces])) if traces else math.nan,
            "sec_per_proposal": float(np.median(secs)) if secs else math.nan,
            "cpu_per_proposal": float(np.median(cpus)) if cpus else math.nan,
            "n_proposals": len(secs),
        }
    return out


def _fmt(v: float) -> str:
    if not np.isfinite(v):
        return "n/a"
    if v == 0:
        return "0"
    a = abs(v)
    if a >= 100:
        return f"{v:.0f}"
    if a >= 0.01:
        return f"{v:.3g}"
    return f"{v:.1e}"


def problem_table(summary: dict, budgets: list[float]) -> str:
    """Markdown table: one row per method; regret median [q25, q75] at each budget, real evals, s/proposal."""
    head = ["method"] + [f"regret @ cost {b:g}" for b in budgets] + ["real evals", "s / proposal", "CPU s / proposal"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for method, s in summary.items():
        cells = [method]
        for b in budgets:
            q25, q50, q75 = s["regret"][str(b)]
            cells.append(f"{_fmt(q50)} [{_fmt(q25)}, {_fmt(q75)}]")
        cells += [_fmt(s["n_real"]), _fmt(s["sec_per_proposal"]), _fmt(s["cpu_per_proposal"])]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def replace_section(path: Path, body: str) -> None:
    """Write ``body`` between the peer markers of ``path``; append the marked section if it is absent."""
    path = Path(path)
    text = path.read_text() if path.exists() else ""
    block = f"{BEGIN}\n{body.rstrip()}\n{END}"
    if BEGIN in text and END in text:
        pattern = re.compile(re.escape(BEGIN) + r".*?" + re.escape(END), re.S)
        text = pattern.sub(lambda _m: block, text, count=1)
    else:
        text = (text.rstrip() + "\n\n" if text.strip() else "") + block + "\n"
    path.write_text(text)
