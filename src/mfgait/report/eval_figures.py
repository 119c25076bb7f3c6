"""Figures of the evaluation of learned gains (thesis Fig. 6.6 right, 6.7 to 6.10, 6.12).

Colours follow the thesis: hand-tuned (default) blue, optimized red, forward start and obstacle contact
magenta; in the cost bars, with penalty red and without blue.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

from mfgait.report.evaluation import EvalTrace, GroupStats, mean_abs_deviation  # noqa: E402
from mfgait.report.figures import _save

GROUP_COLOR = {"default": "tab:blue", "optimized": "tab:red"}
GROUP_LABEL = {"default": "default (hand-tuned)", "optimized": "optimized"}
MARK = "magenta"


def _forward_line(ax, traces: list[EvalTrace]) -> None:
    fs = [tr.forward_start for tr in traces if tr.forward_start is not None]
    if fs:
        ax.axvline(float(np.median(fs)), color=MARK, lw=1.5, label="forward start")


def _falls(ax, traces: list[EvalTrace]) -> None:
    for tr in traces:
        if tr.fell:
            ax.plot([tr.t[-1]], [tr.dev[-1]], "kx", ms=8)


def fig_costs(path: Path, stats: dict[str, GroupStats], ylabel: str) -> Path:
    """Fig. 6.6 (right): mean cost of each gain set with (red) and without (blue) the penalty, +- 1 std."""
    groups = [g for g in ("default", "optimized") if g in stats]
    x = np.arange(len(groups))
    w = 0.36
    fig, ax = plt.subplots(figsize=(6, 4))
    with_p = [stats[g].mean_cost for g in groups]
    without = [stats[g].mean_integral for g in groups]
    b1 = ax.bar(x - w / 2, with_p, w, yerr=[stats[g].std_cost for g in groups], color="tab:red", capsize=4,
                label="with penalty")
    b2 = ax.bar(x + w / 2, without, w, yerr=[stats[g].std_integral for g in groups], color="tab:blue", capsize=4,
                label="without penalty")
    for bars in (b1, b2):
        for rect in bars:
            ax.annotate(f"{rect.get_height():.3g}", (rect.get_x() + rect.get_width() / 2, rect.get_height()),
                        ha="center", va="bottom", fontsize=8, xytext=(0, 2), textcoords="offset points")
    ax.set_xticks(x, [f"{GROUP_LABEL[g]}\n{stats[g].n} trials, {stats[g].falls} falls" for g in groups])
    ax.set_ylabel(ylabel)
    ax.set_title("Mean cost over the evaluation trials (+- 1 std)")
    ax.legend(fontsize=8)
    ax.grid(axis="y", alpha=0.3)
    return _save(fig, path)


def fig_deviations(path: Path, traces: dict[str, list[EvalTrace]], angle: str, title: str) -> Path:
    """Fig. 6.7 / 6.10: the deviation over time of several trials, default (top) and optimized (bottom)."""
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True, sharey=True)
    for ax, g in zip(axes, ("default", "optimized"), strict=True):
        trs = traces.get(g, [])
        for tr in trs:
            ax.plot(tr.t, tr.dev, lw=0.9, alpha=0.85, label=f"seed {tr.seed}" + (" (fell)" if tr.fell else ""))
        _falls(ax, trs)
        _forward_line(ax, trs)
        ax.set_title(f"{GROUP_LABEL[g]}: {len(trs)} trials", fontsize=10)
        ax.set_ylabel(f"fused {angle} deviation d (rad)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=3, loc="upper left")
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(title)
    return _save(fig, path)


def fig_phase(path: Path, pair: dict[str, EvalTrace], angle: str) -> Path:
    """Fig. 6.8: phase plot d vs dd/dt of one trial each, optimized (left) and default (right)."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.5), sharex=True, sharey=True)
    for ax, g in zip(axes, ("optimized", "default"), strict=True):
        tr = pair.get(g)
        if tr is None:
            ax.set_axis_off()
            continue
        fwd = tr.t >= (tr.forward_start if tr.forward_start is not None else tr.t[0])
        ax.plot(tr.dev[~fwd], tr.ddev[~fwd], color="0.6", lw=0.7, label="in place")
        ax.plot(tr.dev[fwd], tr.ddev[fwd], color=GROUP_COLOR[g], lw=0.8, label="walking forward")
        ax.plot([0], [0], "k+", ms=10)
        ax.set_title(f"{GROUP_LABEL[g]} (seed {tr.seed})", fontsize=10)
        ax.xaxis.set_major_locator(MaxNLocator(6))
        ax.set_xlabel(f"d (rad), fused {angle}")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    axes[0].set_ylabel("dd/dt (rad/s)")
    fig.suptitle("Phase plot of the deviation")
    return _save(fig, path)


def fig_mean_abs(path: Path, traces: dict[str, list[EvalTrace]], angle: str) -> Path:
    """Fig. 6.9: mean absolute deviation over trials (top) and its integral (bottom)."""
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for g in ("default", "optimized"):
        trs = traces.get(g, [])
        if not trs:
            continue
        t, dbar, D = mean_abs_deviation(trs)
        axes[0].plot(t, dbar, color=GROUP_COLOR[g], lw=1.2, label=GROUP_LABEL[g])
        axes[1].plot(t, D, color=GROUP_COLOR[g], lw=1.8, label=f"{GROUP_LABEL[g]}: {D[-1]:.3f} rad s at the end")
    for ax in axes:
        _forward_line(ax, [tr for v in traces.values() for tr in v])
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    axes[0].set_ylabel(rf"$\bar d$ = mean |d| (rad), {angle}")
    axes[1].set_ylabel(r"$\bar D = \int \bar d\, dt$ (rad s)")
    axes[1].set_xlabel("time (s)")
    n = max((len(v) for v in traces.values()), default=0)
    fig.suptitle(f"Mean absolute deviation over {n} trials and its integral")
    return _save(fig, path)


def fig_obstacle(path: Path, traces: dict[str, EvalTrace], angle: str) -> Path:
    """Fig. 6.12: the obstacle test, deviation over time with the contact marker (left), phase plot (right)."""
    groups = [g for g in ("optimized", "default") if g in traces]
    fig, axes = plt.subplots(len(groups), 2, figsize=(11, 4.2 * len(groups)), squeeze=False)
    fig.subplots_adjust(hspace=0.4)
    for row, g in enumerate(groups):
        tr = traces[g]
        ax, axp = axes[row]
        ax.plot(tr.t, tr.dev, color=GROUP_COLOR[g], lw=0.9)
        _falls(ax, [tr])
        if tr.contact_time is not None:
            ax.axvline(tr.contact_time, color=MARK, lw=1.8, label=f"obstacle contact ({tr.contact_time:.2f} s)")
        else:
            fwd = tr.t >= (tr.forward_start or tr.t[0])
            if fwd.any():
                k = int(np.argmax(np.where(fwd, np.abs(tr.dev), -np.inf)))
                ax.axvline(tr.t[k], color=MARK, lw=1.8, ls="--", label=f"largest deviation ({tr.t[k]:.2f} s)")
        if tr.forward_start is not None:
            ax.axvline(tr.forward_start, color="0.5", lw=1, ls=":", label="forward start")
        ax.set_xlabel("time (s)")
        ax.set_ylabel(f"d (rad), fused {angle}")
        ax.set_title(f"{GROUP_LABEL[g]} over obstacles (seed {tr.seed})" + (": fell" if tr.fell else ""), fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
        axp.plot(tr.dev, tr.ddev, color=GROUP_COLOR[g], lw=0.8)
        axp.plot([0], [0], "k+", ms=10)
        axp.xaxis.set_major_locator(MaxNLocator(6))
        axp.set_xlabel("d (rad)")
        axp.set_ylabel("dd/dt (rad/s)")
        axp.set_title("phase plot", fontsize=10)
        axp.grid(alpha=0.3)
    fig.suptitle("Disturbance test: walking over small obstacles")
    return _save(fig, path)
