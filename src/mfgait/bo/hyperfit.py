"""MAP fit of the multi-fidelity GP hyperparameters, with analytic gradients (the default model).

Parameters fitted (in log space): one lengthscale per input dimension (ARD), shared by k_sim and k_eps;
the signal stds ``std_sim`` and ``std_err``; the noise stds ``noise_sim`` and ``noise_real``. The
constant means and the RQ ``alpha`` stay fixed (the means come from the prior centre, see below).

Why k_sim and k_eps share the lengthscales: the error latent is seen only through the real
observations, typically 5-30 points against hundreds of simulations, so d extra error lengthscales
would be set by the prior rather than the data; sharing them lets the many simulations inform the
error's smoothness too, keeps the thesis's kernel (Sec. 5.2 uses one set for both) and one distance
matrix for both parts.

Objective: ``log p(y | X, delta, h) + log p(h)`` with a log-normal prior of std ``prior_log_std`` (log
units) around a *centre* and a box of ``+-box`` log units around it (lengthscales at most
``LS_MAX_WIDTHS`` box widths). The gradient of the log marginal
likelihood is R&W (Rasmussen & Williams 2006) eq. (5.9),
``d/dh log p(y|X,h) = 1/2 tr((alpha alpha^T - K^-1) dK/dh)``, for the MF kernel (4.20)
``k = s_sim^2 P(r2) + delta delta' s_eps^2 P(r2)`` (P the SE or RQ profile, r2 the ARD distance):
``dK/dlog s_sim = 2 s_sim^2 P``, ``dK/dlog s_eps = 2 s_eps^2 (delta delta') o P``,
``dK/dlog l_j = (s_sim^2 + delta delta' s_eps^2) o Q o (x_j - x_j')^2 / l_j^2`` with ``Q = -2 dP/dr2``:
``Q = P`` (SE), ``Q = P / (1 + r2 / (2 alpha))`` (RQ) or ``Q = 5/3 (1 + s) exp(-s)``, ``s = sqrt(5 r2)``
(Matern-5/2), and the noise terms on the diagonal. The lengthscale traces are
reduced to matrix-vector products, so one evaluation costs a Cholesky, ``K^-1`` and O(n^2 d).

The prior centre (``ModelSpec.prior``):

- ``"data"`` (the default, :func:`data_prior`): scaled by the history itself, so any problem's units
  work without hand tuning. ``mean_sim``/``std_sim``: mean and std of the simulated values (of all
  values without simulations). ``mean_err``/``std_err``: mean and std of real minus the predicted
  simulation at the real points (the sim-only GP of the centre), std at least 5% of ``std_sim``; with
  fewer than 3 real points (or no simulations) ``std_err = std_sim / 2``, the stated fraction; without
  real points ``mean_err`` is the spec's (0 by default, a calibration's measured offset in experiments).
  Noises: 10% of the source's signal std (a signal-to-noise ratio of 10, the order of BoTorch's
  default noise prior on standardized data). Lengthscales: the spec's if given, else a quarter of the
  box width per dimension (the order of BoTorch's Gamma(3, 6) lengthscale prior on the unit cube, mode
  1/3, mean 1/2; the thesis's fixed width/8 is the short end, one prior std below).
- ``"spec"``: the spec's own values (e.g. a calibration's), as the thesis's hand-set values.

Warm start and refit cadence (stateless): :func:`fit_map` takes the previous proposal's fitted spec
(``ModelSpec.fit_start``, set per call by the study from the last proposal's ``info["fitted_spec"]``)
and starts one L-BFGS-B run there; without one it runs ``n_starts`` starts (the centre plus seeded
perturbations). With a warm start fitted on ``m`` observations and ``n`` now, the fit is redone when
``n <= REFIT_ALWAYS_UNTIL`` or ``n >= (1 + REFIT_GROWTH) m``; otherwise the previous values are reused
(the MAP moves by O(1/n) per observation, and one evaluation costs O(n^3)). See :func:`needs_refit`.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from scipy.linalg import cho_solve, lapack
from scipy.optimize import minimize

from mfgait.bo.gp import MultiFidelityGP, robust_cholesky
from mfgait.bo.spec import AUTO_KERNEL, COUPLING_FITTED, KERNEL_CANDIDATES, ModelSpec

REFIT_ALWAYS_UNTIL = 300  # observations: up to here every proposal refits (median 0.05 s at n=150, 4-D, loaded machine)
REFIT_GROWTH = 0.05  # beyond: refit when the history grew by 5% since the last fit
STD_ERR_FRAC = 0.5  # data prior: std_err = this * std_sim with fewer than 3 real points
STD_ERR_MIN_FRAC = 0.05  # data prior: std_err at least 5% of std_sim
NOISE_FRAC = 0.1  # data prior: noise = 10% of the source's signal std
LS_FRAC = 0.25  # data prior: lengthscale = width / 4 unless the spec gives lengthscales
# Lengthscales at most 2 box widths: beyond that the kernel is nearly quadratic over the box in that dimension,
# so predictions barely change, but the Gram and representer covariances become near-singular (chosen after
# seeing EP for p_min fail to converge in 2 of 4 proposals at n = 1000, 4-D, with fitted lengthscales of 2.4-3.6
# widths; with this cap it converged in all 4; emukit's peer setup here bounds lengthscales to 2 widths too).
LS_MAX_WIDTHS = 2.0
# The simulation's weight rho (f_real = rho f_sim + eps, Kennedy and O'Hagan 2000): prior N(1, RHO_PRIOR_STD^2),
# centred on the thesis's rho = 1 with one unit of spread (the log parameters' prior std is 1 as well), bounded
# to [0, 1 + box]: a negative weight (a simulation that is right backwards) is not a model of a simulator.
RHO_PRIOR_STD = 1.0
_LOG2PI = math.log(2.0 * math.pi)


# ----------------------------------------------------------------------------- parametrization
def _pack(spec: ModelSpec, bounds: np.ndarray, with_rho: bool = False) -> np.ndarray:
    """The fit's parameters: the logs of (lengthscales..., std_sim, std_err, noise_sim, noise_real) and, with
    ``with_rho``, the simulation's weight ``rho`` itself (it may be 0)."""
    ls = spec.resolved_lengthscales(bounds)
    v = np.r_[ls, spec.std_sim, spec.std_err, spec.noise_sim, spec.noise_real].astype(float)
    tiny = 1e-12 * max(spec.std_sim, spec.std_err, 1e-300)
    t = np.log(np.maximum(v, max(tiny, 1e-300)))
    return np.r_[t, float(spec.rho)] if with_rho else t


def _unpack(spec: ModelSpec, theta: np.ndarray, d: int, n: int) -> ModelSpec:
    """The spec at ``theta`` (:func:`_pack`). A fitted ``rho`` keeps the real prior mean of ``spec``
    (``rho mean_sim + mean_err`` is held at ``mean_sim + mean_err``: the fit does not move the means)."""
    e = np.exp(theta[: d + 4])
    out = replace(spec, lengthscales=e[:d].tolist(), std_sim=float(e[d]), std_err=float(e[d + 1]),
                  noise_sim=float(e[d + 2]), noise_real=float(e[d + 3]), fit=False, fit_start=None,
                  fitted_on=int(n))
    if theta.size > d + 4:
        rho = float(theta[d + 4])
        out = replace(out, rho=rho, mean_err=float(spec.mean_err + (1.0 - rho) * spec.mean_sim))
    return out


def fits_rho(spec: ModelSpec, delta: np.ndarray) -> bool:
    """Whether the fit of ``spec`` on sources ``delta`` fits ``rho``: ``coupling = "fitted"`` and both sources in
    the data (with one source alone ``rho`` is not identified)."""
    d = np.asarray(delta, dtype=float)
    return spec.coupling == COUPLING_FITTED and bool(np.any(d == 0)) and bool(np.any(d == 1))


# ----------------------------------------------------------------------------- prior centre
def data_prior(spec: ModelSpec, bounds: np.ndarray, X: np.ndarray, delta: np.ndarray, y: np.ndarray) -> ModelSpec:
    """The data-scaled prior centre (module docstring) as a ModelSpec with the spec's kernel and alpha."""
    bounds = np.asarray(bounds, dtype=float)
    width = bounds[:, 1] - bounds[:, 0]
    X = np.asarray(X, dtype=float).reshape(-1, bounds.shape[0])
    delta = np.asarray(delta).reshape(-1).astype(bool)
    y = np.asarray(y, dtype=float).reshape(-1)
    ls = spec.resolved_lengthscales(bounds) if spec.lengthscales is not None else LS_FRAC * width
    sim, real = ~delta, delta
    base = y[sim] if np.sum(sim) >= 2 else y
    if base.size == 0:
        return replace(spec, lengthscales=np.asarray(ls, dtype=float).tolist())
    mean_sim = float(np.mean(base))
    if base.size >= 2:  # the spread of the values; a constant history keeps a tiny, positive scale
        std_sim = max(float(np.std(base, ddof=1)), 1e-6 * max(abs(mean_sim), 1.0))
    else:  # one value: its magnitude is the only scale there is
        std_sim = abs(mean_sim) if mean_sim != 0 else 1.0
    # without both sources the error's mean cannot be estimated: the spec's (0 by default; a calibration's)
    mean_err, std_err = (float(spec.mean_err) if not np.any(real) else 0.0), STD_ERR_FRAC * std_sim
    if np.sum(sim) >= 2 and np.any(real):
        gp = MultiFidelityGP(*_kernels(spec, ls, std_sim, 0.0), mean_sim=mean_sim,
                             noise_sim=NOISE_FRAC * std_sim).fit(X[sim], np.zeros(int(np.sum(sim))), y[sim])
        diff = y[real] - gp.predict_mean(X[real], np.zeros(int(np.sum(real))))
        mean_err = float(np.mean(diff))
        if diff.size >= 3:
            std_err = max(float(np.std(diff, ddof=1)), STD_ERR_MIN_FRAC * std_sim)
    return replace(spec, lengthscales=np.asarray(ls, dtype=float).tolist(), mean_sim=mean_sim, mean_err=mean_err,
                   std_sim=std_sim, std_err=std_err, noise_sim=NOISE_FRAC * std_sim,
                   noise_real=NOISE_FRAC * math.hypot(std_sim, std_err))


def _kernels(spec: ModelSpec, ls: np.ndarray, s_sim: float, s_err: float):
    from mfgait.bo.kernels import make_kernel

    k = spec.resolved_kernel()
    return make_kernel(k, ls, s_sim, spec.alpha), make_kernel(k, ls, s_err, spec.alpha)


def prior_centre(spec: ModelSpec, bounds: np.ndarray, X: np.ndarray, delta: np.ndarray, y: np.ndarray) -> ModelSpec:
    """The centre of the hyperprior: :func:`data_prior` for ``prior="data"``, else ``spec`` itself."""
    if spec.prior == "data":
        return data_prior(spec, bounds, X, delta, y)
    return spec


# ----------------------------------------------------------------------------- likelihood and gradient
def _profiles(kernel: str, alpha: float, U: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The kernel profile ``P(r2)`` and ``Q = -2 dP/dr2`` of the scaled inputs ``U`` (rows x / l)."""
    sq = np.einsum("ij,ij->i", U, U)
    r2 = U @ U.T  # scaled squared distances, in place
    r2 *= -2.0
    r2 += sq[:, None]
    r2 += sq[None, :]
    np.maximum(r2, 0.0, out=r2)
    np.fill_diagonal(r2, 0.0)
    if kernel == "se":
        r2 *= -0.5
        P = np.exp(r2, out=r2)
        return P, P.copy()
    if kernel == "matern52":  # Q = -2 dP/dr2 = 5/3 (1 + s) exp(-s), s = sqrt(5 r2)
        s = np.sqrt(5.0 * r2, out=r2)
        ex = np.exp(-s)
        Q = (1.0 + s) * ex
        P = Q + (s * s / 3.0) * ex
        Q *= 5.0 / 3.0
        return P, Q
    r2 *= 0.5 / alpha
    r2 += 1.0
    P = np.power(r2, -alpha)
    return P, np.divide(P, r2, out=r2)


class _LML:
    """log p(y | X, delta, theta) and its gradient in the fit's parameters (:func:`_pack`) for one data set.

    With ``theta`` of size d + 5 the last entry is ``rho``: ``K = (a a') o s_sim^2 P + (delta delta') o
    s_eps^2 P`` with ``a = 1`` (sim), ``rho`` (real), so ``dK/drho = (delta a' + a delta') o s_sim^2 P``."""

    def __init__(self, kernel: str, alpha: float, bounds: np.ndarray, X: np.ndarray, delta: np.ndarray,
                 resid: np.ndarray) -> None:
        self.kernel = kernel.lower()
        self.alpha = float(alpha)
        self.X = np.asarray(X, dtype=float)
        self.delta = np.asarray(delta, dtype=float).reshape(-1)
        self.real = self.delta > 0.5
        self.resid = np.asarray(resid, dtype=float).reshape(-1)
        self.n, self.d = self.X.shape
        self.n_real = int(np.sum(self.real))

    def __call__(self, theta: np.ndarray) -> tuple[float, np.ndarray]:
        d, n, r = self.d, self.n, self.real
        e = np.exp(theta[: d + 4])
        ls, s2s, s2e = e[:d], e[d] ** 2, e[d + 1] ** 2
        fit_rho = theta.size > d + 4
        rho = float(theta[d + 4]) if fit_rho else 1.0
        nv = np.where(r, e[d + 3] ** 2, e[d + 2] ** 2)
        U = self.X / ls
        P, Q = _profiles(self.kernel, self.alpha, U)
        av = np.where(r, rho, 1.0)
        A = np.outer(av, av) if fit_rho else None  # a a'
        K = P * s2s  # K = (s_sim^2 a a' + delta delta' s_eps^2) o P
        if A is not None:
            K *= A
        rr = np.ix_(r, r) if self.n_real else None
        if rr is not None:
            K[rr] += s2e * P[rr]
        share = (n - self.n_real + rho * rho * self.n_real) / n  # mean of a^2: the floor's sim part
        floor = MultiFidelityGP.noise_floor_rel * (s2s * share + s2e * self.n_real / n)
        floored = nv < floor
        K[np.diag_indices(n)] += np.maximum(nv, floor)
        L, _ = robust_cholesky(K)
        a = cho_solve((L, True), self.resid, check_finite=False)
        lml = -0.5 * float(self.resid @ a) - float(np.log(np.diag(L)).sum()) - 0.5 * n * _LOG2PI
        W, info = lapack.dpotri(L, lower=1, overwrite_c=1)  # K^-1 in the lower triangle
        if info != 0:
            raise np.linalg.LinAlgError("dpotri failed")
        W = np.tril(W)
        W += W.T
        W[np.diag_indices(n)] *= 0.5
        W *= -1.0
        W += np.outer(a, a)  # W = alpha alpha' - K^-1, R&W (5.9): d lml / dh = 1/2 tr(W dK/dh)
        g = np.empty(d + 5 if fit_rho else d + 4)
        wdiag = np.diag(W).copy()
        Q *= W  # W o Q
        P *= W  # W o P
        PA = P * A if A is not None else P
        g[d] = s2s * float(PA.sum())  # 1/2 tr(W 2 s^2 (a a') o P)
        g[d + 1] = s2e * float(P[rr].sum()) if rr is not None else 0.0
        g[d + 2] = float(np.sum(wdiag * nv * (~r & ~floored)))
        g[d + 3] = float(np.sum(wdiag * nv * (r & ~floored)))
        if fit_rho:  # 1/2 tr(W (delta a' + a delta') o s^2 P) = s^2 (sum_{sim, real} + rho sum_{real, real}) W o P
            g[d + 4] = s2s * (float(P[np.ix_(~r, r)].sum()) + rho * float(P[rr].sum()) if rr is not None else 0.0)
        if np.any(floored):  # floor = 1e-8 mean(diag) depends on the signal stds (and rho)
            fw = 0.5 * float(np.sum(wdiag[floored])) * MultiFidelityGP.noise_floor_rel
            g[d] += fw * 2.0 * s2s * share
            g[d + 1] += fw * 2.0 * s2e * self.n_real / n
            if fit_rho:
                g[d + 4] += fw * s2s * 2.0 * rho * self.n_real / n
        # M = W o S o Q; 1/2 tr(W dK/dlog l_j) = 1/2 sum_ab M_ab (u_aj - u_bj)^2 = sum_a m_a u_aj^2 - u_j' M u_j
        wq_rr = Q[rr] if rr is not None else None
        M = Q
        M *= s2s
        if A is not None:
            M *= A
        if rr is not None:
            M[rr] += s2e * wq_rr
        m = M.sum(axis=1)
        g[:d] = (m @ (U * U)) - np.einsum("ij,ij->j", U, M @ U)
        return lml, g


def log_posterior(spec: ModelSpec, bounds: np.ndarray, X: np.ndarray, delta: np.ndarray, y: np.ndarray) -> float:
    """log marginal likelihood of the data under ``spec`` (no prior term)."""
    return spec.build_gp(bounds).fit(X, delta, y).log_marginal_likelihood()


def lml_and_gradient(spec: ModelSpec, bounds: np.ndarray, X: np.ndarray, delta: np.ndarray,
                     y: np.ndarray, with_rho: bool = False) -> tuple[float, np.ndarray]:
    """log p(y | X, delta, spec) and its gradient w.r.t. the log of (lengthscales..., std_sim, std_err,
    noise_sim, noise_real) and, with ``with_rho``, ``rho`` (the prior means held as they are), R&W eq. (5.9)."""
    bounds = np.asarray(bounds, dtype=float)
    X = np.asarray(X, dtype=float).reshape(-1, bounds.shape[0])
    delta = np.asarray(delta, dtype=float).reshape(-1)
    mean = (1.0 + delta * (spec.rho - 1.0)) * spec.mean_sim + delta * spec.mean_err
    resid = np.asarray(y, dtype=float).reshape(-1) - mean
    theta = _pack(spec, bounds, with_rho or spec.rho != 1.0)
    lml, g = _LML(spec.kernel, spec.alpha, bounds, X, delta, resid)(theta)
    return lml, g if with_rho else g[: bounds.shape[0] + 4]


# ----------------------------------------------------------------------------- the fit
def needs_refit(start: ModelSpec | None, n: int) -> bool:
    """Refit cadence: always without a warm start or up to REFIT_ALWAYS_UNTIL observations; beyond,
    when the history grew by REFIT_GROWTH since the warm start's fit."""
    if start is None or start.fitted_on is None or n <= REFIT_ALWAYS_UNTIL:
        return True
    return n >= (1.0 + REFIT_GROWTH) * start.fitted_on or n < start.fitted_on


def _warm(spec: ModelSpec, d: int) -> ModelSpec | None:
    raw = spec.fit_start
    if not raw:
        return None
    try:
        start = ModelSpec.from_dict(dict(raw))
    except (TypeError, ValueError):
        return None
    if start.lengthscales is None or len(start.lengthscales) != d:
        return None
    if start.kernel != spec.kernel and not (spec.kernel == AUTO_KERNEL and start.kernel in KERNEL_CANDIDATES):
        return None
    return start


def fit_map(
    spec: ModelSpec,
    bounds: np.ndarray,
    X: np.ndarray,
    delta: np.ndarray,
    y: np.ndarray,
    n_starts: int = 2,
    prior_log_std: float = 1.0,
    box: float = 3.0,
    maxiter: int = 60,
    seed: int = 0,
) -> ModelSpec:
    """MAP hyperparameters as a new :class:`ModelSpec` (``fit=False``, ``fitted_on = n``).

    Warm start: ``spec.fit_start`` (a fitted spec's dict); the cadence of :func:`needs_refit` may return
    it unchanged. The prior centre is :func:`prior_centre`; L-BFGS-B with the analytic gradient.

    ``spec.kernel == "auto"``: type-II model selection over the kernel family (Rasmussen & Williams 2006,
    Sec. 5.2 and 5.4: compare models by their marginal likelihood, here its MAP value with the same
    hyperprior for every kernel). Each kernel of ``KERNEL_CANDIDATES`` is fitted (from the warm start's
    values when there is one, whichever kernel it had) and the kernel with the highest
    ``log p(y | X, h) + log p(h)`` at its MAP is returned, with every candidate's value in ``evidence``. The
    thesis fixes the RQ kernel with alpha = 0.25 for the robot's cost; a smooth analytic function is far
    more probable under the SE kernel (its real-minus-sim error too), and a kernel the data disfavour
    spreads what a few real points say about the error latent over too short a range: the
    recommendation then stays at the simulation's optimum.
    """
    bounds = np.asarray(bounds, dtype=float)
    d = bounds.shape[0]
    X = np.asarray(X, dtype=float).reshape(-1, d)
    delta = np.asarray(delta, dtype=float).reshape(-1)
    y = np.asarray(y, dtype=float).reshape(-1)
    n = X.shape[0]
    start = _warm(spec, d)
    if start is not None and not needs_refit(start, n):
        return replace(start, fit=False, fit_start=None)
    kw = {"n_starts": n_starts, "prior_log_std": prior_log_std, "box": box, "maxiter": maxiter, "seed": seed}
    if spec.kernel != AUTO_KERNEL:
        return _fit_kernel(spec, start, bounds, X, delta, y, **kw)[0]
    fits = {k: _fit_kernel(replace(spec, kernel=k), None if start is None else replace(start, kernel=k),
                           bounds, X, delta, y, **kw) for k in KERNEL_CANDIDATES}
    best = max(KERNEL_CANDIDATES, key=lambda k: fits[k][1])  # ties -> the first listed
    return replace(fits[best][0], evidence={k: float(v) for k, (_, v) in fits.items()})


def _fit_kernel(spec: ModelSpec, start: ModelSpec | None, bounds: np.ndarray, X: np.ndarray, delta: np.ndarray,
                y: np.ndarray, n_starts: int, prior_log_std: float, box: float, maxiter: int,
                seed: int) -> tuple[ModelSpec, float]:
    """The MAP fit of one kernel (``spec.kernel``) and its log posterior ``log p(y|h) + log p(h)`` (the
    normal prior's constant dropped, the same for every kernel)."""
    d, n = bounds.shape[0], X.shape[0]
    centre_spec = replace(prior_centre(replace(spec, fit_start=None), bounds, X, delta, y), rho=1.0)
    with_rho = fits_rho(spec, delta)
    centre = _pack(centre_spec, bounds, with_rho)
    resid = y - (centre_spec.mean_sim + delta * centre_spec.mean_err)
    lml = _LML(spec.kernel, spec.alpha, bounds, X, delta, resid)
    var: float | np.ndarray = prior_log_std**2
    if with_rho:
        var = np.full(centre.size, prior_log_std**2)
        var[-1] = RHO_PRIOR_STD**2

    def objective(theta: np.ndarray) -> tuple[float, np.ndarray]:
        try:
            val, g = lml(theta)
        except (np.linalg.LinAlgError, ValueError, FloatingPointError):
            return 1e300, np.zeros_like(theta)
        diff = theta - centre
        f = -(val - 0.5 * (float(np.sum(diff * diff / var)) if with_rho else float(diff @ diff) / var))
        if not np.isfinite(f) or not np.all(np.isfinite(g)):
            return 1e300, np.zeros_like(theta)
        return f, -(g - diff / var)

    lo, hi = centre - box, centre + box
    if with_rho:
        lo[-1] = 0.0
    width = bounds[:, 1] - bounds[:, 0]
    hi[:d] = np.maximum(np.minimum(hi[:d], np.log(LS_MAX_WIDTHS * width)), lo[:d] + 1e-9)
    if start is not None:
        starts = [np.clip(_pack(start, bounds, with_rho), lo, hi)]
    else:
        rng = np.random.default_rng(seed)
        starts = [centre] + [np.clip(centre + 0.5 * rng.standard_normal(centre.size), lo, hi)
                             for _ in range(max(n_starts - 1, 0))]
    best_theta, best_val = starts[0], objective(starts[0])[0]
    with np.errstate(over="ignore", under="ignore", divide="ignore", invalid="ignore"):
        for s in starts:
            res = minimize(objective, s, jac=True, method="L-BFGS-B", bounds=list(zip(lo, hi, strict=True)),
                           options={"maxiter": maxiter})
            if res.fun < best_val:
                best_theta, best_val = np.asarray(res.x, dtype=float), float(res.fun)
    return _unpack(centre_spec, best_theta, d, n), -best_val


def fitted(spec: ModelSpec, bounds: np.ndarray, X: np.ndarray, delta: np.ndarray, y: np.ndarray,
           min_points: int = 3) -> ModelSpec:
    """The hyperparameters a proposal uses when ``spec.fit``: :func:`fit_map` with at least ``min_points``
    observations, else the prior centre itself (fewer points identify nothing); ``fit=False`` either way."""
    if np.asarray(y).size >= min_points:
        return fit_map(spec, bounds, X, delta, y)
    centre = prior_centre(replace(spec, fit_start=None), bounds, X, delta, y)
    return replace(centre, fit=False, fit_start=None, fitted_on=None)
