"""emukit's MultiInformationSourceEntropySearch on its linear multi-fidelity GP, cost-weighted.

Set up as emukit's multi-fidelity BO tutorial does:
- model: ``GPyLinearMultiFidelityModel`` with ``LinearMultiFidelityKernel([RBF, RBF])`` (ARD here, since
  our problems have up to 4 dimensions), i.e. f_real = rho * f_sim + d (Kennedy-O'Hagan) with rho fitted;
  one Gaussian noise per source; hyperparameters by maximum likelihood with restarts
  (``GPyMultiOutputWrapper(..., n_optimization_restarts)``);
- acquisition: ``MultiInformationSourceEntropySearch(model, space, num_representer_points=50) / Cost``
  (information gain per unit cost);
- optimizer: ``MultiSourceAcquisitionOptimizer(GradientAcquisitionOptimizer(space), space)`` with
  emukit's defaults (1000 random anchors per source, then L-BFGS-B).

Source index 0 is sim, 1 is real (the target). Inputs are scaled to the unit cube and outputs
standardized before the fit; lengthscales are bounded to [0.01, 2] in unit-cube units.
"""

from __future__ import annotations

import numpy as np
from benchmarks.peers.common import (
    PeerProposal,
    Stopwatch,
    check_history,
    from_unit,
    minimize_mean,
    standardize,
    to_unit,
)


class EmukitMisoES:
    """Adapter for emukit MISO-ES (see module docstring)."""

    name = "emukit-miso-es"

    def __init__(
        self,
        num_representer_points: int = 50,
        num_samples: int = 100,
        n_optimization_restarts: int = 5,
        num_anchor_samples: int = 1000,
    ) -> None:
        import emukit  # noqa: F401  (fail early when the extra is missing)
        import GPy  # noqa: F401

        self.num_representer_points = int(num_representer_points)
        self.num_samples = int(num_samples)
        self.n_optimization_restarts = int(n_optimization_restarts)
        self.num_anchor_samples = int(num_anchor_samples)

    # -- model -------------------------------------------------------------------------------
    def _fit(self, U: np.ndarray, delta: np.ndarray, ys: np.ndarray):
        import GPy
        from emukit.model_wrappers.gpy_model_wrappers import GPyMultiOutputWrapper
        from emukit.multi_fidelity.kernels import LinearMultiFidelityKernel
        from emukit.multi_fidelity.models import GPyLinearMultiFidelityModel

        d = U.shape[1]
        kernels = [GPy.kern.RBF(d, ARD=True), GPy.kern.RBF(d, ARD=True)]
        for k in kernels:
            k.lengthscale.constrain_bounded(0.01, 2.0, warning=False)
        mf_kernel = LinearMultiFidelityKernel(kernels)
        Xf = np.hstack([U, delta.reshape(-1, 1).astype(float)])
        gpy_model = GPyLinearMultiFidelityModel(Xf, ys.reshape(-1, 1), mf_kernel, n_fidelities=2)
        gpy_model.likelihood.Gaussian_noise.constrain_bounded(1e-6, 1.0, warning=False)
        gpy_model.likelihood.Gaussian_noise_1.constrain_bounded(1e-6, 1.0, warning=False)
        model = GPyMultiOutputWrapper(gpy_model, 2, self.n_optimization_restarts, verbose_optimization=False)
        model.optimize()
        return model

    @staticmethod
    def _real_mean(model, d: int):
        def mean_fn(Uq: np.ndarray) -> np.ndarray:
            Xq = np.hstack([Uq.reshape(-1, d), np.ones((len(Uq.reshape(-1, d)), 1))])
            return model.predict(Xq)[0].reshape(-1)

        return mean_fn

    def _recommend_unit(self, model, U: np.ndarray, delta: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        d = U.shape[1]
        return minimize_mean(self._real_mean(model, d), d, rng, starts=U[delta == 1])

    # -- protocol ----------------------------------------------------------------------------
    def propose(
        self,
        bounds: np.ndarray,
        costs: dict[str, float],
        X: np.ndarray,
        delta: np.ndarray,
        y: np.ndarray,
        seed: int,
    ) -> PeerProposal:
        from emukit.bayesian_optimization.acquisitions.entropy_search import MultiInformationSourceEntropySearch
        from emukit.core import ContinuousParameter, InformationSourceParameter, ParameterSpace
        from emukit.core.optimization import GradientAcquisitionOptimizer
        from emukit.core.optimization.multi_source_acquisition_optimizer import MultiSourceAcquisitionOptimizer

        bounds, X, delta, y = check_history(bounds, X, delta, y)
        d = bounds.shape[0]
        with Stopwatch() as fit_sw:
            model, U, rng = self._fit_seeded(bounds, X, delta, y, seed)
        with Stopwatch() as rec_sw:
            rec_u = self._recommend_unit(model, U, delta, rng)

        space = ParameterSpace(
            [ContinuousParameter(f"x{i}", 0.0, 1.0) for i in range(d)] + [InformationSourceParameter(2)]
        )
        with Stopwatch() as acq_sw:
            es = MultiInformationSourceEntropySearch(
                model, space, num_samples=self.num_samples, num_representer_points=self.num_representer_points
            )
            acquisition = es / _SourceCost([float(costs["sim"]), float(costs["real"])])
            es.update_parameters()
            optimizer = MultiSourceAcquisitionOptimizer(
                GradientAcquisitionOptimizer(space, num_samples=self.num_anchor_samples), space
            )
            x_new, acq_value = optimizer.optimize(acquisition)
        x_new = np.asarray(x_new).reshape(-1)
        source = "real" if int(round(x_new[-1])) == 1 else "sim"
        info = {
            "fit_s": fit_sw.wall,
            "acq_s": acq_sw.wall,
            "seconds": fit_sw.wall + acq_sw.wall,
            "cpu_s": fit_sw.cpu + acq_sw.cpu,
            "rec_s": rec_sw.wall,
            "rec_cpu_s": rec_sw.cpu,
            "acq_value": float(np.asarray(acq_value).reshape(-1)[0]),
            "rho": float(np.asarray(model.gpy_model.kern.scale).reshape(-1)[0]),
        }
        return PeerProposal(x=from_unit(x_new[:d], bounds), source=source, rec_x=from_unit(rec_u, bounds), info=info)

    def recommend(self, bounds: np.ndarray, X: np.ndarray, delta: np.ndarray, y: np.ndarray, seed: int) -> np.ndarray:
        """Minimizer of the real-source posterior mean after a fit on the history (problem coordinates)."""
        bounds, X, delta, y = check_history(bounds, X, delta, y)
        model, U, rng = self._fit_seeded(bounds, X, delta, y, seed)
        return from_unit(self._recommend_unit(model, U, delta, rng), bounds)

    def mean_function(self, bounds: np.ndarray, X: np.ndarray, delta: np.ndarray, y: np.ndarray, seed: int):
        """The fitted real-source posterior mean as a function of problem coordinates (for checks)."""
        bounds, X, delta, y = check_history(bounds, X, delta, y)
        model, _, _ = self._fit_seeded(bounds, X, delta, y, seed)
        _, m, s = standardize(y)
        f = self._real_mean(model, bounds.shape[0])
        return lambda Xq: m + s * f(to_unit(np.asarray(Xq, dtype=float).reshape(-1, bounds.shape[0]), bounds))

    def _fit_seeded(self, bounds: np.ndarray, X: np.ndarray, delta: np.ndarray, y: np.ndarray, seed: int):
        rng = np.random.default_rng(seed)
        np.random.seed(int(rng.integers(2**31 - 1)))  # emukit and emcee draw from numpy's global state
        U = to_unit(X, bounds)
        return self._fit(U, delta, standardize(y)[0]), U, rng


def _SourceCost(costs: list[float]):
    """emukit acquisition that returns the cost of the source in the last input column (tutorial's ``Cost``)."""
    from emukit.core.acquisition import Acquisition

    class SourceCost(Acquisition):
        def __init__(self, c: list[float]) -> None:
            self.costs = np.asarray(c, dtype=float)

        def evaluate(self, x: np.ndarray) -> np.ndarray:
            return self.costs[np.asarray(x)[:, -1].round().astype(int)][:, None]

        @property
        def has_gradients(self) -> bool:
            return True

        def evaluate_with_gradients(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            return self.evaluate(x), np.zeros(np.asarray(x).shape)

    return SourceCost(costs)
