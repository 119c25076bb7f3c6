"""One colour scale for the report's posterior maps: from the lowest median (or observed cost) to the highest
observed cost, log under the log transform, the posterior above the observations clipped to the top colour
and the observed range marked on the colour bar (a log-normal's mean and upper tail, 7-30 where every
observed cost is below 0.1, would otherwise leave the region that matters one flat colour)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from matplotlib.colors import LogNorm, Normalize
from matplotlib.ticker import MaxNLocator

if TYPE_CHECKING:
    from mfgait.report.posterior import PosteriorSnapshot


def observed_range(snaps: list[PosteriorSnapshot]) -> tuple[float, float] | None:
    """The lowest and highest observed cost (the cost data of all snapshots), None without data."""
    ys = [s.y for s in snaps if len(s.y)]
    if not ys:
        return None
    y = np.concatenate(ys)
    return float(y.min()), float(y.max())


def cost_scale(snaps: list[PosteriorSnapshot], n: int = 14) -> tuple[np.ndarray, Normalize, bool]:
    """One colour scale for the posterior maps of all snapshots: (contour levels, norm, clipped above).

    It runs from the lowest median (or observed cost) to the highest observed cost, so the observed range
    fills the colours; medians above it are clipped to the top colour. Under the log transform the scale is
    logarithmic (a log-normal's medians spread over decades)."""
    obs = observed_range(snaps)
    lo = float(min(s.center.min() for s in snaps))
    hi = float(max(s.center.max() for s in snaps))
    clipped = False
    if obs is not None:
        lo = min(lo, obs[0])
        clipped = hi > obs[1]
        hi = obs[1] if obs[1] > lo else hi
    if not hi > lo:
        hi = lo + 1e-9 + 1e-6 * abs(lo)
    if all(s.transform == "log" for s in snaps) and lo > 0:
        return np.geomspace(lo, hi, n + 1), LogNorm(vmin=lo, vmax=hi), clipped
    levels = MaxNLocator(n).tick_values(lo, hi)
    levels = levels[(levels >= lo - 1e-12 * abs(lo)) & (levels <= hi + 1e-12 * abs(hi))]
    if levels.size < 2 or levels[0] > lo or levels[-1] < hi:
        levels = np.unique(np.concatenate([[lo], levels, [hi]]))
    return levels, Normalize(vmin=float(levels[0]), vmax=float(levels[-1])), clipped


def mark_observed(cb, snaps: list[PosteriorSnapshot]) -> None:
    """The observed cost range as two black lines on a colour bar."""
    obs = observed_range(snaps)
    if obs is not None:
        for v in obs:
            cb.ax.axhline(v, color="k", lw=1.2)


def scale_label(snaps: list[PosteriorSnapshot], clipped: bool) -> str:
    log = all(s.transform == "log" for s in snaps)
    text = "posterior median of the real cost (log scale)" if log else "posterior mean of the real cost"
    text += "; black lines: observed range"
    return text + (", above it clipped" if clipped else "")
