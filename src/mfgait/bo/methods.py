"""One small object per optimization method behind one interface (like BoTorch's acquisition functions or
Optuna's samplers): ``method.propose(problem) -> Proposal``.

- :class:`RandomSearch`: thesis Algorithm 1 on the real source;
- :class:`ExpectedImprovement`: EI of the real source;
- :class:`EntropySearchReal`: Entropy Search on the real source (4.18);
- :class:`MultiFidelityES`: argmax over theta and source i of ``dH_i(theta) / u_i`` (4.21).

Each method takes its settings as one validated options object (:mod:`mfgait.bo.options`) in its
constructor. Every model-based method sees the same :class:`Problem` (history, bounds, costs, fall data) and
builds one :class:`Models` from it and its options: the cost GP (in the units of the cost transform, see
:mod:`mfgait.bo.cost_transform`) and the fall constraint (:mod:`mfgait.bo.safety`; :class:`NoSafety`
without fall data, which leaves every method exactly as in the thesis). Safety is not a method of its
own: it is an option every model-based method consults through the same three calls (safe
representers, ``real_allowed``, ``describe``).
"""

from __future__ import annotations

import copy
import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from mfgait.bo import cost_transform, fall_budget, info_keys, source_rule
from mfgait.bo.acq_opt import candidate_points, maximize, nearest_distance
from mfgait.bo.choices import SOURCE_RULES, SOURCES
from mfgait.bo.covariate_offsets import CovariateOffsets, check_covariates, offsets_under
from mfgait.bo.entropy_search import EntropySearch, incumbent_value, log_expected_improvement
from mfgait.bo.fall_budget import BudgetState
from mfgait.bo.fall_fitting import fit_fall_model
from mfgait.bo.fall_model import FallData, FallGP
from mfgait.bo.fantasy import kriging_believer
from mfgait.bo.gp import MultiFidelityGP
from mfgait.bo.options import (
    EIOptions,
    ESOptions,
    MethodOptions,
    MFESOptions,
    ModelOptions,
    RandomOptions,
    options_for,
)
from mfgait.bo.problem import Problem
from mfgait.bo.random_search import random_search_step
from mfgait.bo.safety import NoSafety, Safety
from mfgait.bo.source_rule import sim_threshold
from mfgait.bo.spec import ModelSpec
from mfgait.errors import ConfigError, ProposalRefused

REPEAT_RADIUS = 0.05  # box widths: a real trial this close to an earlier one repeats it (the measure)
N_EXPANDERS = 6  # candidate expanders tried per real proposal (each refits the fall classifier once)

__all__ = ["SOURCES", "SOURCE_RULES", "Problem", "Proposal", "Models", "Method", "RandomSearch",
           "ExpectedImprovement", "EntropySearchReal", "MultiFidelityES", "METHOD_CLASSES", "fitted_spec",
           "sim_threshold"]


@dataclass
class Proposal:
    """A method's next query. ``models``: the fitted :class:`Models` the proposal was made with (None for
    Random Search), not part of ``info``; :func:`mfgait.bo.recommend` reuses them instead of refitting."""

    x: np.ndarray
    source: str
    info: dict = field(default_factory=dict)
    models: Models | None = field(default=None, repr=False, compare=False)


def fitted_spec(spec: ModelSpec, bounds: np.ndarray, X: np.ndarray, delta: np.ndarray, y: np.ndarray) -> ModelSpec:
    """``spec`` itself, or its MAP refit on the history when ``spec.fit`` (:func:`mfgait.bo.hyperfit.fitted`),
    then, with ``coupling = "fitted"``, that fit (with its weight ``rho``) or the independent model, whichever
    predicts the held-out real observations better (:func:`mfgait.bo.sim_coupling.choose_coupling`; the
    real-only fit is the one real-only ES makes, in the kernel the shared fit chose). A warm start reused
    without a refit keeps its choice."""
    if not spec.fit:
        return spec
    from mfgait.bo import sim_coupling
    from mfgait.bo.hyperfit import fitted

    out = fitted(spec, bounds, X, delta, y)
    if out.lengthscales_err is not None or not sim_coupling.applies(spec, delta):
        return out
    real = np.asarray(delta) == 1
    alone = fitted(replace(spec, kernel=out.kernel, fit_start=None), bounds, X[real], delta[real], y[real])
    return sim_coupling.choose_coupling(out, alone, bounds, X, delta, y)


class Models:
    """The fitted models of one proposal: cost GP (GP units) and the fall constraint.

    ``gp`` is the cost GP the proposal uses (with pending points at their believed values, if any);
    ``gp_complete`` the cost GP of the complete data alone (``gp`` itself without pending points), what
    the recommendation uses (:meth:`complete`). ``options``: the cost transform and the fall constraint's
    settings (default :class:`ModelOptions`)."""

    def __init__(self, pb: Problem, options: ModelOptions | None = None) -> None:
        opts = ModelOptions() if options is None else options
        self.transform = cost_transform.check_transform(opts.transform)
        self.z_raw = self.z = cost_transform.forward(self.transform, pb.y)
        cov = self.covariates = check_covariates(pb.covariates, pb.X.shape[0])
        self.offsets: CovariateOffsets | None = None
        if pb.gp_spec is not None:
            self.spec = pb.gp_spec
        else:
            gp_units = cost_transform.spec_in_gp_units(self.transform, pb.spec, pb.delta, pb.y)
            if cov is not None and gp_units.fit:  # the fit sees the data less the class terms (warm start's model)
                start = ModelSpec.from_dict(gp_units.fit_start) if gp_units.fit_start else gp_units
                self.z = self.z_raw - offsets_under(start, pb.bounds, pb.X, pb.delta, self.z_raw, cov).shift
            self.spec = fitted_spec(gp_units, pb.bounds, pb.X, pb.delta, self.z)
        self.fantasized: list[dict[str, Any]] = []
        if cov is None:
            self.gp_complete: MultiFidelityGP = self._cost_gp(pb, pb.X, pb.delta, self.z, 0)
        else:  # the raw data with the class terms as correlated noise (exact posterior), under the model used
            off = self.offsets = offsets_under(self.spec, pb.bounds, pb.X, pb.delta, self.z_raw, cov)
            self.z = self.z_raw - off.shift
            self.gp_complete = off.gp
        self.gp: MultiFidelityGP = self.gp_complete
        if pb.pending is not None and len(pb.pending[1]):
            # the pending points at their believed values (GP units), with the hyperparameters fitted on the
            # complete data above; the fall data stays as it is (bo.fantasy)
            Xf, df, zf, believed = kriging_believer(self.spec, pb.bounds, pb.X, pb.delta, self.z, *pb.pending,
                                                    gp=self.gp_complete)
            cost = cost_transform.to_cost(self.transform, believed, np.zeros_like(believed))
            self.fantasized = [{"source": "real" if int(dp) == 1 else "sim", "value": float(c), "value_gp": float(b)}
                               for dp, c, b in zip(pb.pending[1], cost["median"], believed, strict=True)]
            zf = zf if self.offsets is None else np.concatenate([self.z_raw, believed])  # believed: no class terms
            self.gp = self._cost_gp(pb, Xf, df, zf, len(believed))
        self.safety: NoSafety = NoSafety()
        self.budget: BudgetState | None = None  # with a fall budget (ModelOptions.fall_budget a BudgetState)
        self.fall_info: dict[str, Any] = {}
        if pb.falls is not None:
            fspec = opts.fall_model
            ls = self.spec.resolved_lengthscales(pb.bounds)
            widths = pb.bounds[:, 1] - pb.bounds[:, 0]
            fgp = fit_fall_model(pb.falls, ls, fspec, widths)
            probe = pb.falls.probe
            pgp = fit_fall_model(probe, ls, fspec, widths) if probe is not None and len(probe) else None
            p_real = opts.p_fall_real
            # the fall budget's even share, below the per-trial cap p_fall_real (a bare number, as the study
            # stores it, is the study's setting: the recommendation and the views need no state)
            if isinstance(opts.fall_budget, BudgetState):
                self.budget = opts.fall_budget
                self.budget_cap = p_real
                p_real = min(self.budget.share, p_real)
            self.safety = Safety(fgp, p_fall_real=max(p_real, 1e-12), p_safe=opts.p_safe,
                                 p_fall_recommend=opts.p_fall_recommend, probe_gp=pgp,
                                 p_probe_fall=opts.p_probe_fall)
            self.fall_info = {"n": len(pb.falls), "falls": float(pb.falls.k.sum()), "trials": float(pb.falls.n.sum()),
                              "newton_iterations": fgp.iterations, "converged": fgp.converged,
                              "p_fall_real": self.safety.p_fall_real, "p_safe": self.safety.p_safe}
            if fgp.fall_fit is not None:  # FallSpec(fit=True): the fitted lengthscales against the cost model's
                self.fall_info["fit"] = fgp.fall_fit.info()
            if fgp.error_fit is not None:  # FallSpec(fit_err=True): the error latent fitted on the real outcomes
                self.fall_info["error_fit"] = fgp.error_fit.info()
            if pgp is not None:
                self.fall_info["probe"] = {"n": len(probe), "falls": float(probe.k.sum()),
                                           "trials": float(probe.n.sum()), "converged": pgp.converged,
                                           "p_probe_fall": self.safety.p_probe_fall}
                if pgp.fall_fit is not None:
                    self.fall_info["probe"]["fit"] = pgp.fall_fit.info()

    def _cost_gp(self, pb: Problem, X: np.ndarray, delta: np.ndarray, z: np.ndarray, n_extra: int) -> MultiFidelityGP:
        cov = None if self.offsets is None else np.pad(self.offsets.noise_cov, ((0, n_extra), (0, n_extra)))
        return self.spec.build_gp(pb.bounds).fit(X, delta, z, noise_cov=cov)

    def complete(self) -> Models:
        """These models without the pending points: the cost GP ``gp_complete`` (the same object when
        nothing was pending) and the same fall constraint."""
        if self.gp is self.gp_complete:
            return self
        out = copy.copy(self)
        out.gp = self.gp_complete
        out.fantasized = []
        return out

    def cost(self, P: np.ndarray, delta: float) -> dict[str, np.ndarray]:
        """Predicted cost (cost units: mean, std, median) of a source at the rows of P."""
        m, v = self.gp.predict(np.atleast_2d(P), np.full(np.atleast_2d(P).shape[0], float(delta)))
        return cost_transform.to_cost(self.transform, m, v)

    def predicted(self, x: np.ndarray, sources: tuple[str, ...]) -> dict[str, list[float]]:
        out = {}
        for s in sources:
            c = self.cost(x[None], 1.0 if s == "real" else 0.0)
            out[s] = [float(c["mean"][0]), float(c["std"][0])]
        return out


def _float(v: float | None) -> float | None:
    return None if v is None else float(v)


class Method:
    """The interface: ``Method(options).propose(problem) -> Proposal``. ``options``: the method's options
    object (:mod:`mfgait.bo.options`), or a dict of its settings, validated here; default: all defaults."""

    name = ""
    options: MethodOptions

    def __init__(self, options: MethodOptions | dict | None = None) -> None:
        self.options = options_for(self.name, options)

    def propose(self, pb: Problem) -> Proposal:  # pragma: no cover - interface
        raise NotImplementedError


class RandomSearch(Method):
    """Thesis Algorithm 1 on the real source (no model, so no fall constraint: the thesis's baseline)."""

    name = "random"
    options: RandomOptions

    def propose(self, pb: Problem) -> Proposal:
        real = pb.delta == 1
        x = random_search_step(pb.bounds, pb.X[real], pb.y[real], pb.rng, rho=self.options.rho)
        return Proposal(x=x, source="real", info={"acq": None, "dH": None, "dH_selected": None, "method": self.name})


class ModelMethod(Method):
    """Shared steps of the GP methods: models, representers, ES, candidates, safe maximization."""

    sources: tuple[str, ...] = ("real",)
    options: ModelOptions

    def _sources(self, pb: Problem) -> tuple[tuple[str, ...], dict[str, float]]:
        return ("real",), {"real": 1.0}

    def _start(self, pb: Problem) -> tuple[Models, dict]:
        t0 = time.perf_counter()
        models = Models(pb, self.options)
        info: dict[str, Any] = {"method": self.name, "n_obs": int(pb.X.shape[0]), "n_real": int(np.sum(pb.delta == 1))}
        if pb.spec.fit:
            info[info_keys.FITTED_SPEC] = models.spec.to_dict()
        if models.transform != "identity":
            info[info_keys.TRANSFORM] = models.transform
        if models.fall_info:
            info[info_keys.FALL_MODEL] = models.fall_info
        if models.fantasized:
            info[info_keys.FANTASIZED] = models.fantasized
        if models.offsets is not None:
            info[info_keys.COVARIATE_OFFSETS] = models.offsets.info()
        info[info_keys.TIMING] = {"fit": time.perf_counter() - t0}
        self._t0 = t0
        return models, info

    def _entropy_search(self, pb: Problem, models: Models, info: dict) -> tuple[EntropySearch, np.ndarray]:
        opts = self.options
        bounds, X = pb.bounds, pb.X
        width = bounds[:, 1] - bounds[:, 0]
        t1 = time.perf_counter()
        zb, lmb, rep_info = models.safety.representers(models.gp, bounds, opts.n_representers, pb.rng, opts.measure)
        t2 = time.perf_counter()
        info[info_keys.TIMING]["representers"] = t2 - t1
        es = EntropySearch(models.gp, zb, lmb, n_w=opts.n_w, method=opts.dH_method, w_rule=opts.w_rule)
        info[info_keys.TIMING]["ep"] = time.perf_counter() - t2
        info.update(H=es.H, pmin_max=float(es.pmin.max()), ep_sweeps=int(es.ep.sweeps),
                    ep_converged=bool(es.ep.converged), **rep_info)
        near = zb + 0.02 * width * pb.rng.standard_normal(zb.shape)
        best_obs = X[np.argsort(models.z)[:5]] if X.shape[0] else np.zeros((0, bounds.shape[0]))
        cand = candidate_points(bounds, opts.n_candidates, pb.rng, [zb, near, best_obs])
        if X.shape[0] == 0:
            info[info_keys.NOTE] = "no data: representer points uniform, ES on the prior"
        return es, cand

    def _maximize(self, pb: Problem, acq, cand: np.ndarray, allowed, floor: float = 0.0
                  ) -> tuple[np.ndarray, float, dict] | None:
        """argmax of ``acq`` over the allowed candidates, refined by L-BFGS-B on ``acq`` set to ``floor`` outside
        the allowed set (a refined point that left it is replaced by the best allowed candidate). None if no
        candidate is allowed."""
        ok = allowed(cand)
        if not np.any(ok):
            return None
        C = cand[ok]

        def f(P: np.ndarray) -> np.ndarray:
            return np.where(allowed(P), acq(P), floor)

        x, a, opt = maximize(f, pb.bounds, C, n_local=self.options.n_local, maxiter=self.options.local_maxiter)
        if not bool(allowed(x[None])[0]):
            vals = acq(C)
            i = int(np.nanargmax(vals))
            x, a = C[i].copy(), float(vals[i])
            opt["note"] = "refined point left the safe set: best safe candidate used"
        return x, a, opt

    def _real_fallback(self, pb: Problem, models: Models, acq, cand: np.ndarray, floor: float = 0.0
                       ) -> tuple[np.ndarray, float, dict, str]:
        """No candidate is safe enough for a real query and no informative simulation source: the argmax among
        the points more likely to walk than to fall (P_real <= p_safe), else the least risky. With a fall budget
        only among the points it still covers (P_real <= what is left; once spent, the "nearly certain" level),
        and if none: :class:`~mfgait.errors.ProposalRefused`, the study's stop (never a trial it does not cover)."""
        s = models.safety
        p = s.p_fall(cand)
        st = models.budget
        if st is not None and s.active:
            cover = st.p_certain if st.exhausted else min(s.p_safe, st.remaining)

            def covered(P: np.ndarray) -> np.ndarray:
                return s.p_fall(np.atleast_2d(P)) <= cover

            r = self._maximize(pb, acq, cand, covered, floor)
            if r is None:
                raise ProposalRefused(
                    f"the fall budget allows no real trial: the least risky candidate has P_real(fall) "
                    f"{float(p.min()):.3f}, above the {cover:.3g} the budget still covers ({st.remaining:.3g} of "
                    f"{st.budget:g} expected falls left), and no simulation would inform the real cost")
            return (*r, f"no candidate with P_real(fall) <= {s.p_fall_real:g} and no simulation source: real query "
                        f"among the points the fall budget still covers (P_real(fall) <= {cover:.3g})")
        loose = s.search_allowed(cand)
        if np.any(loose):
            r = self._maximize(pb, acq, cand, s.search_allowed, floor)
            assert r is not None
            return (*r, f"no candidate with P_real(fall) <= {s.p_fall_real:g} and no simulation source: real query "
                        f"among the points with P_real(fall) <= {s.p_safe:g}")
        i = int(np.argmin(p))
        return cand[i].copy(), float(acq(cand[i : i + 1])[0]), {}, (
            "no candidate with P_real(fall) <= p_safe and no simulation source: the least risky candidate")

    def _safety_info(self, models: Models, x: np.ndarray, source: str, reason: str) -> dict:
        out = models.safety.describe(x)
        out["real_allowed"] = bool(source == "real" and models.safety.real_allowed(x[None])[0]) or (
            source == "real" and not models.safety.active)
        out["real_reason"] = reason
        if models.safety.active:
            out["p_fall_real"] = models.safety.p_fall_real
        return out


    def _budget_limit(self, models: Models, es: EntropySearch, cand: np.ndarray, info: dict) -> None:
        """With a fall budget: the per-point risk limit rho(x) of :func:`mfgait.bo.fall_budget.risk_limit`,
        what each real trial would teach being dH_real(x), set on the safety object; its state in info."""
        st = models.budget
        if st is None or not models.safety.active:
            return
        safety = models.safety
        ref = fall_budget.reference(st, es.dH(cand, 1.0), safety.p_fall(cand))
        cap = models.budget_cap

        def limit(P: np.ndarray) -> np.ndarray:
            return fall_budget.risk_limit(st, es.dH(P, 1.0), ref, cap)

        safety.limit = limit
        info[info_keys.FALL_BUDGET] = {**st.to_dict(), "info_ref": ref, "cap": cap}

    def _teach(self, pb: Problem, models: Models, es: EntropySearch, cand: np.ndarray, best: dict, x: np.ndarray,
               info: dict) -> np.ndarray:
        """Where a real trial teaches most (``info["real_why"]`` says why it is where it is).

        1. Of the source rule's point and the argmax of dH_real over the real-allowed candidates, the one with
           the larger dH_real (what it teaches about the safe optimum, 4.18).
        2. If that point repeats a real trial (within ``REPEAT_RADIUS`` box widths of one), a SafeOpt expander
           (Berkenkamp, Krause and Schoellig, "Bayesian optimization with safety constraints", Machine Learning
           2021, Sec. 3.1) replaces it: a real-allowed candidate away from the real trials such that, if the
           robot walks there, the most candidates join the real-allowed set (the fall classifier refitted with
           that fall-free trial; the ``N_EXPANDERS`` candidates of largest dH_real are tried). A repeat stays
           only when no such trial grows the set: then it is the most informative real trial the model knows.
        """
        safety = models.safety
        width = pb.bounds[:, 1] - pb.bounds[:, 0]
        options = [x]
        if "real" in best and best["real"][0] is not x:
            options.append(best["real"][0])
        options = [o for o in options if bool(safety.real_allowed(o[None])[0])] or options[:1]
        gains = [float(es.dH(o[None], 1.0)[0]) for o in options]
        j = int(np.argmax(gains))
        x = options[j]
        if len(options) == 1:
            why = ("argmax of dH_real over the real-allowed set" if "real" in best and x is best["real"][0]
                   else "the source rule's point x_t")
        else:
            why = ("the source rule's point x_t (dH_real not below the real argmax's)" if j == 0 else
                   "argmax of dH_real over the real-allowed set (more informative than the source rule's x_t)")
        F = pb.falls
        Xr = F.X[F.delta == 1] if F is not None else pb.X[pb.delta == 1]
        d_near = float(nearest_distance(x, Xr, width)[0])
        rec: dict[str, Any] = {"dH_real": gains[j], "nearest_real": None if not np.isfinite(d_near) else d_near}
        if d_near < REPEAT_RADIUS and F is not None:
            exp = self._expander(pb, models, es, cand, Xr, width)
            if exp is not None:
                x, grown, g = exp
                why = (f"expander: a real trial within {REPEAT_RADIUS:g} box widths of an earlier one would repeat "
                       f"it; if the robot walks here, {grown} of {cand.shape[0]} candidates join the real-allowed "
                       "set")
                rec.update(dH_real=g, expander_grows=grown, nearest_real=float(nearest_distance(x, Xr, width)[0]))
            else:
                why = (f"repeat (within {d_near:.3f} box widths of a real trial): the most informative real trial; "
                       "no real trial elsewhere would grow the real-allowed set")
        info[info_keys.REAL_WHY] = why
        info[info_keys.REAL_TEACH] = rec
        return x

    def _expander(self, pb: Problem, models: Models, es: EntropySearch, cand: np.ndarray, Xr: np.ndarray,
                  width: np.ndarray) -> tuple[np.ndarray, int, float] | None:
        """The SafeOpt expander of :meth:`_teach`: (point, candidates it adds, its dH_real), or None."""
        safety = models.safety
        fgp: FallGP = safety.fall_gp
        F = pb.falls
        now = safety.real_allowed(cand)
        far = nearest_distance(cand, Xr, width) >= REPEAT_RADIUS
        idx = np.flatnonzero(now & far)
        if idx.size == 0:
            return None
        g = es.dH(cand[idx], 1.0)
        idx = idx[np.argsort(-g, kind="stable")[:N_EXPANDERS]]
        limit = safety.real_limit(cand)
        ls = fgp.kernel.kernel_sim.lengthscales
        best: tuple[np.ndarray, int, float] | None = None
        for i in idx:
            xi = cand[i]
            data = FallData(np.vstack([F.X, xi]), np.r_[F.delta, 1], np.r_[F.k, 0], np.r_[F.n, 1])
            f0 = np.r_[fgp.f, fgp.prior_mean(np.ones(1))] if len(F) else None
            g2 = FallGP(fgp.spec, ls).fit(data, f0=f0)
            grown = int(np.sum((g2.p_fall(cand, 1.0) <= limit) & ~now))
            if grown > 0 and (best is None or grown > best[1]):
                best = (xi.copy(), grown, float(es.dH(xi[None], 1.0)[0]))
        return best


class ExpectedImprovement(ModelMethod):
    """EI of the real source (minimization), on the cost GP's units."""

    name = "ei"
    options: EIOptions

    def propose(self, pb: Problem) -> Proposal:
        models, info = self._start(pb)
        bounds = pb.bounds
        lo, width = bounds[:, 0], bounds[:, 1] - bounds[:, 0]
        if pb.X.shape[0] == 0 and not models.safety.active:
            x = lo + pb.rng.random(bounds.shape[0]) * width
            info.update(acq={"sim": None, "real": None}, dH={"sim": None, "real": None}, dH_selected=None)
            info.update(note="no data: uniform random first point", seconds=time.perf_counter() - self._t0,
                        **self._safety_info(models, x, "real", "no fall model"))
            return Proposal(x=x, source="real", info=info, models=models)
        es, cand = self._entropy_search(pb, models, info)
        gp = models.gp
        eta = incumbent_value(gp)

        def acq_ei(P: np.ndarray) -> np.ndarray:
            m, v = gp.predict(P, np.ones(P.shape[0]))
            return log_expected_improvement(m, v, eta)

        r = self._maximize(pb, acq_ei, cand, models.safety.real_allowed, floor=-1e4)
        reason = "no fall model" if not models.safety.active else "P_real(fall) <= p_fall_real"
        if r is None:
            x, lv, opt, reason = self._real_fallback(pb, models, acq_ei, cand, floor=-1e4)
        else:
            x, lv, opt = r
        dh = float(es.dH(x[None], 1)[0]) if self.options.ei_dH else None
        info.update(acq={"sim": None, "real": float(np.exp(lv))}, dH={"sim": None, "real": dh}, dH_selected=dh)
        info.update(opt=opt, seconds=time.perf_counter() - self._t0, predicted=models.predicted(x, ("real",)),
                    **self._safety_info(models, x, "real", reason))
        return Proposal(x=x, source="real", info=info, models=models)


class EntropySearchReal(ModelMethod):
    """Entropy Search on the real source only (4.18): argmax of dH_real."""

    name = "es"
    options: ESOptions

    def _sources(self, pb: Problem) -> tuple[tuple[str, ...], dict[str, float]]:
        return ("real",), {"real": 1.0}

    def propose(self, pb: Problem) -> Proposal:
        sources, u = self._sources(pb)
        models, info = self._start(pb)
        if models.spec.rho == 0.0 and "sim" in u:  # the independent model: a simulation says nothing of real
            sources, u = ("real",), {"real": u["real"]}
        es, cand = self._entropy_search(pb, models, info)
        self._budget_limit(models, es, cand, info)
        t3 = time.perf_counter()
        best: dict[str, tuple[np.ndarray, float, float]] = {}
        opt_info: dict[str, Any] = {}
        safety = models.safety
        reason = "no fall model" if not safety.active else ""
        for s in sources:
            dval = 1.0 if s == "real" else 0.0
            scale = 1.0 / u[s]

            def acq(P: np.ndarray, dval: float = dval, scale: float = scale) -> np.ndarray:
                return es.dH(P, dval) * scale

            allowed = safety.real_allowed if s == "real" else NoSafety().real_allowed
            r = self._maximize(pb, acq, cand, allowed)
            if r is None:  # only the real source can be refused
                if "sim" in sources:
                    pf = safety.p_fall(cand)
                    reason = (f"no candidate with P_real(fall) <= {safety.p_fall_real:g} "
                              f"(least {float(pf.min()):.3f}): simulation query")
                    continue
                x, a, opt, reason = self._real_fallback(pb, models, acq, cand)
            else:
                x, a, opt = r
                if s == "real" and safety.active:
                    reason = f"real candidates restricted to P_real(fall) <= {safety.p_fall_real:g}"
            best[s] = (x, a, a / scale)
            opt_info[s] = opt
        info[info_keys.TIMING]["acquisition"] = time.perf_counter() - t3
        chosen = max(best, key=lambda s: best[s][1])  # ties -> the first listed (sim before real)
        x = best[chosen][0]
        x, chosen, reason = self._apply_source_rule(pb, models, u, best, x, chosen, reason, info)
        if chosen == "real" and safety.active and self.options.real_teach:
            x = self._teach(pb, models, es, cand, best, x, info)
        info.update(
            acq={s: (_float(best[s][1]) if s in best else None) for s in SOURCES},
            dH={s: (_float(best[s][2]) if s in best else None) for s in SOURCES},
            dH_selected=(float(best[chosen][2]) if chosen in best and x is best[chosen][0]
                         else float(es.dH(x[None], 1.0 if chosen == "real" else 0.0)[0])),
            costs={s: u[s] for s in sources} if self.name == "mfes" else None,
            opt=opt_info,
            seconds=time.perf_counter() - self._t0,
        )
        info.update(predicted=models.predicted(x, tuple(s for s in SOURCES if s in sources)),
                    **self._safety_info(models, x, chosen, reason))
        return Proposal(x=x, source=chosen, info=info, models=models)

    def _apply_source_rule(self, pb: Problem, models: Models, u: dict[str, float], best: dict, x: np.ndarray,
                           chosen: str, reason: str, info: dict) -> tuple[np.ndarray, str, str]:
        """Hook of :class:`MultiFidelityES`'s source rule; ES on the real source has one source."""
        return x, chosen, reason


class MultiFidelityES(EntropySearchReal):
    """MF-ES (4.21): argmax over theta and source i of dH_i(theta) / u_i; without a "sim" cost, ES on real.

    Source rule (option ``source_rule``):

    - ``"dh"``: the source of the argmax of dH_i / u_i, (4.21) alone (the thesis).
    - ``"threshold"`` (default): the point x_t is still the argmax of (4.21) over theta and source, but the
      simulation is queried there only while it can still teach something the real robot cannot: while the
      sim latent's posterior std at x_t exceeds gamma = sqrt(u_sim / u_real) * s_eps (:func:`sim_threshold`),
      the fidelity rule of MF-GP-UCB (Kandasamy, Dasarathy, Oliva, Schneider and Poczos, "Gaussian process
      bandit optimisation with multi-fidelity evaluations", NeurIPS 2016, Sec. 3, with beta = 1 and zeta =
      s_eps). Once the simulation is resolved at x_t to within gamma, the remaining uncertainty about the
      real cost there is mostly the error latent's, which no simulation reduces; (4.21) cannot see that
      when the prior decides s_eps (before any real data nothing identifies it), and then keeps its
      dH_sim comparable to dH_real through the shared latent. The simulation at x_t is then worth nothing,
      so the best remaining choice of (4.21) is the real source's own: the real query is made at the argmax
      of dH_real / u_real (the principle: a query must be informative about the *real* minimum, as in
      MF-GP-UCB, whose x_t maximizes a bound on the real function, not the simulation's). Making the real
      query at x_t itself, the argmax for the simulation, wasted it: on currin (5 seeds, budget 30) such real
      queries had dH_real 0.003 where the real argmax had 0.38, and the median final regret was 0.0315
      against 0.013 with this choice (benchmarks/RESULTS.md, "Where the cost goes"). When P_real(fall) >
      p_fall_real at x_t the simulation is queried at x_t (the fall gate always wins; sending the robot to
      another point instead turned gait4d into real-only ES on the safe set: 27 and 30 of the 30 real
      queries of seeds 0 and 1 went elsewhere, and the recommendations were 5.5 and 3.5% worse than the default gains).
      ``info["source_rule"]`` records sigma_sim(x_t), gamma and why the source was chosen.
    - ``"target"`` (opt-in): as ``"threshold"``, and when the threshold still allows the simulation at x_t,
      the fidelity test is also made where the real trial would go, at x_real (the real source's argmax over
      the real-allowed set), as MF-GP-UCB makes it at the target fidelity's point: if sigma_sim(x_real) <=
      gamma the robot goes to x_real, else the simulation goes to x_real (``info["source_rule"]
      ["sigma_sim_real"]``). Measured on gait4d at u_real / u_sim = 3 (seeds 0-3, docs/RESULTS.md (O)): 23, 11,
      30 and 11 real trials where "threshold" made 1, 1, 1 and 0, but 18.9, 31.6, 6.2 and 21.5% better than
      the default gains where "threshold" reached 24.1, 16.2, 28.5 and 19.5%; seed 2 spent its 30 real trials
      by evaluation 111, which ended the study (max_real). So it is not the default.

    Why "threshold" is the default (measured after the rule was written; gait4d at u_real / u_sim = 3,
    max_iter 150, seeds 0-2, benchmarks/source_choice/source_rule.sh): "dh" ran no real experiment in any seed,
    and its never-tried recommendation fell in the obstacle trial of `mfgait evaluate` on every seed (the
    default gains: never), although it was 14.1-27.2% better than the default in the 15 standard proxy
    trials; "threshold" ran 13, 14 and 19 real experiments (first at evaluation 79, 87, 118), no real fall,
    no obstacle fall, and was 9.3, 11.5 and 5.0% better. On forrester and currin (5 seeds, budget 20) the
    median final regrets of the two rules agree within 4%.
    """

    name = "mfes"
    options: MFESOptions

    def _apply_source_rule(self, pb: Problem, models: Models, u: dict[str, float], best: dict, x: np.ndarray,
                           chosen: str, reason: str, info: dict) -> tuple[np.ndarray, str, str]:
        return source_rule.apply(self.options.source_rule, models, u, best, x, chosen, reason, info)

    def _sources(self, pb: Problem) -> tuple[tuple[str, ...], dict[str, float]]:
        if "real" not in pb.costs:
            raise ConfigError(f"costs must give a cost for source 'real', got keys {sorted(pb.costs)}")
        sources = tuple(src for src in SOURCES if src in pb.costs)
        only = self.options.sources
        if only is not None:  # e.g. ["sim"] while a real trial is out (the asynchronous loop)
            sources = tuple(src for src in sources if src in only)
            if not sources:
                raise ConfigError(f"options sources {only!r}: none of them has a cost in {sorted(pb.costs)}")
        out = {}
        for s in sources:
            u = float(pb.costs[s])
            if not (np.isfinite(u) and u > 0):
                raise ConfigError(f"cost of source {s!r} must be finite and > 0, got {pb.costs[s]!r}")
            out[s] = u
        return sources, out


METHOD_CLASSES: dict[str, type[Method]] = {
    "mfes": MultiFidelityES,
    "es": EntropySearchReal,
    "ei": ExpectedImprovement,
    "random": RandomSearch,
}
