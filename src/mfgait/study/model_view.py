"""The model a study's optimizer used at a snapshot, for the views (report, dashboard).

A snapshot is a moment of the study: *before trial k was asked* (:func:`at_trial`) or *after its first
i complete trials* (:func:`after`). Its history is the trials that were complete at that moment (by
their stored timestamps: finished before it, and not excluded before it; so a trial excluded later, or
a trial still running when k was asked, is treated as the optimizer saw it), split into the cost data
and the fall data exactly as :meth:`mfgait.study.Study.model_data` splits them for a proposal (both use
:func:`mfgait.study.history.model_data`).

The functions take the study's trials and a :class:`ModelSetup` (what the study's settings say about its
models), not the study: :meth:`mfgait.study.Study.model_at` and :meth:`~mfgait.study.Study.model_after`
call them, so this module does not import the study.

The models are :class:`mfgait.bo.methods.Models` (not a second construction): the cost GP in the units
of the cost transform and, in ``constraint`` mode, the fall classifier. Their hyperparameters are

- ``"proposal"``: the ``fitted_spec`` (GP units) stored by the proposal made at that snapshot (trial k,
  or the proposal asked right after the i-th complete trial): then the view *is* the model that
  proposal used, and its ``info["predicted"]`` equals :meth:`ModelView.cost` at the proposed point;
- ``"previous proposal"``: no proposal was made at that snapshot (an enqueued or user trial, or the
  study's present): the newest ``fitted_spec`` stored before it, as :meth:`Study.recommend` does;
- ``"fit"``: a fitted model with no stored fit yet: the MAP fit of :class:`Models` on the history;
- ``"fixed"``: the study's fixed model (``fit = false``), mapped to GP units by :class:`Models`.

The fall classifier's fitted hyperparameters (its lengthscale fit and its error latent's amplitude and
lengthscales, :mod:`mfgait.bo.fall_fitting`) are taken the same way: those stored with the proposal
(``info["fall_model"]``) whose ``fitted_spec`` the view uses, by :func:`fall_spec_of`; a view fits them itself
only when no proposal stored them. So a view costs one conditioning of each model, not a type-II fit (a
dashboard of a 1000-trial study would otherwise refit the error latent at every new trial, about 5 s).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from mfgait.bo import FallData, ModelSpec
from mfgait.bo.cost_transform import band as cost_band
from mfgait.bo.fall_spec import FallSpec
from mfgait.bo.methods import Models, Problem
from mfgait.bo.options import ModelOptions
from mfgait.study import info_keys
from mfgait.study.history import cost_covariates, declined_at, has_cost, model_data
from mfgait.study.trial import Trial, TrialState

_END = "\uffff"  # after every ISO timestamp


@dataclass(frozen=True, eq=False)
class ModelSetup:
    """What a study's settings say about its models: the bounds ((d, 2) array), the source costs, the stored
    model (hyperparameters, or a MAP fit), the models' options, the number of parameters and the fall mode."""

    bounds: np.ndarray
    sources: dict[str, float]
    model: ModelSpec
    options: ModelOptions
    d: int
    fall_mode: str
    # the protocol's (classes, weights) when the cost model takes a trial's disturbance class as an input
    # (study option ``disturbance_class``, mfgait.bo.covariate_offsets); None: it does not
    protocol: tuple[tuple[str, ...], tuple[float, ...]] | None = None


@dataclass
class ModelView:
    """The cost and fall models of one snapshot (see the module docstring)."""

    models: Models
    bounds: np.ndarray
    options: ModelOptions
    X: np.ndarray  # cost data (known costs)
    delta: np.ndarray
    y: np.ndarray
    falls: FallData | None  # fall data (constraint mode), else None
    history: list[int]  # numbers of the trials complete at the snapshot
    hyperparameters: str  # "proposal", "previous proposal", "fit" or "fixed"
    number: int | None = None  # the trial whose proposal used these models, if any
    fallen: list[int] = field(default_factory=list)  # trials of the history with an unknown cost (all runs fell)

    @property
    def transform(self) -> str:
        return self.models.transform

    @property
    def gp_spec(self) -> ModelSpec:
        """The cost GP's hyperparameters in GP units."""
        return self.models.spec

    @property
    def p_fall_real(self) -> float | None:
        """The real-query threshold (the safe set is ``P_real(fall) <= p_fall_real``), None without a fall model."""
        return self.models.safety.p_fall_real if self.models.safety.active else None

    def cost(self, P: np.ndarray, source: str = "real") -> dict[str, np.ndarray]:
        """Predicted cost of ``source`` at the rows of P in cost units: ``mean``, ``std``, ``median``
        (:func:`mfgait.bo.cost_transform.to_cost`)."""
        return self.models.cost(np.atleast_2d(np.asarray(P, dtype=float)), 1.0 if source == "real" else 0.0)

    def band(self, P: np.ndarray, source: str = "real") -> dict[str, np.ndarray]:
        """Median and central 90 % band (``median``, ``lower``, ``upper``, cost units) of the predicted cost of
        ``source`` at the rows of P (:func:`mfgait.bo.cost_transform.band`)."""
        P = np.atleast_2d(np.asarray(P, dtype=float))
        m, v = self.models.gp.predict(P, np.full(P.shape[0], 1.0 if source == "real" else 0.0))
        return cost_band(self.transform, m, v)

    def lower(self, P: np.ndarray, source: str = "real") -> np.ndarray:
        """The lower 2.3 % quantile of the predicted cost (:func:`lower_bound`)."""
        return lower_bound(self.models, P, 1.0 if source == "real" else 0.0)

    def p_fall(self, P: np.ndarray) -> np.ndarray | None:
        """P_real(fall) at the rows of P, None without a fall model."""
        return self.models.safety.p_fall(np.atleast_2d(np.asarray(P, dtype=float)))

    def real_only(self) -> Models:
        """The same cost GP (same hyperparameters, GP units) conditioned on the real observations only: the
        thesis's hypothetical posterior "without simulation data" (Fig. 6.4)."""
        real = self.delta == 1
        cov = self.models.covariates
        pb = Problem(self.bounds, {}, self.gp_spec, self.X[real], self.delta[real], self.y[real],
                     np.random.default_rng(0), None, self.gp_spec, covariates=None if cov is None else cov[real])
        return Models(pb, self.options)


def lower_bound(models: Models, P: np.ndarray, delta: float) -> np.ndarray:
    """The lower 2.3 % quantile of the predicted cost of source ``delta`` at the rows of P: the latent's
    ``m - 2 s`` mapped to cost units. Under the identity transform that is the thesis's ``mean - 2 std``; under
    the log transform ``exp(m - 2 s)``, positive like the cost (``mean - 2 std`` of the log-normal is not a
    quantile and can be far below zero)."""
    P = np.atleast_2d(np.asarray(P, dtype=float))
    m, v = models.gp.predict(P, np.full(P.shape[0], float(delta)))
    q = np.asarray(m, dtype=float) - 2.0 * np.sqrt(np.maximum(np.asarray(v, dtype=float), 0.0))
    return q if models.transform == "identity" else np.exp(np.minimum(q, 700.0))


def _excluded_at(t: Trial) -> str:
    v = t.user_attrs.get("excluded_at")
    return str(v) if v else ""


def _complete_at(trials: list[Trial], moment: str, inclusive: bool) -> list[Trial]:
    """The trials that were complete at ``moment`` (an ISO timestamp), by number."""
    out = []
    for t in trials:
        if t.state not in (TrialState.COMPLETE, TrialState.EXCLUDED) or t.value is None:
            continue
        fin = t.datetime_complete or ""
        if not (fin <= moment if inclusive else fin < moment):
            continue
        if t.state == TrialState.EXCLUDED and _excluded_at(t) <= moment:
            continue
        out.append(t)
    return out


def _started(t: Trial) -> str:
    return t.datetime_start or t.datetime_created or ""


def _newest_before(trials: list[Trial], moment: str, key: str) -> Trial | None:
    """The newest trial asked before ``moment`` that stored a dict under ``info[key]``."""
    for t in sorted(trials, key=lambda t: t.number, reverse=True):
        if _started(t) < moment and isinstance(t.info.get(key), dict):
            return t
    return None


def _newest_fit_before(trials: list[Trial], moment: str) -> tuple[Trial | None, Trial | None]:
    """The newest trials asked before ``moment`` that stored a ``fitted_spec`` and a fall model's info."""
    return _newest_before(trials, moment, info_keys.FITTED_SPEC), _newest_before(trials, moment, info_keys.FALL_MODEL)


def fall_spec_of(spec: FallSpec, fall_info: object) -> FallSpec:
    """``spec`` with the fits a proposal stored in its ``info["fall_model"]`` (``fall_info``) in place of fitting
    them again: the lengthscale fit's ``lengthscales`` (with ``spec.fit``) and the error latent's ``std_err`` and
    ``lengthscales_err`` (with ``spec.fit_err``). A fit the proposal did not store stays switched on."""
    if not isinstance(fall_info, dict):
        return spec
    fit, err = fall_info.get("fit"), fall_info.get("error_fit")
    if spec.fit and spec.lengthscales is None and isinstance(fit, dict) and fit.get("lengthscales") is not None:
        spec = replace(spec, lengthscales=[float(v) for v in fit["lengthscales"]], fit=False)
    if spec.fit_err and isinstance(err, dict) and err.get("std_err") is not None:
        spec = replace(spec, std_err=float(err["std_err"]),
                       lengthscales_err=[float(v) for v in err["lengthscales_err"]], fit_err=False)
    return spec


def _view(setup: ModelSetup, done: list[Trial], fitted: tuple[Trial | None, Trial | None], how: str,
          number: int | None, declined: list[Trial] = ()) -> ModelView:
    """``fitted``: the trials whose stored cost-model fit and fall-model fits the view uses (None: none)."""
    X, delta, y, falls = model_data(done, setup.d, setup.fall_mode, declined)
    spec = setup.model
    gp_spec = None
    opts = setup.options
    cost_fit, fall_fit = fitted
    if cost_fit is not None and isinstance(cost_fit.info.get(info_keys.FITTED_SPEC), dict):
        gp_spec = ModelSpec.from_dict(dict(cost_fit.info[info_keys.FITTED_SPEC]))
    elif not spec.fit:
        how = "fixed"
    else:
        how = "fit"
    if fall_fit is not None:
        fall = fall_spec_of(opts.fall_model, fall_fit.info.get(info_keys.FALL_MODEL))
        opts = opts if fall is opts.fall_model else replace(opts, fall_model=fall)
    pb = Problem(setup.bounds, dict(setup.sources), spec, X, delta, y, np.random.default_rng(0), falls, gp_spec,
                 covariates=cost_covariates(setup.protocol, done, setup.fall_mode, declined))
    fallen = [] if falls is None else sorted(t.number for t in done if not has_cost(t))
    return ModelView(Models(pb, opts), setup.bounds, opts, X, delta, y, falls, [t.number for t in done], how, number,
                     fallen)


def at_trial(trials: list[Trial], number: int, setup: ModelSetup) -> ModelView:
    """The models of the proposal of trial ``number`` (the history complete when it was asked), from all of
    the study's ``trials``. For a trial the optimizer did not propose (enqueued, user-chosen), the model the
    study had at that moment."""
    t = next((t for t in trials if t.number == number), None)
    if t is None:
        raise KeyError(f"no trial number {number} among the study's {len(trials)} trials")
    moment = _started(t)
    done = _complete_at(trials, moment, inclusive=False)
    skipped = declined_at(trials, moment)
    if t.origin == "proposed" and isinstance(t.info.get(info_keys.FITTED_SPEC), dict):
        return _view(setup, done, (t, t), "proposal", number, skipped)
    if t.origin == "proposed" and not setup.model.fit:
        return _view(setup, done, (None, t), "fixed", number, skipped)
    fitted = _newest_fit_before(trials, moment)
    return _view(setup, done, fitted, "previous proposal", None, skipped)


def after(trials: list[Trial], n_complete: int | None, setup: ModelSetup) -> ModelView:
    """The models after the first ``n_complete`` complete trials of the study's ``trials`` (in the order they
    finished; all of the complete ones now if None): those of the proposal asked right then if there is one,
    else the newest stored fit before that moment on that history."""
    finished = sorted((t for t in trials if t.state in (TrialState.COMPLETE, TrialState.EXCLUDED)
                       and t.datetime_complete), key=lambda t: t.datetime_complete)
    if n_complete is None:
        moment = _END
        done = [t for t in trials if t.state == TrialState.COMPLETE]
        nxt = _END
    else:
        n = int(n_complete)
        if n <= 0:
            moment = ""
        else:
            moment = finished[min(n, len(finished)) - 1].datetime_complete
        done = _complete_at(trials, moment, inclusive=True) if n > 0 else []
        later = [t.datetime_complete for t in finished if t.datetime_complete > moment]
        nxt = later[0] if later else _END
    if n_complete is None:
        asked = _asked_on(trials, done)
    else:
        asked = [t for t in trials if t.origin == "proposed" and moment < _started(t) < nxt]
    for t in sorted(asked, key=lambda t: t.number):
        if isinstance(t.info.get(info_keys.FITTED_SPEC), dict) or not setup.model.fit:
            return at_trial(trials, t.number, setup)
    skipped = declined_at(trials, None if moment == _END else (moment + "\uffff" if moment else ""))  # inclusive
    return _view(setup, done, _newest_fit_before(trials, moment), "previous proposal", None, skipped)


def _asked_on(trials: list[Trial], done: list[Trial]) -> list[Trial]:
    """The open proposed trials asked when exactly ``done`` were complete."""
    numbers = {x.number for x in done}
    return [t for t in trials if t.origin == "proposed" and t.state in TrialState.OPEN
            and {x.number for x in _complete_at(trials, _started(t), False)} == numbers]


def proposal_now(trials: list[Trial]) -> Trial | None:
    """The first open trial the optimizer proposed from the study's present history (all complete trials), or
    None when no proposal was made from it yet."""
    done = [t for t in trials if t.state == TrialState.COMPLETE]
    return min(_asked_on(trials, done), key=lambda t: t.number, default=None)
