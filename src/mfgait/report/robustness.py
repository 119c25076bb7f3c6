"""Statistics of the robustness suite: falls, time to recover and deviation integral per disturbance class.

For one trial with deviation d(t) (expected minus measured fused angle of the plane) and a disturbance onset
t0 (first strip contact, push start, or forward start; :mod:`mfgait.sim.disturbance_classes`):

* the *undisturbed band* is b = max |d(t)| over the ``band_window`` (2 s) before t0: how far the gait's own
  oscillation goes in that trial just before the disturbance;
* the *time to recover* is t_r - t0, where t_r is the first time >= t0 from which |d| stays <= b for
  ``hold`` (1 s, about three steps) without interruption, i.e. the smallest t >= t0 with
  max_{s in [t, t + hold]} |d(s)| <= b (and t + hold within the trial). A trial that falls, or ends before such
  a t, has no recovery time (it is counted as not recovered);
* the *deviation integral* is int_{t0}^{t0 + W} |d(t)| dt (trapezoidal; thesis Fig. 6.12), W = ``window``
  (3 s) after the disturbance, or to the end of the trial for the classes whose onset is the forward start
  (long walk, slope); a trial that falls before t0 + W has none (it is a fall).

Both gain sets run the same trial seeds, so they meet the same draws.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

BAND_WINDOW = 2.0  # s before the onset
HOLD = 1.0  # s inside the band
WINDOW = 3.0  # s of deviation integral after the onset


def undisturbed_band(t: np.ndarray, dev: np.ndarray, onset: float, band_window: float = BAND_WINDOW) -> float | None:
    """max |d| over [onset - band_window, onset); None when there is no sample there."""
    t = np.asarray(t, dtype=float)
    a = np.abs(np.asarray(dev, dtype=float))
    sel = (t >= onset - band_window) & (t < onset)
    return float(a[sel].max()) if sel.any() else None


def recovery_time(t: np.ndarray, dev: np.ndarray, onset: float, *, band: float | None = None,
                  band_window: float = BAND_WINDOW, hold: float = HOLD) -> float | None:
    """Time from ``onset`` until |d| is back inside the band for ``hold`` s (module docstring); None if never."""
    t = np.asarray(t, dtype=float)
    a = np.abs(np.asarray(dev, dtype=float))
    if band is None:
        band = undisturbed_band(t, a, onset, band_window)
        if band is None:
            return None
    idx = np.nonzero(t >= onset - 1e-12)[0]
    if idx.size == 0:
        return None
    i0 = int(idx[0])
    outside = np.nonzero(a[i0:] > band)[0] + i0
    # candidate starts: the onset, and the sample after every outside sample
    starts = np.concatenate([[i0], outside + 1])
    # the next outside sample at or after each start (or none): outside is increasing, so o >= s always
    nxt = np.concatenate([outside, [len(t)]])
    t_end = t[-1]
    for s, o in zip(starts, nxt, strict=True):
        if s >= len(t):
            break
        limit = t[o] if o < len(t) else math.inf
        if t[s] + hold <= t_end + 1e-12 and limit > t[s] + hold + 1e-12:
            return float(t[s] - onset)
    return None


def deviation_integral(t: np.ndarray, dev: np.ndarray, onset: float, window: float | None = WINDOW) -> float | None:
    """int_{onset}^{onset + window} |d| dt by the trapezoidal rule on the samples inside (window None: to the
    end); None when the trial ends before onset + window."""
    t = np.asarray(t, dtype=float)
    a = np.abs(np.asarray(dev, dtype=float))
    end = t[-1] if window is None else onset + window
    if len(t) < 2 or end > t[-1] + 1e-9:
        return None
    sel = (t >= onset - 1e-12) & (t <= end + 1e-12)
    if sel.sum() < 2:
        return None
    return float(np.trapezoid(a[sel], t[sel]))


def trial_metrics(t: np.ndarray, dev: np.ndarray, onset: float | None, fell: bool, *,
                  window: float | None = WINDOW, recovery: bool = True) -> dict[str, Any]:
    """Band, recovery time and deviation integral of one trial (None where undefined). ``recovery=False``
    (the long walk, the slope: no single disturbance to recover from) leaves band and recovery time out."""
    if onset is None:
        return {"onset": None, "band": None, "recovery_time": None, "deviation_integral": None}
    band = undisturbed_band(t, dev, onset) if recovery else None
    rec = None if fell or band is None else recovery_time(t, dev, onset, band=band)
    integ = None if fell else deviation_integral(t, dev, onset, window)
    return {"onset": float(onset), "band": band, "recovery_time": rec, "deviation_integral": integ}


@dataclass
class ClassStats:
    """One gain set in one disturbance class."""

    n: int
    falls: int
    reached: int  # trials whose onset happened (a strip can be missed, a fall can come first)
    recovered: int | None  # None: the class has no single disturbance to recover from (long walk, slope)
    mean_recovery_time: float | None  # over the recovered trials
    median_recovery_time: float | None
    mean_deviation_integral: float | None  # over the trials that did not fall
    std_deviation_integral: float | None

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def class_stats(metrics: list[dict[str, Any]], recovery: bool = True) -> ClassStats:
    """Aggregate :func:`trial_metrics` dicts (with ``fell``) of one gain set and class."""
    rec = [m["recovery_time"] for m in metrics if m.get("recovery_time") is not None]
    integ = [m["deviation_integral"] for m in metrics if m.get("deviation_integral") is not None]
    return ClassStats(
        n=len(metrics),
        falls=int(sum(bool(m["fell"]) for m in metrics)),
        reached=int(sum(m.get("onset") is not None for m in metrics)),
        recovered=len(rec) if recovery else None,
        mean_recovery_time=float(np.mean(rec)) if rec else None,
        median_recovery_time=float(np.median(rec)) if rec else None,
        mean_deviation_integral=float(np.mean(integ)) if integ else None,
        std_deviation_integral=float(np.std(integ, ddof=1)) if len(integ) > 1 else (0.0 if integ else None),
    )


def format_suite(suite: dict[str, Any], groups: tuple[str, ...] = ("default", "optimized")) -> str:
    """The suite's table as text: one line per class, the gain sets side by side."""
    def f(v, spec=".3f"):
        return "-" if v is None else format(v, spec)

    cols = f"{'falls':>7} {'recov':>7} {'t_rec':>6} {'dev.int':>8}"
    lines = [f"robustness suite, {suite['trials']} trials per class (recov: recovered / reached the disturbance; "
             "t_rec: mean time to recover, s; dev.int: mean deviation integral, rad s)",
             f"{'':<12}" + "".join(f" | {g:<{len(cols)}}" for g in groups),
             f"{'class':<12}" + "".join(f" | {cols}" for _ in groups)]
    for name, per in suite["classes"].items():
        row = f"{name:<12}"
        for g in groups:
            s = per[g]
            recov = "n/a" if s["recovered"] is None else f"{s['recovered']}/{s['reached']}"
            row += (f" | {s['falls']:>3}/{s['n']:<3} {recov:>7} {f(s['mean_recovery_time'], '.2f'):>6} "
                    f"{f(s['mean_deviation_integral']):>8}")
        lines.append(row)
    return "\n".join(lines)


def suite_html(suite: dict[str, Any], groups: tuple[str, ...] = ("default", "optimized")) -> str:
    """The suite's table as an HTML fragment."""
    import html

    def f(v, spec=".3g"):
        return "-" if v is None else format(v, spec)

    head = "".join(f"<th>{html.escape(g)}: falls</th><th>recovered</th><th>time to recover (s)</th>"
                   f"<th>deviation integral (rad s)</th>" for g in groups)
    rows = ""
    for name, per in suite["classes"].items():
        cells = "".join(
            f"<td>{per[g]['falls']}/{per[g]['n']}</td><td>"
            f"{'n/a' if per[g]['recovered'] is None else str(per[g]['recovered']) + '/' + str(per[g]['reached'])}</td>"
            f"<td>{f(per[g]['mean_recovery_time'])}</td><td>{f(per[g]['mean_deviation_integral'])}</td>"
            for g in groups)
        rows += f"<tr><td>{html.escape(name)}</td>{cells}</tr>"
    return (f"<h2>Robustness suite ({suite['trials']} trials per class and gain set, paired seeds from "
            f"{suite['seed']})</h2><p>Time to recover: from the disturbance until |d| stays inside the band of the "
            f"{BAND_WINDOW:g} s before it for {HOLD:g} s (mean over the recovered trials; recovered = of the trials "
            f"whose disturbance happened). Deviation integral: of |d| over {WINDOW:g} s after the disturbance (to the "
            f"end for the long walk and the slope), over the trials that did not fall.</p>"
            f"<table><tr><th>class</th>{head}</tr>{rows}</table>")
