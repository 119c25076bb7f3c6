"""Figures of a study report (thesis Fig. 5.2, 5.3, 6.3 to 6.6 left), drawn with matplotlib's Agg backend.

Each ``draw_*`` function takes plain data (see :mod:`mfgait.report.series` and :mod:`mfgait.report.posterior`)
and returns a matplotlib Figure; each ``fig_*`` function writes that figure as one
PNG and returns its path. Colours follow the thesis: simulations blue, real experiments red, posterior mean
purple, lower bound grey, minimum estimate green, stop marker magenta.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.collections import Collection, LineCollection, PathCollection
from matplotlib.container import Container
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import MaxNLocator

from mfgait.report.cost_scale import cost_scale, mark_observed, observed_range, scale_label
from mfgait.report.data import StudyData
from mfgait.report.posterior import PosteriorSnapshot
from mfgait.report.series import KLDSeries, running_best, sim_falls, trial_fell

SIM_COLOR = "tab:blue"
REAL_COLOR = "tab:red"
MEAN_COLOR = "purple"
LOWER_COLOR = "0.45"
MIN_COLOR = "limegreen"
STOP_COLOR = "magenta"

THESIS_PENALTY = {"theta_max": 4.0, "s": 7.5, "lam": 0.75, "gamma": 6.0}


def new_figure(figsize: tuple[float, float], layout: str | None = None) -> Figure:
    """A matplotlib Figure outside pyplot (no global state; the Agg canvas writes the PNG)."""
    return Figure(figsize=figsize, layout=layout)


def save_figure(fig: Figure, path: Path) -> Path:
    """Write ``fig`` as a PNG to ``path`` (parents created) and return the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    return path


_save = save_figure


def empty_figure(title: str, message: str) -> Figure:
    """A figure that says why there is nothing to draw yet."""
    fig = new_figure((6, 3))
    ax = fig.add_subplot()
    ax.set_title(title)
    ax.text(0.5, 0.5, message, ha="center", va="center", transform=ax.transAxes, wrap=True)
    ax.set_axis_off()
    return fig


def _empty(path: Path, title: str, message: str) -> Path:
    return save_figure(empty_figure(title, message), path)


def has_data(artist) -> bool:
    """Whether a (legend) artist shows anything: a line with points, a scatter with offsets, a bar ..."""
    from mpl_toolkits.mplot3d import art3d

    if isinstance(artist, Container):
        return any(has_data(c) for c in artist.get_children() if c is not None)
    if isinstance(artist, Line2D):
        return len(artist.get_xdata()) > 0
    if isinstance(artist, art3d.Line3DCollection):  # its 2-D segments exist only after drawing
        return len(getattr(artist, "_segments3d", [])) > 0
    if isinstance(artist, art3d.Poly3DCollection):
        return True
    if isinstance(artist, LineCollection):
        return len(artist.get_segments()) > 0
    if isinstance(artist, PathCollection):
        return len(artist.get_offsets()) > 0
    if isinstance(artist, Collection):
        return len(artist.get_paths()) > 0
    return True


def drawn_legend(ax, artists=None, **kw):
    """A legend of the labelled artists of ``ax`` (or of ``artists``) that show data; none if there are none.

    Entries for empty scatters or lines (e.g. "real" before the first real experiment) are left out, so a
    legend never names what the plot does not show."""
    if artists is None:
        handles, labels = ax.get_legend_handles_labels()
    else:
        handles = list(artists)
        labels = [h.get_label() for h in handles]
    keep = [(h, lab) for h, lab in zip(handles, labels, strict=True) if lab and not lab.startswith("_") and has_data(h)]
    if not keep:
        return None
    h, lab = zip(*keep, strict=True)
    return ax.legend(h, lab, **kw)


def penalty_values(norm: np.ndarray, s: float, gamma: float, lam: float, theta_max_norm: float) -> np.ndarray:
    """nu as a function of ||theta||_2 (5.6): s / (1 + exp(-gamma (||theta||_2 - lambda ||theta_max||_2))),
    evaluated by :func:`mfgait.cost.penalty` on 1-vectors of the given norms."""
    from mfgait.cost import penalty

    r = np.atleast_1d(np.asarray(norm, dtype=float)).reshape(-1, 1)
    return np.asarray(penalty(r, s=s, gamma=gamma, lam=lam, theta_max=theta_max_norm), dtype=float)


def penalty_params(data: StudyData | None) -> tuple[dict, str]:
    """The penalty parameters to plot and where they come from (the study's config, else thesis defaults)."""
    if data is not None and data.penalty:
        p = dict(THESIS_PENALTY)
        src = data.penalty
        for key, alias in (("s", "s"), ("gamma", "gamma"), ("lam", "lambda"), ("theta_max", "theta_max")):
            if alias in src:
                p[key] = src[alias]
            elif key in src:
                p[key] = src[key]
        return p, "study configuration"
    return dict(THESIS_PENALTY), "thesis defaults (Sec. 6.1)"


def draw_penalty(params: dict, origin: str, data: StudyData | None = None,
                 recommendation: list[float] | None = None) -> Figure:
    """Fig. 5.2: the penalty nu over the parameter norm; with a study, a rug of the evaluated parameter norms
    (sim blue, real red) and the recommendation's norm (green)."""
    tmax = np.atleast_1d(np.asarray(params["theta_max"], dtype=float))
    tnorm = float(np.linalg.norm(tmax))
    r = np.linspace(0.0, 1.25 * tnorm, 400)
    nu = penalty_values(r, float(params["s"]), float(params["gamma"]), float(params["lam"]), tnorm)
    fig = new_figure((6, 3.6))
    ax = fig.add_subplot()
    ax.plot(r, nu, color=REAL_COLOR, lw=2, label=r"$\nu(\theta)$ (5.6)")
    ax.axvline(float(params["lam"]) * tnorm, color="0.5", ls="--", lw=1, label=r"$\lambda\,\|\theta_{max}\|_2$")
    ax.axvline(tnorm, color="0.2", ls=":", lw=1, label=r"$\|\theta_{max}\|_2$")
    if data is not None:
        X, delta, _ = data.arrays()
        if len(X):
            norms = np.linalg.norm(X, axis=1)
            top = float(params["s"])
            rugs = ((0, SIM_COLOR, -0.04, "sim queries"), (1, REAL_COLOR, -0.08, "real queries"))
            for flag, color, lvl, label in rugs:
                sel = delta == flag
                if sel.any():
                    ax.plot(norms[sel], np.full(int(sel.sum()), lvl * top), "|", color=color, ms=10, label=label)
        if recommendation is not None:
            ax.axvline(float(np.linalg.norm(recommendation)), color=MIN_COLOR, lw=2, label="recommendation")
    ax.set_xlabel(r"$\|\theta\|_2$")
    ax.set_ylabel(r"penalty $\nu(\theta)$ (cost units)")
    ax.set_title(
        f"Penalty (5.6): s={params['s']:g}, $\\gamma$={params['gamma']:g}, $\\lambda$={params['lam']:g}, "
        f"$\\|\\theta_{{max}}\\|$={tnorm:.3g}\n({origin})",
        fontsize=9,
    )
    drawn_legend(ax, fontsize=8)
    ax.grid(alpha=0.3)
    return fig


def fig_penalty(path: Path, params: dict, origin: str, data: StudyData | None = None,
                recommendation: list[float] | None = None) -> Path:
    """:func:`draw_penalty` written to ``path``."""
    return save_figure(draw_penalty(params, origin, data, recommendation), path)


def draw_kld(series: KLDSeries) -> Figure:
    """Fig. 5.3: raw and filtered KLD per iteration, the threshold and the iteration where it stops.

    The raw value of each iteration is marked by the source it selected (sim blue, real red); iterations
    before ``min_iter``, where the criterion may not stop, are shaded."""
    if len(series.raw) == 0:
        return empty_figure("KLD (Fig. 5.3)", "no KLD values stored (no trials yet, or a method without ES)")
    fig = new_figure((7, 3.8))
    ax = fig.add_subplot()
    ax.plot(series.iterations, series.raw, color="0.55", lw=0.8, zorder=2)
    real = np.array([s == "real" for s in series.sources], dtype=bool)
    for sel, color, label in ((~real, SIM_COLOR, r"raw $E[\Delta H(\theta_t)]$, sim query"),
                              (real, REAL_COLOR, r"raw $E[\Delta H(\theta_t)]$, real query")):
        if sel.any():
            ax.scatter(series.iterations[sel], series.raw[sel], color=color, s=12 if color == SIM_COLOR else 20,
                       zorder=4, label=label)
    ax.plot(series.iterations, series.filtered, color="tab:orange", lw=2, zorder=3, label="filtered $KLD_t$ (5.15)")
    if series.eps is not None:
        ax.axhline(series.eps, color="0.3", ls="--", lw=1, label=rf"$\varepsilon_{{KLD}}$ = {series.eps:g}")
    if series.min_iter > 1:
        ax.axvspan(0, series.min_iter - 0.5, color="0.85", alpha=0.5, lw=0,
                   label=f"before min_iter = {series.min_iter}: no stop")
    if series.stop_iteration is not None:
        ax.axvline(series.stop_iteration, color=STOP_COLOR, lw=2, label=f"stop at iteration {series.stop_iteration}")
    pos = series.raw[series.raw > 0]
    if len(pos) and pos.max() / max(pos.min(), 1e-300) > 50:
        ax.set_yscale("log")
    ax.set_xlim(0, float(series.iterations[-1]) + 1)
    ax.set_xlabel("iteration (complete evaluations)")
    ax.set_ylabel("KLD")
    reached = series.stop_iteration is not None or series.eps is None
    ax.set_title("Expected KL divergence, raw and filtered" + ("" if reached else ": threshold not reached"))
    drawn_legend(ax, fontsize=7)
    ax.grid(alpha=0.3)
    return fig


def fig_kld(path: Path, series: KLDSeries) -> Path:
    """:func:`draw_kld` written to ``path``."""
    return save_figure(draw_kld(series), path)


def draw_evaluations(counts: dict[str, np.ndarray]) -> Figure:
    """Fig. 6.6 (left): cumulative number of evaluations per source."""
    n = len(counts["total"])
    if n == 0:
        return empty_figure("Evaluations per source", "no complete evaluations yet")
    it = np.arange(1, n + 1)
    fig = new_figure((6, 3.8))
    ax = fig.add_subplot()
    ax.step(it, counts["sim"], where="post", color=SIM_COLOR, lw=2, label=f"simulation ({counts['sim'][-1]})")
    ax.step(it, counts["real"], where="post", color=REAL_COLOR, lw=2, label=f"real ({counts['real'][-1]})")
    share = 100.0 * counts["real"][-1] / n
    ax.set_title(f"Evaluations per source: {n} in total, {share:.1f}% real")
    ax.set_xlabel("iteration (complete evaluations)")
    ax.set_ylabel("cumulative evaluations")
    drawn_legend(ax, fontsize=8)
    ax.grid(alpha=0.3)
    return fig


def fig_evaluations(path: Path, counts: dict[str, np.ndarray]) -> Path:
    """:func:`draw_evaluations` written to ``path``."""
    return save_figure(draw_evaluations(counts), path)


NOT_EVALUATED = ("waiting", "running", "complete")
# trials without a cost in the costs figure, one line style per state (an excluded trial keeps its cost: a marker)
GAP_STYLE = {"fail": ("tab:red", ":"), "abandoned": ("0.55", "-."), "excluded": ("0.35", "--")}


def draw_costs(data: StudyData) -> Figure:
    """Cost of each trial by source with the running best of each source.

    Falls are marked: a real trial whose robot fell (black x, its cost is J_max (5.12)) and a simulated
    evaluation in which k of its N runs fell (black ring, labelled k/N); the dashed lines are the sources'
    J_max, the cost a fall is stored with. Trials without a cost are vertical lines, one style per state
    (failed: red dotted, abandoned: grey dash-dotted); an excluded trial keeps its cost and is a hollow grey
    square at it (it is not in the model).
    """
    done = data.complete()
    if not done:
        return empty_figure("Cost of each trial", "no complete evaluations yet")
    fig = new_figure((8.5, 4))
    ax = fig.add_subplot()
    for src, color, label in (("sim", SIM_COLOR, "simulation"), ("real", REAL_COLOR, "real")):
        pts = [t for t in done if t.source == src]
        if not pts:
            continue
        ax.scatter([t.number for t in pts], [t.cost for t in pts], color=color, s=14, label=label, zorder=3)
        nums, best = running_best(data.trials, src)
        ax.step(nums, best, where="post", color=color, lw=1.5, alpha=0.8, label=f"best {label} so far")
        at_max = [t for t in pts
                  if t.user_attrs.get("clipped") or trial_fell(t) or 0 < sim_falls(t)[0] == sim_falls(t)[1]]
        jm = [float(t.user_attrs["j_max"]) for t in at_max if isinstance(t.user_attrs.get("j_max"), (int, float))]
        if jm:  # explains the points stuck at J_max
            ax.axhline(jm[-1], color=color, ls="--", lw=0.8, alpha=0.6,
                       label=f"J_max {label} = {jm[-1]:.3g}: falls, and costs above it (5.12)")
    fell = [t for t in done if t.source != "sim" and trial_fell(t)]
    ax.scatter([t.number for t in fell], [t.cost for t in fell], marker="x", color="k", s=45, zorder=5,
               label="real trial: robot fell")
    partial = [(t, *sim_falls(t)) for t in done if t.source == "sim" and sim_falls(t)[0] > 0]
    ax.scatter([t.number for t, _, _ in partial], [t.cost for t, _, _ in partial], s=70, facecolors="none",
               edgecolors="k", linewidths=1.0, zorder=5, label="sim evaluation: k of N runs fell")
    if len(partial) <= 40:
        for i, (t, k, n) in enumerate(partial):  # alternate above/below so neighbours stay readable
            ax.annotate(f"{k}/{n}", (t.number, t.cost), xytext=(4, 4 if i % 2 == 0 else -10),
                        textcoords="offset points", fontsize=6)
    excluded = [t for t in data.trials if t.state == "excluded" and t.cost is not None and math.isfinite(t.cost)]
    ax.scatter([t.number for t in excluded], [t.cost for t in excluded], marker="s", s=40, facecolors="none",
               edgecolors="0.35", linewidths=1.0, zorder=4, label="excluded (cost kept, not in the model)")
    marked = {t.number for t in excluded}
    gaps = [t for t in data.trials if t.state not in NOT_EVALUATED and t.number not in marked]
    seen: set[str] = set()
    for t in sorted(gaps, key=lambda t: t.number):
        label = f"{t.state} trial (no cost)" if t.state not in seen else None
        seen.add(t.state)
        color, ls = GAP_STYLE.get(t.state, ("0.6", ":"))
        ax.axvline(t.number, color=color, lw=0.9, ls=ls, label=label)
    ax.set_xlabel("trial number")
    ax.set_ylabel("cost (5.12)")
    ax.set_title("Cost of each trial by source")
    drawn_legend(ax, fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0)
    ax.grid(alpha=0.3)
    return fig


def fig_costs(path: Path, data: StudyData) -> Path:
    """:func:`draw_costs` written to ``path``."""
    return save_figure(draw_costs(data), path)


Z_LABEL = "real cost"


def _ticks3d(ax) -> None:
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(5, steps=[1, 2, 2.5, 5, 10]))
    ax.tick_params(labelsize=6, pad=0)


def _surface(ax, snap: PosteriorSnapshot, real_only: bool, names: list[str], zlim,
             min_label: str = "minimum estimate") -> None:
    G0, G1 = np.meshgrid(snap.g0, snap.g1)
    # the median (the mean under identity), clipped to the z range (the log-normal's tail is off the scale)
    mean = np.clip(snap.center_real_only if real_only else snap.center, *zlim)
    lower = np.clip(snap.lower_real_only if real_only else snap.lower, *zlim)
    ax.plot_surface(G0, G1, mean, color=MEAN_COLOR, alpha=0.45, linewidth=0, antialiased=True,
                    label="posterior mean" if snap.transform == "identity" else "posterior median (log-normal)")
    ax.plot_wireframe(G0, G1, lower, color=LOWER_COLOR, linewidth=0.4, rstride=3, cstride=3,
                      label="mean - 2 std" if snap.transform == "identity" else "2.3% quantile (log-normal)")
    sim = snap.delta == 0
    if not real_only and sim.any():
        ax.scatter(snap.X[sim, 0], snap.X[sim, 1], snap.y[sim], color=SIM_COLOR, s=10, depthshade=False,
                   label="simulation")
    real = snap.delta == 1
    if real.any():
        ax.scatter(snap.X[real, 0], snap.X[real, 1], snap.y[real], color=REAL_COLOR, s=14, depthshade=False,
                   label="real")
    if real_only:
        xm = snap.argmin_real_only if real.any() else None  # the flat prior has no meaningful minimum
    else:
        xm = snap.recommendation if snap.recommendation is not None else snap.argmin
    if xm is not None:
        i0 = int(np.argmin(np.abs(snap.g0 - xm[0])))
        i1 = int(np.argmin(np.abs(snap.g1 - xm[1])))
        ax.scatter([xm[0]], [xm[1]], [mean[i1, i0]], color=MIN_COLOR, s=60, edgecolor="k", depthshade=False,
                   label=min_label)
    ax.set_xlabel(names[0], fontsize=7, labelpad=-4)
    ax.set_ylabel(names[1], fontsize=7, labelpad=-4)
    ax.set_zlabel(Z_LABEL, fontsize=7, labelpad=-2)
    ax.set_zlim(*zlim)
    _ticks3d(ax)
    ax.view_init(elev=28, azim=-125)


SAFE_COLOR = "darkorange"


def safe_boundary(snap: PosteriorSnapshot) -> list[np.ndarray]:
    """The polylines (each (m, 2)) of P_real(fall) = p_fall_real on the snapshot's grid: the boundary of the
    set where a real experiment is allowed (:mod:`mfgait.bo.safety`); empty without a fall model."""
    if snap.p_fall is None or snap.p_fall_real is None:
        return []
    import contourpy

    G0, G1 = np.meshgrid(snap.g0, snap.g1)
    gen = contourpy.contour_generator(G0, G1, snap.p_fall, line_type=contourpy.LineType.Separate)
    return [np.asarray(seg, dtype=float) for seg in gen.lines(float(snap.p_fall_real)) if len(seg) >= 2]


def _draw_falls_2d(ax, snap: PosteriorSnapshot, s: float = 30) -> None:
    """In ``constraint`` mode: the safe-set boundary (dashed orange) and the evaluations whose runs all fell
    (black x; their cost is unknown, so they are no cost points)."""
    for i, seg in enumerate(safe_boundary(snap)):
        ax.plot(seg[:, 0], seg[:, 1], color=SAFE_COLOR, ls="--", lw=1.4,
                label=f"safe-set boundary P_real(fall) = {snap.p_fall_real:g}" if i == 0 else "_nolegend_")
    f = snap.falls
    if f is not None and len(f):
        all_fell = (f.k >= f.n) & (f.n > 0)
        if all_fell.any():
            ax.plot(f.X[all_fell, 0], f.X[all_fell, 1], "x", color="k", ms=np.sqrt(s), mew=1.3, ls="none",
                    label="fell (cost unknown)")


def _zlim(snaps: list[PosteriorSnapshot]) -> tuple[float, float]:
    """The z range of the 3-D panels: the lower quantiles, the observations, and the medians up to twice the
    highest observed cost (the log-normal's tail above that is clipped, not drawn off the scale)."""
    obs = observed_range(snaps)
    lo = min(min(s.lower.min(), s.lower_real_only.min(), s.y.min() if len(s.y) else np.inf) for s in snaps)
    hi = max(max(s.center.max(), s.center_real_only.max(), s.y.max() if len(s.y) else -np.inf) for s in snaps)
    if obs is not None:
        hi = min(hi, 2.0 * obs[1]) if obs[1] > 0 else hi
        hi = max(hi, obs[1])
    pad = 0.05 * (hi - lo if hi > lo else 1.0)
    return float(lo - pad), float(hi + pad)


def _min_label(snap: PosteriorSnapshot) -> str:
    """The legend label of the minimum estimate, with the recommendation's fall probability when stored."""
    if snap.recommendation is not None and snap.recommendation_p_fall is not None:
        return f"minimum estimate (p_fall {snap.recommendation_p_fall:.2g})"
    return "minimum estimate"


def _first_drawn(axes) -> list:
    """One drawn artist per label over ``axes`` (for a figure legend that names only what is drawn)."""
    out: dict[str, object] = {}
    for ax in axes:
        handles, labels = ax.get_legend_handles_labels()
        for h, lab in zip(handles, labels, strict=True):
            if lab not in out and has_data(h):
                out[lab] = h
    return list(out.values())


def draw_posterior_sequence(data: StudyData, snaps: list[PosteriorSnapshot]) -> Figure:
    """Fig. 6.4 / 6.5: queries (top), the GP posterior used (middle), the posterior without sim data (bottom).

    All panels share one colour scale (top row) and one z range (3-D rows), so the iterations compare."""
    if not snaps:
        return empty_figure("GP posterior sequence", "no complete evaluations yet")
    n = len(snaps)
    fig = new_figure((3.4 * n + 1.0, 10.5), layout="constrained")
    fig.get_layout_engine().set(h_pad=0.06, w_pad=0.06, hspace=0.04, wspace=0.04)
    zlim = _zlim(snaps)
    levels, norm, clipped = cost_scale(snaps)
    names = data.param_names
    top: list = []
    cs = None
    for j, snap in enumerate(snaps):
        ax = fig.add_subplot(3, n, j + 1, sharex=top[0] if top else None, sharey=top[0] if top else None)
        top.append(ax)
        G0, G1 = np.meshgrid(snap.g0, snap.g1)
        cs = ax.contourf(G0, G1, np.clip(snap.center, levels[0], levels[-1]), levels=levels, norm=norm,
                         cmap="Purples_r", alpha=0.7)
        sim, real = snap.delta == 0, snap.delta == 1
        if sim.any():
            ax.scatter(snap.X[sim, 0], snap.X[sim, 1], color=SIM_COLOR, s=10, label="simulation")
        if real.any():
            ax.scatter(snap.X[real, 0], snap.X[real, 1], color=REAL_COLOR, s=16, label="real")
        xm = snap.recommendation if snap.recommendation is not None else snap.argmin
        _draw_falls_2d(ax, snap)
        ax.scatter([xm[0]], [xm[1]], color=MIN_COLOR, s=60, edgecolor="k", marker="*", label="minimum estimate")
        ax.set_xlim(data.bounds[0])
        ax.set_ylim(data.bounds[1])
        p_fall = "" if snap.recommendation_p_fall is None else f", p_fall {snap.recommendation_p_fall:.2g}"
        f = snap.falls
        n_fell = 0 if f is None or not len(f) else int(np.sum((f.k >= f.n) & (f.n > 0)))
        fell = f", {n_fell} fell" if n_fell else ""
        ax.set_title(f"iteration {snap.iteration}: {int(sim.sum())} sim, {int(real.sum())} real{fell}{p_fall}",
                     fontsize=9)
        ax.set_xlabel(names[0], fontsize=7)
        if j == 0:
            ax.set_ylabel(names[1], fontsize=7)
        else:
            ax.tick_params(labelleft=False)
        ax.tick_params(labelsize=6)
    cb = fig.colorbar(cs, ax=top, label=scale_label(snaps, clipped), fraction=0.025, pad=0.01, aspect=25)
    mark_observed(cb, snaps)
    cb.ax.tick_params(labelsize=6)
    cb.ax.yaxis.label.set_size(7)
    row3d: list = []
    for j, snap in enumerate(snaps):
        ax2 = fig.add_subplot(3, n, n + j + 1, projection="3d")
        _surface(ax2, snap, False, names, zlim)
        ax2.set_title("posterior (sim + real)", fontsize=8)
        ax3 = fig.add_subplot(3, n, 2 * n + j + 1, projection="3d")
        _surface(ax3, snap, True, names, zlim)
        has_real = bool((snap.delta == 1).any())
        ax3.set_title("hypothetical posterior, real data only" if has_real else
                      "real data only: none yet (the prior)", fontsize=8)
        row3d += [ax2, ax3]
    fig.legend(handles=_first_drawn(top + row3d), loc="outside lower center", ncols=6, fontsize=8)
    fb = data.extra.get("fall_budget")
    budget = "" if not fb or not any(sn.p_fall is not None for sn in snaps) else (
        f"\nfall budget: {fb['spent']:.2f} of {fb['budget']:g} expected real falls spent, {fb['remaining']:.2f} left")
    fig.suptitle("GP posterior of the real cost over iterations" + budget, fontsize=10)
    return fig


def fig_posterior_sequence(path: Path, data: StudyData, snaps: list[PosteriorSnapshot]) -> Path:
    """:func:`draw_posterior_sequence` written to ``path``."""
    return save_figure(draw_posterior_sequence(data, snaps), path)


def draw_posterior_final(data: StudyData, snap: PosteriorSnapshot) -> Figure:
    """Fig. 6.3: the posterior after the last iteration, as a surface and as a map seen from above."""
    fig = new_figure((12, 5))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    _surface(ax, snap, False, data.param_names, _zlim([snap]), _min_label(snap))
    ax.set_title(f"posterior of the real cost after {snap.iteration} evaluations", fontsize=9)
    drawn_legend(ax, fontsize=7, loc="upper left")
    ax2 = fig.add_subplot(1, 2, 2)
    G0, G1 = np.meshgrid(snap.g0, snap.g1)
    levels, norm, clipped = cost_scale([snap], 18)
    cs = ax2.contourf(G0, G1, np.clip(snap.center, levels[0], levels[-1]), levels=levels, norm=norm,
                      cmap="Purples_r")
    if snap.transform == "identity":
        spread, what = snap.std, "std"
    else:  # the log-normal's std is dominated by its tail: the band's relative width upper / median instead
        spread, what = np.exp(1.6448536269514722 * np.log(np.maximum(snap.center, 1e-300) /
                                                          np.maximum(snap.lower, 1e-300)) / 2.0), "upper/median"
    std = ax2.contour(G0, G1, spread, levels=6, colors="0.3", linewidths=0.6)
    ax2.clabel(std, fontsize=6, fmt="%.2g")
    sim, real = snap.delta == 0, snap.delta == 1
    if sim.any():
        ax2.scatter(snap.X[sim, 0], snap.X[sim, 1], color=SIM_COLOR, s=10, label="simulation")
    if real.any():
        ax2.scatter(snap.X[real, 0], snap.X[real, 1], color=REAL_COLOR, s=18, label="real")
    _draw_falls_2d(ax2, snap, 45)
    xm = snap.recommendation if snap.recommendation is not None else snap.argmin
    ax2.scatter([xm[0]], [xm[1]], color=MIN_COLOR, s=90, marker="*", edgecolor="k", label=_min_label(snap))
    cb = fig.colorbar(cs, ax=ax2, label=scale_label([snap], clipped))
    mark_observed(cb, [snap])
    ax2.set_xlabel(data.param_names[0])
    ax2.set_ylabel(data.param_names[1])
    centre = "mean" if snap.transform == "identity" else "median"
    ax2.set_title(f"posterior {centre} (colour) and {what} of its 90 % band (labelled grey contours)"
                  if what != "std" else "posterior mean (colour) and std (labelled grey contours)", fontsize=9)
    drawn_legend(ax2, fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.11), ncols=3)
    fb = data.extra.get("fall_budget")
    if fb and snap.p_fall is not None:
        fig.suptitle(f"fall budget: {fb['spent']:.2f} of {fb['budget']:g} expected real falls spent, "
                     f"{fb['remaining']:.2f} left", fontsize=9)
    return fig


def fig_posterior_final(path: Path, data: StudyData, snap: PosteriorSnapshot) -> Path:
    """:func:`draw_posterior_final` written to ``path``."""
    return save_figure(draw_posterior_final(data, snap), path)


def draw_queries_pairs(data: StudyData, recommendation: list[float] | None) -> Figure:
    """Queries of a study with 3 or more parameters, as pairwise projections (sim blue, real red, the
    recommendation green): where the optimizer looked, with each source's share visible. Panels of a column
    share the x-axis, panels of a row the y-axis."""
    X, delta, _ = data.arrays()
    d = data.dim
    if len(X) == 0:
        return empty_figure("Queries", "no complete evaluations yet")
    fig = new_figure((2.8 * (d - 1), 2.8 * (d - 1)))
    axes = fig.subplots(d - 1, d - 1, squeeze=False, sharex="col", sharey="row")
    sim, real = delta == 0, delta == 1
    for i in range(1, d):
        for j in range(d - 1):
            ax = axes[i - 1, j]
            if j >= i:
                ax.set_axis_off()
                continue
            if sim.any():
                ax.scatter(X[sim, j], X[sim, i], color=SIM_COLOR, s=6, alpha=0.6, label="simulation")
            if real.any():
                ax.scatter(X[real, j], X[real, i], color=REAL_COLOR, s=12, label="real")
            if recommendation is not None:
                ax.scatter([recommendation[j]], [recommendation[i]], color=MIN_COLOR, marker="*", s=90,
                           edgecolor="k", label="recommendation")
            ax.set_xlim(data.bounds[j])
            ax.set_ylim(data.bounds[i])
            ax.tick_params(labelsize=6)
            if i == d - 1:
                ax.set_xlabel(data.param_names[j], fontsize=8)
            if j == 0:
                ax.set_ylabel(data.param_names[i], fontsize=8)
    drawn_legend(axes[0, 0], fontsize=6)
    fig.suptitle(f"Queries in parameter space: {int(sim.sum())} sim, {int(real.sum())} real", fontsize=10)
    return fig


def fig_queries_pairs(path: Path, data: StudyData, recommendation: list[float] | None) -> Path:
    """:func:`draw_queries_pairs` written to ``path``."""
    return save_figure(draw_queries_pairs(data, recommendation), path)
