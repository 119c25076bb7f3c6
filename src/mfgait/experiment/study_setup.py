"""A study from an experiment config: its path, options and sources, the check that a resumed study still
matches the config (the cost setup, the parameters, the method; the settings it keeps), the calibration's real
trials, and the two sources' evaluators (the simulation batch, the real backend named by ``[real] backend``)."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import numpy as np

from mfgait.errors import ConfigError, StorageError
from mfgait.experiment import costing
from mfgait.experiment.config import ExperimentConfig, SafetyConfig
from mfgait.experiment.executors import check_executor
from mfgait.experiment.sim_eval import SimBatch
from mfgait.robot.base import RealBackend
from mfgait.robot.outcome import load_factory
from mfgait.study import Study, Trial


def default_study_path(cfg: ExperimentConfig, method: str) -> Path:
    """``runs/<name>-<method>.db`` under the current directory."""
    return Path("runs") / f"{cfg.name}-{method}.db"


def protocol(cfg: ExperimentConfig) -> dict[str, float]:
    return {"walk_in_place": cfg.cost.walk_in_place, "walk_forward": cfg.cost.walk_forward}


def make_sim_batch(cfg: ExperimentConfig, workers: int | None = None) -> SimBatch:
    n = workers if workers is not None else cfg.sim.workers
    return SimBatch(cfg.sim.runner, "sim", cfg.sim.world, protocol(cfg), cfg.plane,
                    workers=max(1, min(n, cfg.sim.trials + cfg.sim.probes)),  # more workers than trials would idle
                    executor=cfg.sim.executor, scheduler=cfg.sim.scheduler,
                    probe=cfg.sim.probe if cfg.sim.probes else None, trial_protocol=cfg.protocol)


def check_setup(cfg: ExperimentConfig) -> None:
    """Refuse what would fail only after the study was created: a runner that cannot be a trial-function
    factory (``[sim] runner``, imported here), an executor that is not installed."""
    load_factory(cfg.sim.runner)
    check_executor(cfg.sim.executor, cfg.sim.scheduler)


def make_real_backend(cfg: ExperimentConfig, study_path: Path, study: Study | None = None) -> RealBackend:
    """The backend named by ``[real] backend`` (the operator also takes answers from the dashboard through
    ``study``, see :mod:`mfgait.study.channel`)."""
    b = cfg.real.backend
    if b == "proxy":
        from mfgait.robot.proxy import ProxyBackend

        return ProxyBackend(cfg.sim.runner, cfg.real.world, protocol(cfg), cfg.plane)
    if b == "operator":
        from mfgait.robot.operator import OperatorConsole
        from mfgait.study import presence

        return OperatorConsole(j_max=lambda: costing.j_max(cfg, "real"),
                               channel=None if study is None else study.channel,
                               penalty_of=lambda p: costing.penalty(cfg, p),
                               stored_value=lambda p, integral, fell: costing.real_value(cfg, p, integral, fell),
                               dashboard_attached=lambda: bool(presence.attached(study_path)))
    if b == "sim":
        return SimAsReal(make_sim_batch(cfg))
    if b == "command":
        from mfgait.robot.command import CommandBackend

        workdir = study_path.with_name(study_path.stem + "-trials")
        return CommandBackend(cfg.real.command or [], workdir, cfg.real.params_via, cfg.real.timeout,
                              grace=cfg.real.grace_seconds)
    raise ConfigError(f"{cfg.path}: [real] backend = {b!r}: unknown")


class SimAsReal:
    """``[real] backend = "sim"``: the simulation source (N trials, averaged) stands in for the real one, for
    simulation-only runs (e.g. the KLD stop of thesis Fig. 5.3 with ``--method es``)."""

    name = "sim"

    def __init__(self, batch: SimBatch) -> None:
        self.batch = batch

    def close(self) -> None:
        self.batch.close()


def study_options(cfg: ExperimentConfig, method: str) -> dict[str, Any]:
    opts: dict[str, Any] = {
        "penalty": {"s": cfg.cost.s, "gamma": cfg.cost.gamma, "lambda": cfg.cost.lam, "theta_max": cfg.theta_max},
        "config": cfg.to_dict(),
        "falls": cfg.cost.falls,
        "transform": cfg.transform,
        "source_rule": cfg.source_rule,
    }
    if cfg.cost.falls == "constraint":
        opts.update(p_fall_real=cfg.safety.p_fall_real, p_fall_recommend=cfg.safety.p_fall_recommend)
        if cfg.safety.p_safe != SafetyConfig.p_safe:  # only when set: a study without it keeps its options
            opts["p_safe"] = cfg.safety.p_safe
        if cfg.sim.probes:
            opts["p_probe_fall"] = cfg.safety.p_probe_fall
        fm = {k: True for k, on in (("fit", cfg.safety.fit_fall_model), ("fit_err", cfg.safety.fit_fall_error)) if on}
        if fm:  # only when set: a study without them keeps the options it always had
            opts["fall_model"] = fm
        if cfg.safety.fall_budget is not None:  # the budget, and real trials placed where they teach
            opts.update(fall_budget=cfg.safety.fall_budget, real_teach=True)
    if cfg.protocol.active and cfg.model.disturbance_class:  # the trial's disturbance class, a cost model input
        opts["disturbance_class"] = {"classes": list(cfg.protocol.disturbances),
                                       "weights": list(cfg.protocol.weights or [1.0] * len(cfg.protocol.disturbances))}
    if method == "random":
        opts["rho"] = 0.125
    return opts


def open_study(cfg: ExperimentConfig, path: Path, method: str) -> tuple[Study, bool]:
    """Load the study at ``path`` (checking that it belongs to this config), or create it. Returns (study, new)."""
    if path.exists():
        study = Study.load(path)
        if study.read_only:
            study.close()
            raise StorageError(f"{path}: cannot learn in this study: {study.read_only}. `mfgait report` and "
                               "`mfgait trials` can read it; copy it to a writable folder to go on learning")
        if study.param_names != cfg.names or np.any(np.abs(study.bounds - np.array(cfg.bounds)) > 1e-12):
            study.close()
            raise ConfigError(
                f"{path}: this study learns {study.param_names} in {study.bounds.tolist()}, but {cfg.path} has "
                f"{cfg.names} in {[list(b) for b in cfg.bounds]}; use --study to choose another file"
            )
        if study.method != method:
            study.close()
            raise ConfigError(f"{path}: this study uses method {study.method!r}, not {method!r}; use --study "
                              "to choose another file")
        diff = _cost_setup_difference(cfg, study.options.get("config") or {})
        if diff is None:
            want = _study_sources(cfg, method)
            if want != study.sources:
                key = next(k for k in sorted(set(want) | set(study.sources)) if want.get(k) != study.sources.get(k))
                diff = (f"[sources] {key}", study.sources.get(key), want.get(key))
        if diff is not None:
            study.close()
            raise ConfigError(f"{path}: the study was made with {diff[0]} = {diff[1]!r}, but {cfg.path} now has "
                              f"{diff[2]!r}; the stored trials would not be comparable with new ones (cost, trial "
                              "seeds or world). Use --study to start another study")
        return study, False
    path.parent.mkdir(parents=True, exist_ok=True)
    study = Study.create(
        path,
        {p.name: (p.low, p.high) for p in cfg.parameters},
        _study_sources(cfg, method),
        method=method,
        model=cfg.model_spec(),
        stop=cfg.stop_rule(),
        seed=cfg.seed,
        options=study_options(cfg, method),
        name=cfg.name,
    )
    return study, True


def _study_sources(cfg: ExperimentConfig, method: str) -> dict[str, float]:
    """The study's sources and their costs u_i: Random Search and ES use the real source only."""
    return {"real": float(cfg.costs["real"])} if method in ("random", "es") else {k: float(v) for k, v in
                                                                                 cfg.costs.items()}


# what defines the cost, the trial seeds and the worlds: a resumed study must not change them
_COST_SETUP = (("plane",), ("seed",), ("fixed_gains",), ("sim", "trials"), ("sim", "average"), ("sim", "runner"),
               ("sim", "world"), ("real", "world"), ("cost", "s"), ("cost", "gamma"), ("cost", "lam"),
               ("cost", "theta_max"), ("cost", "psi_j"), ("cost", "walk_in_place"), ("cost", "walk_forward"),
               ("cost", "falls"), ("sim", "probes"), ("sim", "probe"), ("protocol",))


def _cost_setup_difference(cfg: ExperimentConfig, stored: dict) -> tuple[str, Any, Any] | None:
    """The first setting that defines the cost and differs between a stored config and ``cfg``."""
    now = cfg.to_dict()
    for keys in _COST_SETUP:
        a, b = stored, now
        for k in keys:
            a = a.get(k) if isinstance(a, dict) else None
            b = b.get(k) if isinstance(b, dict) else None
        if a is not None and a != b:
            if keys == ("seed",):
                return "[experiment] seed", a, b
            name = ".".join(keys).replace("cost.lam", "cost.lambda")
            return f"[{name.replace('.', '] ', 1)}" if "." in name else name, a, b
    return None


# the options a study fixes when it is created (study_options), by the config key they come from
_KEPT_OPTIONS = (("p_fall_real", "[safety] p_fall_real"), ("p_fall_recommend", "[safety] p_fall_recommend"),
                 ("p_probe_fall", "[safety] p_probe_fall"), ("p_safe", "[safety] p_safe"),
                 ("fall_model", "[safety] fit_fall_model"),
                 ("transform", "[model] transform"), ("source_rule", "[sources] rule"),
                 ("disturbance_class", "[model] disturbance_class"))


def kept_settings(cfg: ExperimentConfig, study: Study, method: str) -> list[tuple[str, Any, Any]]:
    """The settings a resumed study keeps from its creation although ``cfg`` (with its ``--set``s) now differs:
    (config key, the study's value, the config's value) for the stop rule and the model options of
    :func:`study_options` (the cost setup is refused instead, and the GP model has its own note)."""
    out: list[tuple[str, Any, Any]] = []
    now, stored = study_options(cfg, method), study.options
    for key, name in _KEPT_OPTIONS:
        a, b = stored.get(key), now.get(key)
        # a key missing in an older study means its default then (fall_model and disturbance_class are stored
        # only when set)
        if a != b and (key in stored or key in ("fall_model", "disturbance_class")):
            out.append((name, a, b))
    st_now, st_old = cfg.stop_rule().to_dict(), study.stop.to_dict()
    out += [(f"[stop] {k}", st_old.get(k), v) for k, v in st_now.items() if st_old.get(k) != v]
    return out


def with_study_model(cfg: ExperimentConfig, study: Study) -> ExperimentConfig:
    """A copy of ``cfg`` whose prior means are the study's stored ones (J_max, 5.11, must use the model the
    study was created with, even if a calibration file appeared since)."""
    out = copy.deepcopy(cfg)
    out.model.mu_sim = float(study.model.mean_sim)
    out.model.mu_eps = float(study.model.mean_err)
    out.cost.falls = study.fall_mode  # a study from before [cost] falls existed keeps the thesis's clip
    return out


def add_calibration_trials(cfg: ExperimentConfig, study: Study) -> list[Trial]:
    """Tell a new study the real experiments of its calibration (``[measured] real_trials`` of
    ``cfg.calibration_path``) as complete real trials at the default gains, valued like any real trial
    (5.7/5.8 then the clip 5.12; a fall is J_max). Returns the added trials (none without a calibration)."""
    import tomllib

    if cfg.calibration_path is None or "real" not in study.sources:
        return []
    path = Path(cfg.calibration_path)
    try:
        with path.open("rb") as fh:
            measured = tomllib.load(fh).get("measured") or {}
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read the calibration file ({exc})") from None
    runs = measured.get("real_trials") or []
    default = measured.get("default") or {}
    if not runs:
        return []
    if not isinstance(runs, list) or not isinstance(default, dict) or sorted(default) != sorted(cfg.names):
        raise ConfigError(f"{path}: [measured] default / real_trials do not match the config's parameters "
                          f"{cfg.names}; run `mfgait calibrate` again")
    params = {n: float(default[n]) for n in cfg.names}
    for n, lo, hi in zip(cfg.names, *zip(*cfg.bounds, strict=True), strict=True):
        if not lo <= params[n] <= hi:
            raise ConfigError(f"{path}: the calibration's default {n} = {params[n]:g} is outside the config's "
                              f"bounds [{lo:g}, {hi:g}]; run `mfgait calibrate` again")
    added = []
    have = {t.user_attrs.get("calibration_index") for t in study.trials}
    for k, run in enumerate(runs):
        if k in have:  # added by a run that was killed during the import
            continue
        if not isinstance(run, dict) or not isinstance(run.get("fell"), bool):
            raise ConfigError(f"{path}: [measured] real_trials[{k}] = {run!r} is not a calibration result")
        value, attrs = costing.real_value(cfg, params, run.get("cost"), run["fell"])
        attrs.update({"origin": "calibration", "calibration_file": str(path), "calibration_index": k,
                      **{key: run[key] for key in ("seed", "backend", "log_path") if key in run}})
        added.append(study.add_trial(params, "real", value, user_attrs=attrs))
    return added


def importing_calibration(cfg: ExperimentConfig, study: Study) -> bool:
    """A study made from this calibration whose trials so far are all calibration imports (the run that made
    it was killed during the import): the import goes on."""
    stored = (study.options.get("config") or {}).get("calibration_path")
    trials = study.trials
    return (cfg.calibration_path is not None and stored == str(cfg.calibration_path) and bool(trials)
            and all(t.user_attrs.get("origin") == "calibration" for t in trials))
