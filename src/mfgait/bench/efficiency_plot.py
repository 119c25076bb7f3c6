"""The sample-efficiency figure: median inference regret against cumulative cost, quartile bands, one line per
method (``mfgait bench ... --plot P.png``; the peers harness draws the same from its runs).

A run's curve is a step function of the cumulative cost: at cost c, the real inference regret
``f_real(x_rec) - optimum`` of the recommendation made after the last evaluation with cost <= c (the trace's
``regret``; none before the first recommendation). Median and quartiles are over the runs (seeds) of a
method at every grid cost where all of them have a recommendation.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from mfgait.errors import ConfigError


def regret_curve(trace: Sequence[Mapping], grid: np.ndarray) -> np.ndarray:
    """One run's regret at each grid cost (nan before its first recommendation)."""
    out = np.full(grid.shape, np.nan)
    costs = np.array([float(t["cost"]) for t in trace])
    regs = np.array([np.nan if t.get("regret") is None else float(t["regret"]) for t in trace])
    for i, c in enumerate(grid):
        k = np.nonzero(costs <= c + 1e-12)[0]
        if k.size:
            out[i] = regs[k[-1]]
    return out


def method_bands(runs: Sequence[Mapping], budget: float, n_grid: int = 200) -> dict[str, dict]:
    """Per method: the grid and the 25/50/75 % quantiles of the runs' regret curves (runs with an error
    are left out)."""
    grid = np.linspace(0.0, float(budget), n_grid)
    by: dict[str, list[np.ndarray]] = {}
    for r in runs:
        if r.get("error") or not r.get("trace"):
            continue
        by.setdefault(str(r["method"]), []).append(regret_curve(r["trace"], grid))
    out = {}
    for m, curves in by.items():
        C = np.vstack(curves)
        ok = ~np.any(np.isnan(C), axis=0)
        q = np.full((3, grid.size), np.nan)
        if np.any(ok):
            q[:, ok] = np.percentile(C[:, ok], [25, 50, 75], axis=0)
        out[m] = {"cost": grid, "q25": q[0], "median": q[1], "q75": q[2], "n": len(curves)}
    return out


def plot_efficiency(panels: Mapping[str, tuple[Sequence[Mapping], float]], path: Path) -> Path:
    """One panel per problem (``{name: (runs, budget)}``), log regret axis; writes a PNG to ``path``."""
    from matplotlib.figure import Figure

    if not panels:
        raise ConfigError("--plot: no runs to draw")
    n = len(panels)
    cols = min(n, 3)
    rows = (n + cols - 1) // cols
    fig = Figure(figsize=(4.6 * cols, 3.6 * rows), layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False).ravel()
    for ax, (name, (runs, budget)) in zip(axes, panels.items(), strict=False):
        bands = method_bands(runs, budget)
        for m, b in sorted(bands.items()):
            floor = 1e-8  # a zero regret on the log axis
            line, = ax.plot(b["cost"], np.maximum(b["median"], floor), label=f"{m} ({b['n']})")
            ax.fill_between(b["cost"], np.maximum(b["q25"], floor), np.maximum(b["q75"], floor),
                            color=line.get_color(), alpha=0.2, linewidth=0)
        ax.set_yscale("log")
        ax.set_title(name)
        ax.set_xlabel("cumulative cost")
        ax.set_ylabel("inference regret (median, quartiles)")
        ax.legend(fontsize=7)
    for ax in axes[n:]:
        ax.set_visible(False)
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=110)
    except OSError as exc:
        raise ConfigError(f"--plot {path}: cannot write ({exc})") from exc
    return path
