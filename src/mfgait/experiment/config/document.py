"""The whole experiment config: :class:`ExperimentConfig` (one dataclass per section), :func:`parse_config`
(the sections in order, each by its own parser) and :func:`load_config` (the file, its calibration, ``--set``)."""

from __future__ import annotations

import tomllib
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from mfgait.errors import ConfigError
from mfgait.experiment.config.calibration import (
    CalibrateConfig,
    calibration_path_for,
    merge_calibration,
    parse_calibrate,
)
from mfgait.experiment.config.cost import CostConfig, parse_cost
from mfgait.experiment.config.experiment import parse_experiment
from mfgait.experiment.config.model import ModelConfig, parse_model
from mfgait.experiment.config.overrides import apply_overrides
from mfgait.experiment.config.parameters import Parameter, parse_fixed_gains, parse_parameters
from mfgait.experiment.config.protocol import ProtocolConfig, parse_protocol
from mfgait.experiment.config.real import RealConfig, parse_real
from mfgait.experiment.config.robots import check_world_robots, set_robot
from mfgait.experiment.config.safety import SafetyConfig, parse_safety
from mfgait.experiment.config.sim import SimConfig, parse_sim, resolve_probes
from mfgait.experiment.config.sources import SourcesConfig, parse_sources
from mfgait.experiment.config.stop import StopConfig, parse_stop
from mfgait.experiment.config.table import Table

SECTIONS = ("experiment", "parameters", "fixed_gains", "sim", "real", "sources", "cost", "model", "stop",
            "calibrate", "safety", "protocol")
REQUIRED_SECTIONS = ("experiment", "parameters", "sources")


@dataclass
class ExperimentConfig:
    path: Path
    name: str
    plane: str
    seed: int
    method: str
    parameters: list[Parameter]
    fixed_gains: dict[str, float]
    sim: SimConfig
    real: RealConfig
    costs: dict[str, float]
    cost: CostConfig
    model: ModelConfig
    stop: StopConfig
    calibrate: CalibrateConfig
    calibration_path: Path | None = None  # the calibration file merged in, if any
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    source_rule: str = SourcesConfig.rule  # [sources] rule: MF-ES's source choice (mfgait.bo.methods.MultiFidelityES)
    protocol: ProtocolConfig = field(default_factory=ProtocolConfig)  # [protocol]: disturbances drawn per trial

    @property
    def transform(self) -> str:
        """The cost GP's output transform: ``[model] transform``, else log with falls as a constraint (the
        cost is then a positive measured integral) and identity with the thesis's clip."""
        if self.model.transform is not None:
            return self.model.transform
        return "log" if self.cost.falls == "constraint" else "identity"

    @property
    def names(self) -> list[str]:
        return [p.name for p in self.parameters]

    @property
    def bounds(self) -> list[tuple[float, float]]:
        return [(p.low, p.high) for p in self.parameters]

    @property
    def theta_max(self) -> list[float]:
        return list(self.cost.theta_max) if self.cost.theta_max is not None else [p.high for p in self.parameters]

    @property
    def lengthscales(self) -> list[float]:
        if self.model.lengthscales is not None:
            return list(self.model.lengthscales)
        return [abs(t) / 8.0 for t in self.theta_max]  # Sec. 5.2: l_i = theta_i,max / 8

    def gains(self, params: dict[str, float]) -> dict[str, float]:
        """The full gain set of a trial: the fixed gains plus the learned ones."""
        out = dict(self.fixed_gains)
        out.update({k: float(v) for k, v in params.items()})
        return out

    @property
    def model_prior(self) -> str:
        """The resolved [model] prior: "data" or "config" ("auto": "config" when s_tot was given or calibrated)."""
        if self.model.prior == "auto":
            return "config" if self.model.s_tot_given else "data"
        return self.model.prior

    def model_spec(self):
        """The :class:`mfgait.bo.ModelSpec` of this config (5.13: s_sim = kappa s_tot, s_eps = s_tot sqrt(1-k^2))."""
        from mfgait.bo import ModelSpec

        m = self.model
        # the data prior centres the lengthscales at width/4 unless the config gives them (mfgait.bo.hyperfit)
        data_prior = m.fit and self.model_prior == "data"
        return ModelSpec.from_thesis(
            m.s_tot,
            m.kappa,
            kernel=m.kernel,
            lengthscales=None if data_prior and m.lengthscales is None else self.lengthscales,
            alpha=m.alpha,
            mean_sim=m.mu_sim,
            mean_err=m.mu_eps,
            noise_sim=m.noise_sim,
            noise_real=m.noise_real,
            fit=m.fit,
            prior="data" if self.model_prior == "data" else "spec",
            coupling=m.coupling,
        )

    def stop_rule(self):
        from mfgait.bo import StopRule

        s = self.stop
        return StopRule(
            eps_kld=s.eps_kld, min_iter=s.min_iter, min_real=s.min_real, v=s.v, max_iter=s.max_iter,
            max_real=s.max_real, max_cost=s.max_cost, filter=s.filter,
        )

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able summary (stored with a study so that a report can show the setup)."""
        d = asdict(self)
        d["path"] = str(self.path)
        d["calibration_path"] = str(self.calibration_path) if self.calibration_path else None
        d["parameters"] = [asdict(p) for p in self.parameters]
        return d


def load_config(path: str | Path, *, use_calibration: bool = True, overrides: Sequence[str] = ()) -> ExperimentConfig:
    """Read and validate an experiment config; merge ``<config>.calibration.toml`` if it exists; then apply
    ``overrides`` (``SECTION.KEY=VALUE``, the command line's ``--set``: :func:`apply_overrides`)."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: config file not found")
    try:
        with path.open("rb") as fh:
            data = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read: {exc}") from None
    calibration_path = None
    if use_calibration:
        cal = calibration_path_for(path)
        if cal.is_file():
            data = merge_calibration(data, cal)
            calibration_path = cal
    data = apply_overrides(data, overrides)
    cfg = parse_config(data, path)
    cfg.calibration_path = calibration_path
    return cfg


def parse_config(data: dict, path: str | Path = "<config>") -> ExperimentConfig:
    """Validate a parsed TOML document (``path`` is used in messages only; relative world and robot paths are
    taken relative to its folder). The sections are read in a fixed order, so the first problem is reported."""
    path = Path(path)
    _check_sections(data, path)
    ex = parse_experiment(data["experiment"], path)
    parameters = parse_parameters(data["parameters"], path, ex.plane)
    fixed = parse_fixed_gains(data.get("fixed_gains", {}), path, parameters)
    sim = parse_sim(data.get("sim", {}), path)
    real = parse_real(data.get("real", {}), path)
    if sim.robot is not None:
        set_robot(sim, real, sim.robot, f"{path}: [sim] robot", path.parent)
    check_world_robots(sim, real, f"{path}: [sim] world", f"{path}: [real] world")
    sources = parse_sources(data["sources"], path)
    cost = parse_cost(data.get("cost", {}), path, len(parameters))
    resolve_probes(data.get("sim", {}), path, sim, cost.falls)
    model = parse_model(data.get("model", {}), path, len(parameters))
    stop = parse_stop(data.get("stop", {}), path)
    safety = parse_safety(data.get("safety", {}), path)
    calibrate = parse_calibrate(data.get("calibrate", {}), path)
    protocol = parse_protocol(data.get("protocol"), path)
    return ExperimentConfig(
        path=path, name=ex.name, plane=ex.plane, seed=ex.seed, method=ex.method, parameters=parameters,
        fixed_gains=fixed, sim=sim, real=real, costs=sources.costs, cost=cost, model=model, stop=stop,
        calibrate=calibrate, safety=safety, source_rule=sources.rule, protocol=protocol,
    )


def _check_sections(data: dict, path: Path) -> None:
    top = Table(path, "top level", data)
    for key in data:
        if key not in SECTIONS:
            raise ConfigError(f"{path}: unknown section [{key}] (known sections: {', '.join(SECTIONS)})")
        if not isinstance(data[key], dict):
            raise top.error(key, data[key], "expected a table ([section])")
    for required in REQUIRED_SECTIONS:
        if required not in data:
            raise ConfigError(f"{path}: missing section [{required}]")
