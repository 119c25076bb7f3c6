"""Figures of a study report (thesis Fig. 5.2, 5.3, 6.3 to 6.6 left), drawn with matplotlib's Agg backend.

Each function takes plain data (see :mod:`mfgait.report.series` and :mod:`mfgait.report.posterior`), writes one
PNG and returns its path. Colours follow the thesis: simulations blue, real experiments red, posterior mean
purple, lower bound grey, minimum estimate green, stop marker magenta.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from mfgait.report.data import StudyData  # noqa: E402
from mfgait.report.posterior import PosteriorSnapshot  # noqa: E402
from mfgait.report.series import KLDSeries, running_best  # noqa: E402

SIM_COLOR = "tab:blue"
REAL_COLOR = "tab:red"
MEAN_COLOR = "purple"
LOWER_COLOR = "0.45"
MIN_COLOR = "limegreen"
STOP_COLOR = "magenta"

THESIS_PENALTY = {"theta_max": 4.0, "s": 7.5, "lam": 0.75, "gamma": 6.0}


def _save(fig, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def _empty(path: Path, title: str, message: str) -> Path:
    fig, ax = plt.subplots(figsize=(6, 3))
    ax.set_title(title)
    ax.text(0.5, 0.5, message, ha="center", va="center", transform=ax.transAxes, wrap=True)
    ax.set_axis_off()
    return _save(fig, path)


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


def fig_penalty(path: Path, params: dict, origin: str, data: StudyData | None = None,
                recommendation: list[float] | None = None) -> Path:
    """Fig. 5.2: the penalty nu over the parameter norm; with a study, a rug of the evaluated parameter norms
    (sim blue, real red) and the recommendation's norm (green)."""
    tmax = np.atleast_1d(np.asarray(params["theta_max"], dtype=float))
    tnorm = float(np.linalg.norm(tmax))
    r = np.linspace(0.0, 1.25 * tnorm, 400)
    nu = penalty_values(r, float(params["s"]), float(params["gamma"]), float(params["lam"]), tnorm)
    fig, ax = plt.subplots(figsize=(6, 3.6))
    ax.plot(r, nu, color=REAL_COLOR, lw=2)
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
    ax.set_ylabel(r"$\nu(\theta)$")
    ax.set_title(
        f"Penalty (5.6): s={params['s']:g}, $\\gamma$={params['gamma']:g}, $\\lambda$={params['lam']:g}, "
        f"$\\|\\theta_{{max}}\\|$={tnorm:.3g}\n({origin})",
        fontsize=9,
    )
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return _save(fig, path)


def fig_kld(path: Path, series: KLDSeries) -> Path:
    """Fig. 5.3: raw and filtered KLD per iteration, the threshold and the iteration where it stops."""
    if len(series.raw) == 0:
        return _empty(path, "KLD (Fig. 5.3)", "no KLD values stored (no trials yet, or a method without ES)")
    fig, ax = plt.subplots(figsize=(7, 3.8))
    ax.plot(series.iterations, series.raw, color=SIM_COLOR, lw=1, marker=".", label=r"raw $E[\Delta H(\theta_t)]$")
    real = np.array([s == "real" for s in series.sources], dtype=bool)
    if real.any():
        ax.scatter(series.iterations[real], series.raw[real], color=REAL_COLOR, s=22, zorder=4,
                   label="raw, real query")
    ax.plot(series.iterations, series.filtered, color="tab:orange", lw=2, label="filtered $KLD_t$ (5.15)")
    if series.eps is not None:
        ax.axhline(series.eps, color="0.3", ls="--", lw=1, label=rf"$\varepsilon_{{KLD}}$ = {series.eps:g}")
    if series.stop_iteration is not None:
        ax.axvline(series.stop_iteration, color=STOP_COLOR, lw=2, label=f"stop at iteration {series.stop_iteration}")
    elif series.eps is not None:
        ax.text(0.99, 0.02, "threshold not reached", transform=ax.transAxes, ha="right", va="bottom", fontsize=8)
    pos = series.raw[series.raw > 0]
    if len(pos) and pos.max() / max(pos.min(), 1e-300) > 50:
        ax.set_yscale("log")
    ax.set_xlabel("iteration (complete evaluations)")
    ax.set_ylabel("KLD")
    ax.set_title("Expected KL divergence, raw and filtered")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return _save(fig, path)


def fig_evaluations(path: Path, counts: dict[str, np.ndarray]) -> Path:
    """Fig. 6.6 (left): cumulative number of evaluations per source."""
    n = len(counts["total"])
    if n == 0:
        return _empty(path, "Evaluations per source", "no complete evaluations yet")
    it = np.arange(1, n + 1)
    fig, ax = plt.subplots(figsize=(6, 3.8))
    ax.step(it, counts["sim"], where="post", color=SIM_COLOR, lw=2, label=f"simulation ({counts['sim'][-1]})")
    ax.step(it, counts["real"], where="post", color=REAL_COLOR, lw=2, label=f"real ({counts['real'][-1]})")
    share = 100.0 * counts["real"][-1] / n
    ax.set_title(f"Evaluations per source: {n} in total, {share:.1f}% real")
    ax.set_xlabel("iteration (complete evaluations)")
    ax.set_ylabel("cumulative evaluations")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return _save(fig, path)


def fig_costs(path: Path, data: StudyData) -> Path:
    """Cost per iteration by source with the running best of each source."""
    done = data.complete()
    if not done:
        return _empty(path, "Cost per iteration", "no complete evaluations yet")
    fig, ax = plt.subplots(figsize=(7, 3.8))
    for src, color, label in (("sim", SIM_COLOR, "simulation"), ("real", REAL_COLOR, "real")):
        pts = [t for t in done if t.source == src]
        if not pts:
            continue
        ax.scatter([t.number for t in pts], [t.cost for t in pts], color=color, s=14, label=label, zorder=3)
        nums, best = running_best(data.trials, src)
        ax.step(nums, best, where="post", color=color, lw=1.5, alpha=0.8, label=f"best {label} so far")
    fell = [t for t in done if t.user_attrs.get("fell")]
    if fell:
        ax.scatter([t.number for t in fell], [t.cost for t in fell], marker="x", color="k", s=40, zorder=4,
                   label="robot fell")
    fails = [t for t in data.trials if t.state in ("fail", "abandoned")]
    for t in fails:
        ax.axvline(t.number, color="0.7", lw=0.8, ls=":")
    ax.set_xlabel("trial number")
    ax.set_ylabel("cost")
    title = "Cost per iteration"
    if fails:
        title += f" (dotted: {len(fails)} failed/abandoned)"
    ax.set_title(title)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return _save(fig, path)


def _surface(ax, snap: PosteriorSnapshot, real_only: bool, names: list[str], zlim) -> None:
    G0, G1 = np.meshgrid(snap.g0, snap.g1)
    mean = snap.mean_real_only if real_only else snap.mean
    lower = snap.lower_real_only if real_only else snap.lower
    ax.plot_surface(G0, G1, mean, color=MEAN_COLOR, alpha=0.45, linewidth=0, antialiased=True)
    ax.plot_wireframe(G0, G1, lower, color=LOWER_COLOR, linewidth=0.4, rstride=3, cstride=3)
    sim = snap.delta == 0
    if not real_only and sim.any():
        ax.scatter(snap.X[sim, 0], snap.X[sim, 1], snap.y[sim], color=SIM_COLOR, s=10, depthshade=False)
    real = snap.delta == 1
    if real.any():
        ax.scatter(snap.X[real, 0], snap.X[real, 1], snap.y[real], color=REAL_COLOR, s=14, depthshade=False)
    if real_only:
        xm = snap.argmin_real_only if real.any() else None  # the flat prior has no meaningful minimum
    else:
        xm = snap.recommendation if snap.recommendation is not None else snap.argmin
    if xm is not None:
        i0 = int(np.argmin(np.abs(snap.g0 - xm[0])))
        i1 = int(np.argmin(np.abs(snap.g1 - xm[1])))
        ax.scatter([xm[0]], [xm[1]], [mean[i1, i0]], color=MIN_COLOR, s=60, edgecolor="k", depthshade=False)
    ax.set_xlabel(names[0], fontsize=7)
    ax.set_ylabel(names[1], fontsize=7)
    ax.set_zlim(*zlim)
    ax.tick_params(labelsize=6)
    ax.view_init(elev=28, azim=-125)


def _zlim(snaps: list[PosteriorSnapshot]) -> tuple[float, float]:
    lo = min(min(s.lower.min(), s.lower_real_only.min(), s.y.min() if len(s.y) else np.inf) for s in snaps)
    hi = max(max(s.mean.max(), s.mean_real_only.max(), s.y.max() if len(s.y) else -np.inf) for s in snaps)
    pad = 0.05 * (hi - lo if hi > lo else 1.0)
    return float(lo - pad), float(hi + pad)


def fig_posterior_sequence(path: Path, data: StudyData, snaps: list[PosteriorSnapshot]) -> Path:
    """Fig. 6.4 / 6.5: queries (top), the GP posterior used (middle), the posterior without sim data (bottom)."""
    if not snaps:
        return _empty(path, "GP posterior sequence", "no complete evaluations yet")
    n = len(snaps)
    fig = plt.figure(figsize=(3.8 * n, 12.5))
    fig.subplots_adjust(hspace=0.38, wspace=0.3)
    zlim = _zlim(snaps)
    names = data.param_names
    for j, snap in enumerate(snaps):
        ax = fig.add_subplot(3, n, j + 1)
        G0, G1 = np.meshgrid(snap.g0, snap.g1)
        cs = ax.contourf(G0, G1, snap.mean, levels=14, cmap="Purples_r", alpha=0.7)
        sim, real = snap.delta == 0, snap.delta == 1
        ax.scatter(snap.X[sim, 0], snap.X[sim, 1], color=SIM_COLOR, s=10, label="sim")
        ax.scatter(snap.X[real, 0], snap.X[real, 1], color=REAL_COLOR, s=16, label="real")
        xm = snap.recommendation if snap.recommendation is not None else snap.argmin
        ax.scatter([xm[0]], [xm[1]], color=MIN_COLOR, s=60, edgecolor="k", marker="*", label="min. estimate")
        ax.set_xlim(data.bounds[0]), ax.set_ylim(data.bounds[1])
        ax.set_title(f"iteration {snap.iteration}: {int(sim.sum())} sim, {int(real.sum())} real", fontsize=9)
        ax.set_xlabel(names[0], fontsize=7)
        ax.set_ylabel(names[1], fontsize=7)
        ax.tick_params(labelsize=6)
        fig.colorbar(cs, ax=ax, fraction=0.046, pad=0.02).ax.tick_params(labelsize=6)
        if j == 0:
            ax.legend(fontsize=6, loc="upper right")
        ax2 = fig.add_subplot(3, n, n + j + 1, projection="3d")
        _surface(ax2, snap, False, names, zlim)
        ax2.set_title("posterior (sim + real)", fontsize=8)
        ax3 = fig.add_subplot(3, n, 2 * n + j + 1, projection="3d")
        _surface(ax3, snap, True, names, zlim)
        ax3.set_title("hypothetical posterior, real data only", fontsize=8)
    fig.suptitle(
        "GP posterior of the real cost over iterations: blue sim, red real, purple mean, grey mean - 2 std, "
        "green minimum estimate",
        fontsize=10,
    )
    return _save(fig, path)


def fig_posterior_final(path: Path, data: StudyData, snap: PosteriorSnapshot) -> Path:
    """Fig. 6.3: the posterior after the last iteration, as a surface and as a map seen from above."""
    fig = plt.figure(figsize=(12, 5))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    _surface(ax, snap, False, data.param_names, _zlim([snap]))
    ax.set_title(f"posterior of the real cost after {snap.iteration} evaluations", fontsize=9)
    ax2 = fig.add_subplot(1, 2, 2)
    G0, G1 = np.meshgrid(snap.g0, snap.g1)
    cs = ax2.contourf(G0, G1, snap.mean, levels=18, cmap="Purples_r")
    ax2.contour(G0, G1, snap.std, levels=6, colors="0.3", linewidths=0.6)
    sim, real = snap.delta == 0, snap.delta == 1
    ax2.scatter(snap.X[sim, 0], snap.X[sim, 1], color=SIM_COLOR, s=10, label="simulation")
    ax2.scatter(snap.X[real, 0], snap.X[real, 1], color=REAL_COLOR, s=18, label="real")
    xm = snap.recommendation if snap.recommendation is not None else snap.argmin
    ax2.scatter([xm[0]], [xm[1]], color=MIN_COLOR, s=90, marker="*", edgecolor="k", label="minimum estimate")
    fig.colorbar(cs, ax=ax2, label="posterior mean (real)")
    ax2.set_xlabel(data.param_names[0])
    ax2.set_ylabel(data.param_names[1])
    ax2.set_title("posterior mean (colour) and std (grey contours)", fontsize=9)
    ax2.legend(fontsize=7)
    return _save(fig, path)


def fig_queries_pairs(path: Path, data: StudyData, recommendation: list[float] | None) -> Path:
    """Queries of a study with 3 or more parameters, as pairwise projections (sim blue, real red, the
    recommendation green): where the optimizer looked, with each source's share visible."""
    X, delta, _ = data.arrays()
    d = data.dim
    if len(X) == 0:
        return _empty(path, "Queries", "no complete evaluations yet")
    fig, axes = plt.subplots(d - 1, d - 1, figsize=(2.8 * (d - 1), 2.8 * (d - 1)), squeeze=False)
    for i in range(1, d):
        for j in range(d - 1):
            ax = axes[i - 1, j]
            if j >= i:
                ax.set_axis_off()
                continue
            sim, real = delta == 0, delta == 1
            ax.scatter(X[sim, j], X[sim, i], color=SIM_COLOR, s=6, alpha=0.6, label="sim")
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
    axes[0, 0].legend(fontsize=6)
    fig.suptitle(f"Queries in parameter space: {int((delta == 0).sum())} sim, {int((delta == 1).sum())} real",
                 fontsize=10)
    return _save(fig, path)
