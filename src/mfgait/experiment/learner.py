"""The learning loop: :class:`Learner` runs a study to its stop rule over the two sources.

Each iteration asks the study for a trial (parameters and source, chosen by MF-ES (4.21) or Random
Search), evaluates it (simulation: N trials in worker processes; real: the configured backend),
and tells the study the cost, committed before the next proposal. A trial asked but never told (the
process was killed) is pending in the study; the next run evaluates it first (the simulation batch
is re-run with the same seeds; the operator is asked again), so no evaluation is lost or duplicated.
The asynchronous variant (simulations during a real trial) is :mod:`mfgait.experiment.async_loop`.
"""

from __future__ import annotations

import sys
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from mfgait import interrupts
from mfgait.bo.cost_transform import band_of_moments
from mfgait.bo.fall_calibration import FallCalibration
from mfgait.bo.fall_calibration import check as check_fall_calibration
from mfgait.errors import AbortRequested, ConfigError, MfgaitError, ProposalRefused, RepeatedFailures
from mfgait.experiment import costing
from mfgait.experiment.config import ExperimentConfig
from mfgait.experiment.sim_eval import PROBE_STREAM, REAL_STREAM, SIM_STREAM, SimBatch, trial_seed
from mfgait.experiment.study_setup import SimAsReal, protocol
from mfgait.robot.base import RealBackend, RealRequest, RealResult, TrialFailed
from mfgait.robot.operator import budget_text
from mfgait.study import Study, Trial, info_keys

MAX_CONSECUTIVE_FAILURES = 3


def real_fall_record(study: Study) -> tuple[list[float], list[bool]]:
    """The study's real trials proposed under the fall constraint (those whose proposal stored a predicted
    ``p_fall``), by number: their predictions and whether the robot fell (``user_attrs["fell"]``)."""
    real = [t for t in study.complete_trials() if t.source == "real" and t.info.get(info_keys.P_FALL) is not None]
    return [float(t.info[info_keys.P_FALL]) for t in real], [bool(t.user_attrs.get("fell")) for t in real]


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
    no_real_reason: str | None = None  # why the study has no real trial (None: it has one, or no reason known)
    no_recommendation_reason: str | None = None  # why there is no recommendation (None: there is one)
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
                try:
                    with interrupts.deferred():  # a Ctrl-C waits for the proposal to be stored (see interrupts)
                        trial = study.ask()
                except ProposalRefused:  # no real trial the fall budget covers: the stop (study.stop_reason)
                    break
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
        seed = trial_seed(self.cfg.seed, REAL_STREAM, trial.number)
        pred_real = _stored_prediction(trial, "real") or self.predict(trial.params, 1)
        pred_sim = (_stored_prediction(trial, "sim") or self.predict(trial.params, 0)) \
            if "sim" in self.study.sources else None
        return RealRequest(
            number=trial.number,
            params=dict(trial.params),
            gains=self.cfg.gains(trial.params),
            plane=self.cfg.plane,
            seed=seed,
            disturbance=self.cfg.protocol.draw(seed),
            protocol=protocol(self.cfg),
            predicted_real=pred_real,
            predicted_sim=pred_sim,
            predicted_real_band=self.band(pred_real),
            predicted_sim_band=self.band(pred_sim),
            p_fall=trial.info.get(info_keys.P_FALL),
            fall_check=None if (cal := real_fall_calibration(self.study)) is None else cal.to_dict(),
            fall_budget=trial.info.get(info_keys.FALL_BUDGET) and {
                k: v for k, v in trial.info[info_keys.FALL_BUDGET].items() if k not in ("info_ref", "cap")},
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
        disturbance = self.cfg.protocol.draw(trial_seed(self.cfg.seed, REAL_STREAM, trial.number))
        if disturbance is not None:  # the one the request asked for (an edited trial keeps its original's)
            result.detail.setdefault("disturbance", disturbance)
        if result.params is not None and result.params != trial.params:  # the operator edited the gains
            params = self.study.validate_params(result.params)  # within the bounds, before anything changes
            self.study.abandon(trial, "edited by the operator: the gains run are the next trial's")
            edited = self.study.ask(params, "real")
            result.detail["edited_from"] = trial.number
            trial = edited
        if result.kind == "skip":
            attrs = {"skipped": True, **result.detail}
            note = "skipped by the operator (trial marked failed)"
            if result.detail.get("when") == "before the trial":  # declined: the gains judged unsafe or impossible
                attrs.update(declined=True, j_max=costing.j_max(self.cfg, "real"))
                note = ("declined by the operator (trial marked failed; counted as a real fall "
                        + ("of the fall model" if self.study.fall_mode == "constraint" else "at J_max")
                        + ", so the next real proposals keep away from it)")
            done = self.study.fail(trial, "skipped by the operator", user_attrs=attrs)
            self.progress(done, note, time.perf_counter() - t0)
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

    def band(self, pred: tuple[float, float] | None) -> tuple[float, float, float] | None:
        """A (mean, std) prediction in cost units as (median, lower, upper) of its central 90 % band under the
        study's cost transform (:func:`mfgait.bo.cost_transform.band_of_moments`)."""
        if pred is None:
            return None
        return band_of_moments(str(self.study.options.get("transform", "identity")), *pred)

    def rec_text(self, rec: dict) -> str:
        """A recommendation's predicted real cost: its median and 90 % band (or mean +- std without a band)."""
        b = None if rec.get("mean") is None else self.band((rec["mean"], rec.get("std") or 0.0))
        if b is not None:
            return f"{b[0]:.4g} (90 % band {b[1]:.4g} to {b[2]:.4g})"
        return f"{rec['mean']:.3f} +- {rec.get('std') or 0.0:.2f}"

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
        p_real = s.model_options.p_fall_real
        transform = s.model_options.transform
        if s.method != "random" and s.fall_mode == "constraint" and (fb := s.fall_budget()) is not None:
            self.say(f"  falls: a learned constraint with a fall budget of {fb.budget:g} expected real falls over the "
                     f"study ({fb.spent:.2f} spent; per real trial at most P(fall) "
                     f"{p_real:g}); cost model: {transform}")
        elif s.method != "random" and s.fall_mode == "constraint":
            self.say(f"  falls: a learned constraint (real trials only where P(fall) <= "
                     f"{p_real:g}); cost model: {transform}")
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
        if self.n_real() > 0:
            return
        budget = sim_budget(self.study)
        if t.info.get(info_keys.REAL_ALLOWED) is False:  # the fall constraint allows no real trial anywhere yet
            p_max = self.study.model_options.p_fall_real
            why = str(t.info.get(info_keys.REAL_REASON) or "no point is safe enough for the robot yet")
            if budget is not None and budget < WARN_MIN_SIMS:
                self.say(f"warning: no real trial is allowed yet ({why}): without real data the fall model puts "
                         f"P_real(fall) above [safety] p_fall_real = {p_max:g} everywhere until simulations show where "
                         f"the robot walks, and this study's budget leaves at most {budget} simulations, fewer than "
                         f"the {WARN_MIN_SIMS} the recorded runs needed before their first real experiment (a rule of "
                         "thumb, docs/config.md [sources]), so it will likely end without a real trial and without a "
                         "recommendation. What would reach one: a larger budget ([stop] max_iter / max_cost), real "
                         "data at the default gains (`mfgait calibrate`), or a looser [safety] p_fall_real (a higher "
                         "risk per real trial).")
            else:
                self.say(f"note: no real trial is allowed yet ({why}); MF-ES simulates until the fall model allows one")
            return
        if r is None or r >= 1.0:
            return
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
        kr, kf = t.info.get(info_keys.KLD_RAW), t.info.get(info_keys.KLD_FILTERED)
        kld = f"{_g(kr)}/{_g(kf)}"
        rec = t.info.get(info_keys.RECOMMENDATION) or {}
        if rec.get("x") is not None and rec.get("mean") is not None:
            rx = "[" + ", ".join(f"{v:.3f}" for v in rec["x"]) + "]"
            rtxt = f"{rx} -> {self.rec_text(rec)}"
        elif self.study.method == "random" and (best := self.study.best_real()) is not None:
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
        pf = t.info.get(info_keys.P_FALL)
        if pf is not None:
            rtxt += f"  P(fall) {float(pf):.3f}"
            if rec.get("p_fall") is not None:
                rtxt += f" (rec {float(rec['p_fall']):.3f})"
        fb = t.info.get(info_keys.FALL_BUDGET)
        if fb and t.source == "real":  # the budget as it stood before this real trial
            rtxt += f"  budget {fb['spent']:.2f}/{fb['budget']:g} spent, {fb['remaining']:.2f} left"
        ask = t.info.get(info_keys.SECONDS_PROPOSE)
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
            no_real_reason=None if real else no_real_reason(s),
            no_recommendation_reason=no_recommendation_reason(rec, len(done), s.method),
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
        fb = self.study.fall_budget()
        if fb is not None:
            self.say("  " + budget_text(fb.to_dict()))
        names = self.study.param_names
        rec = sm.recommendation
        if rec and rec.get("x") is not None:
            xs = ", ".join(f"{n}={v:.4f}" for n, v in zip(names, rec["x"], strict=True))
            pred = f" (predicted real cost {self.rec_text(rec)})" if rec.get("mean") is not None else ""
            self.say(f"  recommendation: {xs}{pred}")
        if sm.no_real_reason:
            self.say(f"  no real trial: {sm.no_real_reason}")
        if sm.no_recommendation_reason:
            self.say(f"  no recommendation: {sm.no_recommendation_reason}")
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
    pred = (trial.info.get(info_keys.PREDICTED) or {}).get(source)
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


def no_real_reason(study: Study) -> str | None:
    """Why an MF-ES study has no real trial, from its newest proposal: the fall constraint allowed none there,
    or MF-ES (4.21) preferred a simulation (its r:s below 1); None for a study without a simulation source."""
    if "sim" not in study.sources or study.method != "mfes":
        return None
    last = next((t for t in reversed(study.trials) if "real_allowed" in t.info), None)
    if last is None:
        return "no proposal yet"
    stop = f"; the study stopped first ({study.stop_reason})" if study.stop_reason else ""
    if last.info.get(info_keys.REAL_ALLOWED) is False:
        return (f"the fall constraint allowed none up to the last proposal (#{last.number}: "
                f"{last.info.get('real_reason') or 'no point safe enough'}){stop}")
    r = source_ratio(last.info)
    if r is not None and r < 1.0:
        return (f"MF-ES preferred simulations: at the last proposal (#{last.number}) a real experiment was worth "
                f"{r:.2f} of its cost in simulations (MF-ES (4.21) runs one at >= 1){stop}")
    return f"none was proposed{stop}"


def no_recommendation_reason(rec: dict | None, n_complete: int, method: str) -> str | None:
    """Why ``rec`` (:meth:`mfgait.study.Study.recommend`) holds no point, in words; None when it holds one."""
    if rec is not None and rec.get("x") is not None:
        return None
    if n_complete == 0:
        return "no complete trial yet"
    if method == "random":
        return "Random Search recommends its best observed real trial, and there is no complete real trial"
    if rec is None:
        return "the model could not be fitted to the complete trials"
    why = str(rec.get("note") or "no point is safe enough").removesuffix(": no recommendation")
    risky = rec.get("least_risky") or {}
    if risky.get("p_fall") is not None:
        why += (f" (the least risky point, [{', '.join(f'{v:.4g}' for v in risky.get('x') or [])}], has "
                f"P_real(fall) = {float(risky['p_fall']):.3f})")
    return why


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
