"""BoTorch's multi-fidelity acquisitions on a binary fidelity: qMultiFidelityMaxValueEntropy and qMFKG.

Set up as BoTorch's multi-fidelity tutorials do, with the fidelity restricted to {0, 1}:
- model: ``SingleTaskMultiFidelityGP(train_X, train_Y, data_fidelities=[d], outcome_transform=Standardize)``
  (Matern-5/2 ARD times the linear-truncated fidelity kernel; on s in {0, 1} it is a two-process model,
  the same structure as mfgait's k_sim + delta delta' k_err mirrored: the sim source carries the extra part),
  fitted by ``fit_gpytorch_mll`` (MAP with BoTorch's default priors); one homoscedastic noise;
- cost: ``AffineFidelityCostModel({d: c_real - c_sim}, fixed_cost=c_sim)`` and ``InverseCostWeightedUtility``;
- target fidelity s = 1 (real) via ``project_to_target_fidelity``;
- optimizer: ``optimize_acqf_mixed`` over ``fixed_features_list=[{d: 0}, {d: 1}]``.

BoTorch maximizes, so the adapters model ``-y``. Inputs are scaled to the unit cube.
``num_restarts``, ``raw_samples`` and (for KG) ``num_fantasies`` are constructor options; the values used
in a run are recorded in its JSON and in RESULTS.md.
"""

from __future__ import annotations

import numpy as np
from benchmarks.peers.common import PeerProposal, Stopwatch, check_history, from_unit, minimize_mean, to_unit


class _BotorchMF:
    name = "botorch-base"

    def __init__(self, num_restarts: int = 10, raw_samples: int = 512, maxiter: int = 200) -> None:
        import botorch  # noqa: F401  (fail early when the extra is missing)
        import torch  # noqa: F401

        self.num_restarts = int(num_restarts)
        self.raw_samples = int(raw_samples)
        self.maxiter = int(maxiter)

    def _fit(self, U: np.ndarray, delta: np.ndarray, y: np.ndarray):
        import torch
        from botorch.fit import fit_gpytorch_mll
        from botorch.models import SingleTaskMultiFidelityGP
        from botorch.models.transforms.outcome import Standardize
        from gpytorch.mlls import ExactMarginalLogLikelihood

        d = U.shape[1]
        train_X = torch.tensor(np.hstack([U, delta.reshape(-1, 1).astype(float)]), dtype=torch.double)
        train_Y = torch.tensor(-y.reshape(-1, 1), dtype=torch.double)
        model = SingleTaskMultiFidelityGP(train_X, train_Y, data_fidelities=[d], outcome_transform=Standardize(m=1))
        mll = ExactMarginalLogLikelihood(model.likelihood, model)
        fit_gpytorch_mll(mll)
        return model

    @staticmethod
    def _real_mean(model, d: int):
        import torch

        def mean_fn(Uq: np.ndarray) -> np.ndarray:
            Uq = np.asarray(Uq, dtype=float).reshape(-1, d)
            Xq = torch.tensor(np.hstack([Uq, np.ones((len(Uq), 1))]), dtype=torch.double)
            with torch.no_grad():
                return -model.posterior(Xq).mean.reshape(-1).numpy()  # mean of y = -(mean of -y)

        return mean_fn

    def _recommend_unit(self, model, U: np.ndarray, delta: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        d = U.shape[1]
        return minimize_mean(self._real_mean(model, d), d, rng, starts=U[delta == 1])

    def _acquisition(self, model, d: int, costs: dict[str, float], rec_u: np.ndarray, generator):
        raise NotImplementedError

    def propose(
        self,
        bounds: np.ndarray,
        costs: dict[str, float],
        X: np.ndarray,
        delta: np.ndarray,
        y: np.ndarray,
        seed: int,
    ) -> PeerProposal:
        import torch
        from botorch.optim.optimize import optimize_acqf_mixed

        bounds, X, delta, y = check_history(bounds, X, delta, y)
        d = bounds.shape[0]
        with Stopwatch() as fit_sw:
            model, U, rng = self._fit_seeded(bounds, X, delta, y, seed)
        with Stopwatch() as rec_sw:
            rec_u = self._recommend_unit(model, U, delta, rng)
        with Stopwatch() as acq_sw:
            acqf = self._acquisition(model, d, costs, rec_u)
            box = torch.stack([torch.zeros(d + 1, dtype=torch.double), torch.ones(d + 1, dtype=torch.double)])
            cand, value = optimize_acqf_mixed(
                acqf,
                bounds=box,
                q=1,
                num_restarts=self.num_restarts,
                raw_samples=self.raw_samples,
                fixed_features_list=[{d: 0.0}, {d: 1.0}],
                options={"maxiter": self.maxiter, "batch_limit": 5},
            )
        x_new = cand.detach().numpy().reshape(-1)
        source = "real" if x_new[-1] > 0.5 else "sim"
        info = {
            "fit_s": fit_sw.wall,
            "acq_s": acq_sw.wall,
            "seconds": fit_sw.wall + acq_sw.wall,
            "cpu_s": fit_sw.cpu + acq_sw.cpu,
            "rec_s": rec_sw.wall,
            "rec_cpu_s": rec_sw.cpu,
            "acq_value": float(value.detach().reshape(-1)[0]),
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
        f = self._real_mean(model, bounds.shape[0])
        return lambda Xq: f(to_unit(np.asarray(Xq, dtype=float).reshape(-1, bounds.shape[0]), bounds))

    def _fit_seeded(self, bounds: np.ndarray, X: np.ndarray, delta: np.ndarray, y: np.ndarray, seed: int):
        import torch

        rng = np.random.default_rng(seed)
        torch.manual_seed(int(rng.integers(2**31 - 1)))
        U = to_unit(X, bounds)
        return self._fit(U, delta, y), U, rng

    @staticmethod
    def _cost_utility(d: int, costs: dict[str, float]):
        from botorch.acquisition.cost_aware import InverseCostWeightedUtility
        from botorch.models.cost import AffineFidelityCostModel

        c_sim, c_real = float(costs["sim"]), float(costs["real"])
        cost_model = AffineFidelityCostModel(fidelity_weights={d: c_real - c_sim}, fixed_cost=c_sim)
        return InverseCostWeightedUtility(cost_model=cost_model)

    @staticmethod
    def _project(d: int):
        from botorch.acquisition.utils import project_to_target_fidelity

        def project(X):
            return project_to_target_fidelity(X=X, target_fidelities={d: 1.0}, d=d + 1)

        return project


class BotorchMFMES(_BotorchMF):
    """qMultiFidelityMaxValueEntropy with BoTorch's defaults (10 Gumbel max-value samples, 128 y samples)
    and a candidate set of ``n_candidates`` uniform points (max values are sampled at their real-source projection)."""

    name = "botorch-mf-mes"

    def __init__(self, n_candidates: int = 1000, num_restarts: int = 10, raw_samples: int = 512, maxiter: int = 200):
        super().__init__(num_restarts=num_restarts, raw_samples=raw_samples, maxiter=maxiter)
        self.n_candidates = int(n_candidates)

    def _acquisition(self, model, d: int, costs: dict[str, float], rec_u: np.ndarray):
        import torch
        from botorch.acquisition.max_value_entropy_search import qMultiFidelityMaxValueEntropy

        candidate_set = torch.rand(self.n_candidates, d + 1, dtype=torch.double)
        return qMultiFidelityMaxValueEntropy(
            model,
            candidate_set,
            cost_aware_utility=self._cost_utility(d, costs),
            project=self._project(d),
        )


class BotorchMFKG(_BotorchMF):
    """qMultiFidelityKnowledgeGradient (one-shot) with ``current_value`` = the max of the real-source
    posterior mean of ``-y`` (found by the common recommendation rule), as BoTorch's tutorial does."""

    name = "botorch-mf-kg"

    def __init__(self, num_fantasies: int = 32, num_restarts: int = 5, raw_samples: int = 128, maxiter: int = 200):
        super().__init__(num_restarts=num_restarts, raw_samples=raw_samples, maxiter=maxiter)
        self.num_fantasies = int(num_fantasies)

    def _acquisition(self, model, d: int, costs: dict[str, float], rec_u: np.ndarray):
        import torch
        from botorch.acquisition.knowledge_gradient import qMultiFidelityKnowledgeGradient

        x_rec = torch.tensor(np.append(rec_u, 1.0).reshape(1, -1), dtype=torch.double)
        with torch.no_grad():
            current_value = model.posterior(x_rec).mean.reshape(())
        return qMultiFidelityKnowledgeGradient(
            model,
            num_fantasies=self.num_fantasies,
            current_value=current_value,
            cost_aware_utility=self._cost_utility(d, costs),
            project=self._project(d),
        )
