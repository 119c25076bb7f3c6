"""``ModelSpec``: the JSON-able hyperparameters of the multi-fidelity GP (thesis Sec. 5.2)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np

from mfgait.bo.choices import COUPLINGS
from mfgait.bo.gp import MultiFidelityGP
from mfgait.bo.kernels import KERNELS, make_kernel

PRIORS = ("data", "spec")
AUTO_KERNEL = "auto"  # the kernel chosen by the fit's evidence among KERNEL_CANDIDATES (mfgait.bo.hyperfit)
KERNEL_CANDIDATES = KERNELS  # every kernel of mfgait.bo.kernels
UNFITTED_AUTO_KERNEL = "rq"  # "auto" without a fit (fit=False, or too few points to fit): the thesis's RQ
# "shared": always (4.20), the thesis; "fitted": rho fitted and the choice of mfgait.bo.sim_coupling
COUPLING_SHARED, COUPLING_FITTED = COUPLINGS


@dataclass
class ModelSpec:
    """Hyperparameters of the multi-fidelity GP (JSON-able).

    ``kernel="auto"`` (the default) lets the MAP fit choose the kernel: every kernel of
    ``KERNEL_CANDIDATES`` is fitted and the one with the highest log posterior at its MAP is used
    (:func:`mfgait.bo.hyperfit.fit_map`); an unfitted ``"auto"`` spec is the thesis's RQ. ``evidence`` is set
    on such a fitted spec: each candidate's log posterior. ``lengthscales=None`` means the thesis default
    width/8 per dimension (Sec. 5.2) for a fixed model;
    the same lengthscales and ``alpha`` are used for k_sim and k_eps. ``std_sim`` and ``std_err`` are the
    signal std of k_sim and k_eps; see :meth:`from_thesis` for the (s_tot, kappa) parametrization (5.13).

    ``fit=True`` (the default) replaces the hyperparameters by a MAP fit at every proposal
    (:func:`mfgait.bo.hyperfit.fit_map`, analytic gradients, warm start) around a prior centre:
    ``prior="data"`` (default) scales the centre by the history (:func:`mfgait.bo.hyperfit.data_prior`;
    then the spec's stds, noises and means are not used, its lengthscales only if given), ``prior="spec"``
    centres it on this spec's values. ``fit=False`` keeps this spec's values fixed, as the thesis (5.13):
    ``ModelSpec(fit=False)`` is the thesis's gait-scale model.
    ``fit_start`` is call-time state, not a setting: the previous proposal's fitted spec (its dict), set by
    the study to warm-start the fit. ``fitted_on`` is set on a fitted spec: the number of observations it
    was fitted on (None otherwise).

    ``coupling``: how the fit relates the simulation to the real cost. ``"shared"`` (the default): always
    (4.20), the thesis. ``"fitted"``: the fit also fits the simulation's weight ``rho`` (Kennedy and
    O'Hagan's ``f_real = rho f_sim + eps``) and keeps that model or the independent one (``rho = 0``, the
    real cost a GP of its own), whichever predicts the held-out real observations better
    (:mod:`mfgait.bo.sim_coupling`, which sets ``coupling_evidence``). Not the default: on the benchmark
    problems it lowers the harm of a wrong simulation but costs more where the simulation is right
    (benchmarks/RESULTS.md, "The simulation must pay"). A GP of the spec has ``f_real = rho f_sim + eps``
    (:class:`mfgait.bo.kernels.MultiFidelityKernel`): ``rho`` 1 is (4.20), 0 the independent model, whose
    error part has its own ``lengthscales_err`` (None: ``lengthscales``).
    """

    kernel: str = AUTO_KERNEL
    lengthscales: list[float] | None = None
    alpha: float = 0.25
    std_sim: float = 6.0
    std_err: float = 8.0
    mean_sim: float = 0.0
    mean_err: float = 0.0
    noise_sim: float = 0.1298  # the thesis's sigma_sim and sigma_eps (Sec. 5.2, with (5.13)'s s_sim = 6, s_eps = 8)
    noise_real: float = 5.3515
    fit: bool = True
    prior: str = "data"
    fit_start: dict | None = None
    fitted_on: int | None = None
    evidence: dict | None = None
    coupling: str = COUPLING_SHARED
    rho: float = 1.0
    lengthscales_err: list[float] | None = None
    coupling_evidence: dict | None = None

    def __post_init__(self) -> None:
        if self.prior not in PRIORS:
            raise ValueError(f"model prior must be one of {', '.join(PRIORS)}, got {self.prior!r}")
        if self.coupling not in COUPLINGS:
            raise ValueError(f"model coupling must be one of {', '.join(COUPLINGS)}, got {self.coupling!r}")
        if not (np.isfinite(self.rho) and self.rho >= 0):
            raise ValueError(f"model rho must be finite and >= 0, got {self.rho!r}")

    @classmethod
    def from_thesis(cls, s_tot: float, kappa: float, **kw: Any) -> ModelSpec:
        """s_sim = kappa s_tot, s_eps = s_tot sqrt(1 - kappa^2) (5.13)."""
        if not s_tot > 0:
            raise ValueError(f"s_tot must be > 0, got {s_tot}")
        if not 0.0 <= kappa <= 1.0:
            raise ValueError(f"kappa must be in [0, 1], got {kappa}")
        return cls(std_sim=kappa * s_tot, std_err=s_tot * float(np.sqrt(1.0 - kappa**2)), **kw)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> ModelSpec:
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"unknown model spec field(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}")
        return cls(**d)

    def resolved_kernel(self) -> str:
        """The kernel a GP of this spec uses: ``kernel``, or the thesis's RQ for an unfitted ``"auto"``."""
        return UNFITTED_AUTO_KERNEL if str(self.kernel).lower() == AUTO_KERNEL else self.kernel

    def resolved_lengthscales(self, bounds: np.ndarray) -> np.ndarray:
        """The lengthscales, or width/8 per dimension when unset (Sec. 5.2)."""
        bounds = np.asarray(bounds, dtype=float)
        if self.lengthscales is None:
            return (bounds[:, 1] - bounds[:, 0]) / 8.0
        ls = np.asarray(self.lengthscales, dtype=float).reshape(-1)
        if ls.size == 1:
            ls = np.full(bounds.shape[0], float(ls[0]))
        if ls.size != bounds.shape[0]:
            raise ValueError(f"model spec has {ls.size} lengthscales for {bounds.shape[0]} dimensions")
        return ls

    def build_gp(self, bounds: np.ndarray) -> MultiFidelityGP:
        """An unfitted :class:`MultiFidelityGP` with these hyperparameters."""
        ls = self.resolved_lengthscales(bounds)
        ls_err = ls if self.lengthscales_err is None else np.asarray(self.lengthscales_err, dtype=float).reshape(-1)
        return MultiFidelityGP(
            make_kernel(self.resolved_kernel(), ls, self.std_sim, self.alpha),
            make_kernel(self.resolved_kernel(), ls_err, self.std_err, self.alpha),
            mean_sim=self.mean_sim,
            mean_err=self.mean_err,
            noise_sim=self.noise_sim,
            noise_real=self.noise_real,
            rho=self.rho,
        )
