"""2D grid scans of two feedback gains: mean cost over seeds per world, as CSV and a figure.

The cost of a trial is the integrated |e_P| of the gains' plane (sagittal for ``...Y.*`` gains, lateral for
``...X.*``). A fallen trial's integral stops at the fall, so it is replaced by ``fall_cost`` (default 1.0,
about four times the pushed feedback-off cost of the default protocol) before averaging; the figure marks
cells with falls. With two worlds the third panel shows proxy minus sim.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mfgait.errors import ConfigError
from mfgait.gait.feedback import parse_gain_name
from mfgait.sim.runner import SimRunner, TrialConfig


@dataclass
class ScanResult:
    gain_a: str
    gain_b: str
    values_a: np.ndarray
    values_b: np.ndarray
    worlds: list[str]
    cost: dict[str, np.ndarray]  # world -> (len(a), len(b)) mean cost
    std: dict[str, np.ndarray]
    falls: dict[str, np.ndarray]  # number of fallen trials per cell
    seeds: int
    plane: str


def plane_of(gain: str) -> str:
    _, p, _ = parse_gain_name(gain, "--gain")
    return "lateral" if p == 0 else "sagittal"


def run_scan(gain_a: str, gain_b: str, range_a: tuple[float, float], range_b: tuple[float, float], grid: int,
             worlds: list[str], seeds: int = 3, base_gains: dict[str, float] | None = None,
             trial: TrialConfig | None = None, world_overrides: dict[str, Any] | None = None,
             fall_cost: float = 1.0, progress: Any = None) -> ScanResult:
    """Run ``grid x grid`` cells x ``seeds`` trials in each world."""
    if gain_a == gain_b:
        raise ConfigError(f"--gain: the two scanned gains must differ, got {gain_a!r} twice")
    if grid < 2 or grid > 50:
        raise ConfigError(f"--grid must be in [2, 50], got {grid!r}")
    if seeds < 1:
        raise ConfigError(f"--seeds must be >= 1, got {seeds!r}")
    plane = plane_of(gain_a)
    if plane_of(gain_b) != plane:
        raise ConfigError(f"--gain {gain_a} and {gain_b} act in different planes; scan gains of one plane")
    key = "cost_sagittal" if plane == "sagittal" else "cost_lateral"
    va = np.linspace(range_a[0], range_a[1], grid)
    vb = np.linspace(range_b[0], range_b[1], grid)
    res = ScanResult(gain_a, gain_b, va, vb, list(worlds), {}, {}, {}, seeds, plane)
    for w in worlds:
        runner = SimRunner(w, world_overrides=world_overrides)
        c = np.zeros((grid, grid))
        s = np.zeros((grid, grid))
        f = np.zeros((grid, grid), dtype=int)
        for i, a in enumerate(va):
            for j, b in enumerate(vb):
                g = dict(base_gains or {})
                g[gain_a] = float(a)
                g[gain_b] = float(b)
                vals = []
                for k in range(seeds):
                    summ = runner.run(g, seed=k, trial=trial, log_joints=False).summary
                    vals.append(fall_cost if summ["fell"] else summ[key])
                    f[i, j] += int(summ["fell"])
                c[i, j] = float(np.mean(vals))
                s[i, j] = float(np.std(vals))
                if progress is not None:
                    progress(w, i, j)
        res.cost[w], res.std[w], res.falls[w] = c, s, f
    return res


def write_csv(res: ScanResult, path: str | Path) -> Path:
    path = Path(path)
    with open(path, "w", newline="") as fh:
        wr = csv.writer(fh)
        wr.writerow([res.gain_a, res.gain_b, "world", "cost_mean", "cost_std", "falls", "seeds"])
        for w in res.worlds:
            for i, a in enumerate(res.values_a):
                for j, b in enumerate(res.values_b):
                    wr.writerow([f"{a:.6g}", f"{b:.6g}", w, f"{res.cost[w][i, j]:.6g}", f"{res.std[w][i, j]:.6g}",
                                 int(res.falls[w][i, j]), res.seeds])
    return path


def plot(res: ScanResult, path: str | Path, title: str = "") -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [(w, res.cost[w], res.falls[w]) for w in res.worlds]
    if "sim" in res.cost and "proxy" in res.cost:
        panels.append(("proxy - sim", res.cost["proxy"] - res.cost["sim"], None))
    fig, axes = plt.subplots(1, len(panels), figsize=(4.6 * len(panels), 4.0), squeeze=False)
    ext = [res.values_b[0], res.values_b[-1], res.values_a[0], res.values_a[-1]]
    for ax, (name, c, falls) in zip(axes[0], panels, strict=True):
        if falls is not None:
            im = ax.imshow(c, origin="lower", extent=ext, aspect="auto", cmap="viridis")
        else:  # a difference: diverging colours centred on 0
            lim = max(float(np.abs(c).max()), 1e-9)
            im = ax.imshow(c, origin="lower", extent=ext, aspect="auto", cmap="RdBu_r", vmin=-lim, vmax=lim)
        fig.colorbar(im, ax=ax, label=f"mean {res.plane} cost" + (" difference" if falls is None else ""))
        if falls is not None and falls.any():
            ii, jj = np.nonzero(falls)
            ax.scatter(res.values_b[jj], res.values_a[ii], marker="x", c="red", s=25, label="falls")
            ax.legend(loc="upper right", fontsize=7)
        ax.set_xlabel(res.gain_b)
        ax.set_ylabel(res.gain_a)
        ax.set_title(name)
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
