"""``[model]``: the GP hyperparameters in the thesis's parametrization (Eq. 5.13) and the MAP fit's prior."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mfgait.bo.choices import COUPLINGS, KERNELS, TRANSFORMS
from mfgait.bo.spec import ModelSpec
from mfgait.experiment.config.table import Table

_SPEC = ModelSpec()  # the numerics' defaults: kernel, alpha, noises, prior means, fit
MODEL_PRIORS = ("auto", "data", "config")


@dataclass
class ModelConfig:
    """[model]: GP hyperparameters in the thesis's parametrization (5.13)."""

    kernel: str = _SPEC.kernel  # "auto": with fit, chosen by the evidence (bo.hyperfit); unfitted "rq"
    s_tot: float = 10.0
    kappa: float = 0.6
    lengthscales: list[float] | None = None  # None: theta_max / 8 per dimension
    alpha: float = _SPEC.alpha
    noise_sim: float = _SPEC.noise_sim
    noise_real: float = _SPEC.noise_real
    mu_sim: float = _SPEC.mean_sim
    mu_eps: float = _SPEC.mean_err
    fit: bool = _SPEC.fit  # MAP refit of lengthscales, signal stds and noises at every proposal (false: thesis, fixed)
    prior: str = "auto"  # centre of the fit's prior: "data" (scaled by the history), "config" (the values above),
    # "auto": "config" when [model] s_tot is set (by the config or a calibration file, i.e. measured), else "data"
    s_tot_given: bool = False
    transform: str | None = None  # "log" (GP of log J) or "identity"; None: log with falls = constraint
    coupling: str = _SPEC.coupling  # "shared" (4.20); "fitted": rho fitted, independent model if it predicts better
    # under an active [protocol]: the trial's disturbance class as an input of the cost model (an offset and a
    # landscape per class, mfgait.bo.covariate_offsets), the objective the protocol's expected cost
    disturbance_class: bool = True


def parse_model(data: Any, path: Path, n_parameters: int) -> ModelConfig:
    d = ModelConfig()
    mt = Table(path, "model", data)
    model = ModelConfig(
        kernel=mt.string("kernel", d.kernel, (*KERNELS, "auto")),
        s_tot=mt.number("s_tot", d.s_tot, positive=True),
        kappa=mt.number("kappa", d.kappa, nonneg=True),
        lengthscales=mt.finite_list("lengthscales", n_parameters, positive=True),
        alpha=mt.number("alpha", d.alpha, positive=True),
        noise_sim=mt.number("noise_sim", d.noise_sim, positive=True),
        noise_real=mt.number("noise_real", d.noise_real, positive=True),
        mu_sim=mt.number("mu_sim", d.mu_sim),
        mu_eps=mt.number("mu_eps", d.mu_eps),
        fit=mt.boolean("fit", d.fit),
        prior=mt.string("prior", d.prior, MODEL_PRIORS),
        s_tot_given=mt.has("s_tot"),
        transform=mt.string("transform", d.transform, TRANSFORMS),
        coupling=mt.string("coupling", d.coupling, COUPLINGS),
        disturbance_class=mt.boolean("disturbance_class", d.disturbance_class),
    )
    if model.kappa > 1:
        raise mt.error("kappa", model.kappa, "must be in [0, 1] (Eq. 5.13)")
    mt.finish()
    return model
