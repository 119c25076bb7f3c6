"""The learning loop of ``mfgait learn``: a study run to its stop rule over the two sources.

Each iteration asks the study for a trial (parameters and source, chosen by MF-ES (4.21) or Random
Search), evaluates it (simulation: N trials in worker processes; real: the configured backend),
and tells the study the cost, committed before the next proposal. A trial asked but never told (the
process was killed) is pending in the study; the next run evaluates it first (the simulation batch
is re-run with the same seeds; the operator is asked again), so no evaluation is lost or duplicated.
"""

from __future__ import annotations

import copy
import sys
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from mfgait import interrupts
from mfgait.bo.fall_calibration import FallCalibration
from mfgait.bo.fall_calibration import check as check_fall_calibration
from mfgait.errors import AbortRequested, ConfigError, MfgaitError, RepeatedFailures, StorageError
from mfgait.experiment import costing
from mfgait.experiment.config import ExperimentConfig
from mfgait.experiment.executors import check_executor
from mfgait.experiment.sim_eval import PROBE_STREAM, REAL_STREAM, SIM_STREAM, SimBatch, trial_seed
from mfgait.robot.base import RealBackend, RealRequest, RealResult, TrialFailed
from mfgait.robot.outcome import load_factory
from mfgait.study import Study, Trial

MAX_CONSECUTIVE_FAILURES = 3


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
                    probe=cfg.sim.probe if cfg.sim.probes else None)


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

        return OperatorConsole(j_max=lambda: costing.j_max(cfg, "real"), channel=study,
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
        if cfg.sim.probes:
            opts["p_probe_fall"] = cfg.safety.p_probe_fall
        if cfg.safety.fit_fall_model:  # only when set: a study without it keeps the options it always had
            opts["fall_model"] = {"fit": True}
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
               ("cost", "falls"), ("sim", "probes"), ("sim", "probe"))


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
                 ("p_probe_fall", "[safety] p_probe_fall"), ("fall_model", "[safety] fit_fall_model"),
                 ("transform", "[model] transform"), ("source_rule", "[sources] rule"))


def kept_settings(cfg: ExperimentConfig, study: Study, method: str) -> list[tuple[str, Any, Any]]:
    """The settings a resumed study keeps from its creation although ``cfg`` (with its ``--set``s) now differs:
    (config key, the study's value, the config's value) for the stop rule and the model options of
    :func:`study_options` (the cost setup is refused instead, and the GP model has its own note)."""
    out: list[tuple[str, Any, Any]] = []
    now, stored = study_options(cfg, method), study.options
    for key, name in _KEPT_OPTIONS:
        a, b = stored.get(key), now.get(key)
        # a key missing in an older study means its default then (only fall_model is stored only when set)
        if a != b and (key in stored or key == "fall_model"):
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


def _importing_calibration(cfg: ExperimentConfig, study: Study) -> bool:
    """A study made from this calibration whose trials so far are all calibration imports (the run that made
    it was killed during the import): the import goes on."""
    stored = (study.options.get("config") or {}).get("calibration_path")
    trials = study.trials
    return (cfg.calibration_path is not None and stored == str(cfg.calibration_path) and bool(trials)
            and all(t.user_attrs.get("origin") == "calibration" for t in trials))


def real_fall_record(study: Study) -> tuple[list[float], list[bool]]:
    """The study's real trials proposed under the fall constraint (those whose proposal stored a predicted
    ``p_fall``), by number: their predictions and whether the robot fell (``user_attrs["fell"]``)."""
    real = [t for t in study.complete_trials() if t.source == "real" and t.info.get("p_fall") is not None]
    return [float(t.info["p_fall"]) for t in real], [bool(t.user_attrs.get("fell")) for t in real]


def real_fall_calibration(study: Study) -> FallCalibration | None:
    """The calibration check (:mod:`mfgait.bo.fall_calibration`) over :func:`real_fall_record`, or None when
    there is no such trial."""
    p, fell = real_fall_record(study)
    return check_fall_calibration(p, fell) if p else None


@dataclass
class LearnSummary:
    stop_reason: str | None
    aborted: bool = False
    iterations: int = 0
    n_sim: int = 0
    n_real: int = 0
    n_failed: int = 0
    real_falls: int = 0
    fall_calibration: FallCalibration | None = None  # the real falls against the fall model's predictions
    total_cost: float = 0.0
    recommendation: dict | None = None
    best_real: dict | None = None
    seconds: float = 0.0
    evaluated_now: int = 0
    study_path: Path | None = None
    extra: dict = field(default_factory=dict)


class Learner:
    """Runs one study to its stop rule. ``sim`` and ``real`` may be replaced (tests, custom setups)."""

    def __init__(
        self,
        cfg: ExperimentConfig,
        study: Study,
        sim: SimBatch | None,
        real: RealBackend,
        out: TextIO | None = None,
    ) -> None:
        self.cfg = cfg
        self.study = study
        self.sim = sim
        self.real = real
        self.out = out if out is not None else sys.stdout

    def say(self, text: str) -> None:
        self.out.write(text + "\n")
        self.out.flush()

    # ------------------------------------------------------------------ loop
    def run(self) -> LearnSummary:
        t0 = time.perf_counter()
        study = self.study
        evaluated = 0
        failures = 0
        aborted = False
        pend = study.pending()
        if pend:
            self.say(f"resuming: {len(pend)} pending trial(s) (asked, never told) will be evaluated first: "
                     + ", ".join(f"#{t.number} ({t.source})" for t in pend))
        while True:
            pend = study.pending()
            if pend:
                trial = pend[0]
                rerun = True
            else:
                reason = study.should_stop()
                if reason is not None:
                    break
                with interrupts.deferred():  # a Ctrl-C waits for the proposal to be stored (see interrupts)
                    trial = study.ask()
                rerun = False
                self.warn_no_real(trial)
            try:
                ok = self.evaluate(trial, rerun=rerun)
            except AbortRequested as exc:
                study.abandon(trial, f"aborted: {exc}")
                self.say(f"aborted: {exc}; trial #{trial.number} abandoned. Rerun the same command to go on.")
                aborted = True
                break
            evaluated += 1
            if ok:
                failures = 0
            else:
                failures += 1
                if failures >= MAX_CONSECUTIVE_FAILURES:
                    raise RepeatedFailures(
                        f"{failures} trials in a row failed (last: {study.trial(trial.number).reason}); "
                        "stopping. Fix the backend and rerun the same command to go on."
                    )
        summary = self.summary(aborted=aborted, seconds=time.perf_counter() - t0, evaluated=evaluated)
        self.print_summary(summary)
        return summary

    # ------------------------------------------------------------------ one trial
    def evaluate(self, trial: Trial, rerun: bool = False) -> bool:
        """Evaluate and tell (or fail) one trial; print its progress line. False if the trial failed."""
        t0 = time.perf_counter()
        if trial.source == "sim":
            if self.sim is None:
                raise ConfigError("this study asks for simulations but no simulation source is set up")
            return self._evaluate_sim(trial, rerun, t0, self.sim, "sim")
        return self._evaluate_real(trial, rerun, t0)

    def _evaluate_sim(self, trial: Trial, rerun: bool, t0: float, batch: SimBatch, source: str) -> bool:
        gains = self.cfg.gains(trial.params)
        seeds = [trial_seed(self.cfg.seed, SIM_STREAM, trial.number, k) for k in range(self.cfg.sim.trials)]
        n_probes = self.cfg.sim.probes if source == "sim" else 0  # the sim standing in for the robot: no probes
        probe_seeds = [trial_seed(self.cfg.seed, PROBE_STREAM, trial.number, k) for k in range(n_probes)]
        try:
            runs = batch.run(gains, seeds, probe_seeds)
            outcomes, probes = runs[:len(seeds)], runs[len(seeds):]
        except Exception as exc:  # the trial function (or its worker) failed: a failed trial, never a pending one
            return self._fail(trial, f"simulation: {_describe(exc)}", t0, {"rerun": rerun, **_trace(exc)})
        try:
            value, attrs = costing.sim_value(self.cfg, trial.params, outcomes, source, probes)
        except Exception as exc:  # e.g. a NaN cost: nothing wrong is stored, the trial fails
            why = str(exc) if type(exc) is ValueError else _describe(exc)
            return self._fail(trial, f"simulation: {why}", t0,
                              {"runs": [o.to_dict() for o in outcomes], "rerun": rerun})
        attrs["rerun"] = rerun
        attrs["seconds"] = time.perf_counter() - t0
        if source == "real":
            attrs["backend"] = "sim"
            attrs["fell"] = bool(attrs["falls"])
        done = self.study.tell(trial, value, user_attrs=attrs)
        note = f"{attrs['falls']}/{len(outcomes)} fell" if attrs["falls"] else f"{len(outcomes)} runs"
        if probes:
            note += f", probe {attrs['probe_falls']}/{len(probes)} fell"
        self.progress(done, note, time.perf_counter() - t0)
        return True

    def _evaluate_real(self, trial: Trial, rerun: bool, t0: float) -> bool:
        if isinstance(self.real, SimAsReal):
            return self._evaluate_sim(trial, rerun, t0, self.real.batch, "real")
        request = self.real_request(trial)
        try:
            result = self.real.run(request)
        except AbortRequested:
            raise
        except Exception as exc:  # TrialFailed, or any other error of the backend
            return self._real_failed(trial, exc, rerun, t0)
        return self._tell_real(trial, result, rerun, t0)

    def real_request(self, trial: Trial) -> RealRequest:
        """What the real backend is given for ``trial``: its gains and protocol, the GP's predictions."""
        return RealRequest(
            number=trial.number,
            params=dict(trial.params),
            gains=self.cfg.gains(trial.params),
            plane=self.cfg.plane,
            seed=trial_seed(self.cfg.seed, REAL_STREAM, trial.number),
            protocol=protocol(self.cfg),
            predicted_real=_stored_prediction(trial, "real") or self.predict(trial.params, 1),
            predicted_sim=(_stored_prediction(trial, "sim") or self.predict(trial.params, 0))
            if "sim" in self.study.sources else None,
            p_fall=trial.info.get("p_fall"),
            fall_check=None if (cal := real_fall_calibration(self.study)) is None else cal.to_dict(),
            penalty=costing.penalty(self.cfg, trial.params),
            n_real_done=self.n_real(),
            max_real=self.study.stop.max_real,
        )

    def _real_failed(self, trial: Trial, exc: BaseException, rerun: bool, t0: float) -> bool:
        """A real backend's exception as a failed trial: ``TrialFailed`` with its message, anything else (the
        trial ran, or not, but must not repeat) with its type and traceback. Never for ``AbortRequested``."""
        if isinstance(exc, TrialFailed):
            return self._fail(trial, str(exc), t0, {"rerun": rerun})
        return self._fail(trial, f"{self.real.name} backend: {_describe(exc)}", t0, {"rerun": rerun, **_trace(exc)})

    def _tell_real(self, trial: Trial, result: RealResult, rerun: bool, t0: float) -> bool:
        """Tell (or fail) a real trial from its backend's result (the sequential and the asynchronous loop)."""
        if result.params is not None and result.params != trial.params:  # the operator edited the gains
            params = self.study.validate_params(result.params)  # within the bounds, before anything changes
            self.study.abandon(trial, "edited by the operator: the gains run are the next trial's")
            edited = self.study.ask(params, "real")
            result.detail["edited_from"] = trial.number
            trial = edited
        if result.kind == "skip":
            done = self.study.fail(trial, "skipped by the operator", user_attrs={"skipped": True, **result.detail})
            self.progress(done, "skipped by the operator (trial marked failed)", time.perf_counter() - t0)
            return True
        try:
            value, attrs = costing.real_value(self.cfg, trial.params, result.cost, result.fell)
        except Exception as exc:  # e.g. a NaN cost
            why = str(exc) if type(exc) is ValueError else _describe(exc)
            return self._fail(trial, f"{self.real.name}: {why}", t0, {"rerun": rerun})
        attrs.update({"backend": self.real.name, "log_path": result.log_path, "detail": result.detail,
                      "rerun": rerun, "seconds": time.perf_counter() - t0})
        done = self.study.tell(trial, value, user_attrs=attrs)
        fell_note = "FELL (cost unknown: a fall constraint point)" if attrs.get("cost_known") is False else \
            "FELL (cost clipped to J_max)"
        self.progress(done, fell_note if result.fell else "", time.perf_counter() - t0)
        if result.fell:
            self.warn_if_miscalibrated()
        return True

    def warn_if_miscalibrated(self) -> None:
        """After a real fall: warn when the robot has fallen significantly more often than the fall model
        predicted (:mod:`mfgait.bo.fall_calibration`)."""
        cal = real_fall_calibration(self.study)
        if cal is not None and cal.under_predicts:
            self.say(f"WARNING: the robot fell in {cal.observed} of {cal.n} real trials where the fall model "
                     f"expected {cal.expected:.2f} falls (P(>= {cal.observed}) = {cal.p_value:.3g}): the fall model, "
                     "taught mostly by the simulation, under-predicts where this robot falls; consider stopping, "
                     "or a lower [safety] p_fall_real")

    def _fail(self, trial: Trial, reason: str, t0: float, attrs: dict) -> bool:
        done = self.study.fail(trial, reason, user_attrs=attrs)
        self.progress(done, f"FAILED: {reason}", time.perf_counter() - t0)
        return False

    # ------------------------------------------------------------------ model helpers
    def predict(self, params: dict[str, float], delta: int) -> tuple[float, float] | None:
        """The model's (mean, std) of the cost of a source at ``params``, in cost units (None for Random
        Search): the study's own models now (:meth:`mfgait.study.Study.model_after`)."""
        if self.study.method == "random":
            return None
        x = np.array([[params[n] for n in self.study.param_names]])
        try:
            pred = self.study.model_after(None).cost(x, "real" if delta == 1 else "sim")
        except (ValueError, np.linalg.LinAlgError):
            return None
        return float(pred["mean"][0]), float(pred["std"][0])

    def n_real(self) -> int:
        """Real experiments made (complete or excluded: what ``max_real`` counts)."""
        return sum(1 for t in self.study.spent_trials() if t.source == "real")

    # ------------------------------------------------------------------ display
    def header(self, new: bool) -> None:
        cfg = self.cfg
        s = self.study
        learned = ", ".join(f"{p.name} in [{p.low:g}, {p.high:g}]" for p in cfg.parameters)
        self.say(f"{'new' if new else 'resumed'} study {s.path} ({s.method}, seed {s.seed}): {cfg.name}, "
                 f"{cfg.plane} plane, learning {learned}")
        srcs = ", ".join(f"{k} u={v:g}" for k, v in s.sources.items())
        sim = f"sim = {cfg.sim.average} of {cfg.sim.trials} trials {_where(self.sim)}; "
        self.say(f"  sources: {srcs}; {sim if 'sim' in s.sources else ''}real = {cfg.real.backend}")
        st = s.stop
        if s.method == "random":  # no model: no KLD (5.14) to stop on, no fall constraint to respect
            self.say(f"  stop: max_iter={st.max_iter}, max_real={st.max_real}, max_cost={st.max_cost} (Random Search "
                     "has no model, so no KLD stop)")
            self.say("  falls: recorded, not modelled (Random Search proposes uniformly, without a fall constraint); "
                     "its recommendation is the best observed real trial")
        else:
            self.say(f"  stop: eps_kld={st.eps_kld} after {st.min_iter} it, max_iter={st.max_iter}, "
                     f"max_real={st.max_real}, max_cost={st.max_cost}")
        if s.method != "random" and s.fall_mode == "constraint":
            self.say(f"  falls: a learned constraint (real trials only where P(fall) <= "
                     f"{s.options.get('p_fall_real', 0.05):g}); cost model: {s.options.get('transform', 'identity')}")
        elif s.method != "random":
            self.say("  falls: clipped to J_max (the thesis)")
        if cfg.calibration_path:
            self.say(f"  model from calibration file {cfg.calibration_path}")
        self.say(" it  source  params                          cost      KLD raw/filt    real r:s    recommendation -> "
                 "predicted real cost   (r:s = (max dH_real / u_real) / (max dH_sim / u_sim); real when >= 1)")

    def warn_no_real(self, t: Trial) -> None:
        """At the first MF-ES proposal of a study without real data: state the running ratio (see
        :func:`source_ratio`) and warn when it is below 1 and the budget leaves fewer than WARN_MIN_SIMS
        simulations (see there), so that no real experiment is likely."""
        if getattr(self, "_warned", False) or self.study.method != "mfes" or "sim" not in self.study.sources:
            return
        self._warned = True
        r = source_ratio(t.info)
        if r is None or r >= 1.0 or self.n_real() > 0:
            return
        budget = sim_budget(self.study)
        if budget is not None and budget < WARN_MIN_SIMS:
            self.say(f"warning: a real experiment is worth {r:.2f} of its cost in simulations now (MF-ES (4.21) "
                     f"runs one at >= 1) and this study has no real data; its budget leaves at most {budget} "
                     f"simulations, fewer than the {WARN_MIN_SIMS} that every recorded run needed before its first "
                     "real experiment, so it is unlikely to run any (docs/config.md, [sources]). A larger budget, "
                     "real data (e.g. an evaluation at the default gains) or a smaller u_real / u_sim changes that.")
        else:
            self.say(f"note: r:s = {r:.2f} at the start; MF-ES runs real experiments once it reaches 1")

    def progress(self, t: Trial, note: str, seconds: float) -> None:
        """One line per iteration (trial number, source, params, cost, KLD, real used, recommendation)."""
        params = " ".join(f"{v:7.4f}" for v in t.params.values())
        cost = f"{t.value:9.4f}" if t.value is not None else f"{t.state:>9}"
        kr, kf = t.info.get("kld_raw"), t.info.get("kld_filtered")
        kld = f"{_g(kr)}/{_g(kf)}"
        rec = t.info.get("recommendation") or {}
        if rec.get("x") is not None and rec.get("mean") is not None:
            rx = "[" + ", ".join(f"{v:.3f}" for v in rec["x"]) + "]"
            rtxt = f"{rx} -> {rec['mean']:.3f} +- {rec.get('std') or 0.0:.2f}"
        elif rec.get("mean") is None and (best := self.study.best_real()) is not None:
            # no model (Random Search): the recommendation is the best observed real trial, including this row's
            # (the proposal's stored one was made before this trial was told)
            rx = "[" + ", ".join(f"{v:.3f}" for v in best.params.values()) + "]"
            rtxt = f"{rx} (best observed {best.value:.3f})"
        else:
            rtxt = "-"
        max_real = self.study.stop.max_real
        real = f"{self.n_real()}/{max_real if max_real is not None else '-'}"
        ratio = source_ratio(t.info)
        real += f" {ratio:5.2f}" if ratio is not None else "      "
        pf = t.info.get("p_fall")
        if pf is not None:
            rtxt += f"  P(fall) {float(pf):.3f}"
            if rec.get("p_fall") is not None:
                rtxt += f" (rec {float(rec['p_fall']):.3f})"
        ask = t.info.get("seconds_propose")
        timing = f"{seconds:.1f} s" + (f", ask {ask:.1f} s" if isinstance(ask, int | float) else "")
        self.say(f"{t.number:3d}  {t.source:<6}  {params:<30}  {cost}  {kld:<15} {real:>5}  {rtxt}"
                 f"  ({timing}){'  ' + note if note else ''}")

    def summary(self, aborted: bool, seconds: float, evaluated: int) -> LearnSummary:
        s = self.study
        done = s.complete_trials()
        real = [t for t in done if t.source == "real"]
        best = s.best_real()
        rec = None
        try:
            rec = s.recommend()
        except (ValueError, np.linalg.LinAlgError, RuntimeError):
            rec = None
        return LearnSummary(
            stop_reason=s.stop_reason if not aborted else None,
            aborted=aborted,
            iterations=len(done),
            n_sim=len(done) - len(real),
            n_real=len(real),
            n_failed=sum(1 for t in s.trials if t.state == "fail"),
            real_falls=sum(1 for t in real if t.user_attrs.get("fell")),
            fall_calibration=real_fall_calibration(s),
            total_cost=s.total_cost(),
            recommendation=rec,
            best_real=None if best is None else {"number": best.number, "params": best.params, "cost": best.value},
            seconds=seconds,
            evaluated_now=evaluated,
            study_path=s.path,
        )

    def print_summary(self, sm: LearnSummary) -> None:
        self.say("")
        if sm.aborted:
            self.say("stopped: aborted by the operator (rerun to go on)")
        else:
            self.say(f"stopped: {sm.stop_reason}")
        self.say(f"  {sm.iterations} evaluations ({sm.n_sim} sim, {sm.n_real} real; {sm.n_failed} failed), "
                 f"total cost {sm.total_cost:g}, real falls {sm.real_falls}; this run: {sm.evaluated_now} "
                 f"evaluations in {sm.seconds:.1f} s")
        cal = sm.fall_calibration
        if cal is not None:
            self.say(f"  real falls against the fall model: {cal.observed} observed, {cal.expected:.2f} expected "
                     f"over {cal.n} proposed real trials (P(>= {cal.observed}) = {cal.p_value:.3g})"
                     + ("; the model under-predicts this robot's falls" if cal.under_predicts else ""))
        names = self.study.param_names
        rec = sm.recommendation
        if rec and rec.get("x") is not None:
            xs = ", ".join(f"{n}={v:.4f}" for n, v in zip(names, rec["x"], strict=True))
            pred = f" (predicted real cost {rec['mean']:.3f} +- {rec.get('std') or 0.0:.2f})" if rec.get(
                "mean") is not None else ""
            self.say(f"  recommendation: {xs}{pred}")
        if sm.best_real:
            xs = ", ".join(f"{n}={v:.4f}" for n, v in sm.best_real["params"].items())
            self.say(f"  best observed real: #{sm.best_real['number']} {xs} cost {sm.best_real['cost']:.3f}")
        elif any(t.source == "real" for t in self.study.complete_trials()):
            self.say("  best observed real: none, the robot fell in every real trial (a fall is never the best)")
        self.say(f"  study: {self.study.path}")


def _where(sim: Any) -> str:
    """Where the simulated trials run ("on 2 worker processes", "in this process", a Dask cluster)."""
    if sim is None:
        return "(no simulation source)"
    text = getattr(sim, "description", None)
    if isinstance(text, str):
        return text
    n = int(getattr(sim, "workers", 1))
    return f"on {n} worker{'s' if n != 1 else ''}"


def _describe(exc: BaseException) -> str:
    """An exception as a trial's reason: our own errors by their message, others with their type."""
    if isinstance(exc, MfgaitError) and str(exc):
        return str(exc)
    return f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__


def _trace(exc: BaseException) -> dict[str, str]:
    """The end of the traceback of an unexpected exception, stored with the failed trial."""
    if isinstance(exc, MfgaitError):
        return {}
    return {"traceback": "".join(traceback.format_exception(exc))[-4000:]}


def _stored_prediction(trial: Trial, source: str) -> tuple[float, float] | None:
    """The proposal's own (mean, std) of the cost of ``source`` at the trial (same model as the proposal)."""
    pred = (trial.info.get("predicted") or {}).get(source)
    if isinstance(pred, list | tuple) and len(pred) == 2 and all(isinstance(v, int | float) for v in pred):
        return float(pred[0]), float(pred[1])
    return None


# A study without real data whose budget leaves fewer simulations than this is unlikely to reach a real trial:
# the fewest simulations before the first real experiment in every recorded run (foot2d, fixed model: 61, 62, 70,
# docs/RESULTS.md (b); gait4d at u_real / u_sim = 3 with the calibration-centred fit: 59). Chosen after seeing
# those runs; a rule of thumb, not a bound.
WARN_MIN_SIMS = 60


def sim_budget(study: Study) -> int | None:
    """The most simulations the stop rule leaves: min(max_iter, max_cost / u_sim) minus the complete trials
    (None without either budget)."""
    st = study.stop
    caps = [c for c in (st.max_iter, None if st.max_cost is None else int(st.max_cost // study.sources["sim"]))
            if c is not None]
    if not caps:
        return None
    return max(0, min(caps) - len(study.complete_trials()))


def source_ratio(info: dict) -> float | None:
    """The running ratio (max dH_real / u_real) / (max dH_sim / u_sim) of an MF-ES proposal (from its stored
    acquisition values ``info["acq"]``, which are dH / u at each source's best point); MF-ES (4.21) chooses the
    real source when it is >= 1. None when the proposal has no such values."""
    acq = (info or {}).get("acq") or {}
    a_real, a_sim = acq.get("real"), acq.get("sim")
    if a_real is None or a_sim is None or not float(a_sim) > 0:
        return None
    return float(a_real) / float(a_sim)


def _g(v: Any) -> str:
    return "-" if v is None else f"{float(v):.3g}"


def learn(
    cfg: ExperimentConfig,
    study_path: Path | None = None,
    method: str | None = None,
    workers: int | None = None,
    out: TextIO | None = None,
    sim: SimBatch | None = None,
    real: RealBackend | None = None,
) -> LearnSummary:
    """Open or create the study and run it to its stop rule (what ``mfgait learn`` does)."""
    method = method or cfg.method
    path = Path(study_path) if study_path is not None else default_study_path(cfg, method)
    check_setup(cfg)  # before anything is created
    study, new = open_study(cfg, path, method)
    note = None
    if not new and study.model.to_dict() != cfg.model_spec().to_dict():
        note = "note: the study keeps the GP model it was created with (the config's [model] now differs)"
    kept = [] if new else kept_settings(cfg, study, method)
    if kept:
        note = (note + "\n" if note else "") + (
            "note: the study keeps the settings it was created with, where the config (with this run's --set) now "
            "differs: " + "; ".join(f"{k} = {a!r} (now {b!r})" for k, a, b in kept)
            + ". Run with the same --set (or config) to go on as created, or use --study for a new study")
    cfg = with_study_model(cfg, study)
    own_sim = sim is None and "sim" in study.sources
    if own_sim:
        sim = make_sim_batch(cfg, workers)
    if real is None:
        real = make_real_backend(cfg, path, study)
    learner = Learner(cfg, study, sim, real, out)
    if cfg.real.asynchronous:
        from mfgait.experiment.async_loop import asynchronous_learner

        learner = asynchronous_learner(learner)
    try:
        for batch in (sim if own_sim else None, getattr(real, "batch", None) if isinstance(real, SimAsReal) else None):
            if batch is not None:
                batch.start()  # a Dask cluster is reached (or started) before the first trial
        learner.header(new)
        if note:
            learner.say(note)
        if new or _importing_calibration(cfg, study):
            added = add_calibration_trials(cfg, study)
            if added:
                learner.say(f"  added the {len(added)} real experiment(s) of the calibration at the default gains as "
                            "trials " + ", ".join(f"#{t.number} ({t.value:.4g})" for t in added))
        return learner.run()
    finally:
        if own_sim and sim is not None:
            sim.close()
        real.close()
        study.close()
