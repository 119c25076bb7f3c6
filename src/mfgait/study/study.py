"""The persistent ask/tell ``Study`` (Optuna's vocabulary) on one SQLite file.

A loop looks like::

    study = Study.create("runs/walk.db", {"FootAngleY.P": (0, 1), ...}, {"sim": 1.0, "real": 3.0})
    while study.should_stop() is None:
        trial = study.ask()
        study.tell(trial, evaluate(trial.params, trial.source))

The study holds no model state: every ``ask`` rebuilds the history (X, delta, y) from the *complete*
trials in storage and calls :func:`mfgait.bo.propose` with ``rng = default_rng([seed, k])`` where ``k``
is the number the new trial will get. So a study reopened after a crash proposes exactly what an
uninterrupted run would, and the same seed with the same history gives the same next proposal.

Pending trials: a trial handed out by ``ask`` and never told (state ``running``) survives a restart
and is listed by :meth:`Study.pending`. ``ask()`` never drops it silently: while one exists, ``ask()``
returns the oldest pending trial again (the caller re-runs it, or calls :meth:`Study.abandon`).
``ask(new=True)`` skips that rule, for callers that evaluate several trials at once. Enqueued points
(state ``waiting``, from :meth:`Study.enqueue`) are handed out by ``ask`` before any new proposal.

Every write (ask, enqueue, tell, fail, abandon, a recorded stop) is one transaction committed before the call
returns; invalid input raises before anything is written, so a refused call leaves the stored study unchanged.
"""

from __future__ import annotations

import math
import numbers
import time
import uuid
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from mfgait.bo import METHODS, FallData, ModelSpec, StopRule, kld_filter_update, propose, recommend
from mfgait.bo.fall_budget import BudgetState
from mfgait.bo.options import MethodOptions, ModelOptions
from mfgait.errors import ProposalRefused, StorageError, TrialStateError
from mfgait.jsonsafe import to_jsonable as _jsonable
from mfgait.study import channel, declined, history, info_keys, model_view, settings, storage
from mfgait.study.history import FALL_MODES, fall_outcome, probe_outcome
from mfgait.study.mirror import TrialMirror
from mfgait.study.point_check import checked_point
from mfgait.study.storage import encode as _check_json
from mfgait.study.trial import StudyInputError, Trial, TrialState
from mfgait.study.trial import now_iso as _now

__all__ = ["FALL_MODES", "Study", "fall_outcome", "probe_outcome"]

_ORIGIN_PROPOSED = "proposed"
_ORIGIN_USER = "user"
_ORIGIN_ENQUEUED = "enqueued"


class Study:
    """A persistent ask/tell optimization study. Use :meth:`create` or :meth:`load`, not the constructor."""

    def __init__(self, path: Path, conn: storage.StudyConnection) -> None:
        self.path = path
        self._store = storage.StudyStore(conn, path)
        meta = self._store.meta()
        try:
            self.name: str = str(meta["name"])
            self.method: str = str(meta["method"])
            self._params: list[tuple[str, float, float]] = [(str(n), float(lo), float(hi)) for n, lo, hi in
                                                            meta["params"]]
            self.sources: dict[str, float] = {str(k): float(v) for k, v in meta["sources"].items()}
            stored = dict(meta["model"])
            if "prior" not in stored:  # a study stored before the data prior: its fit (if any) was spec-centred
                stored["prior"] = "spec"
            self.model: ModelSpec = ModelSpec.from_dict(stored)
            stop = dict(meta["stop"])
            stop.setdefault("filter", "literal")  # a study stored before the filter form existed used (5.15) as printed
            self.stop: StopRule = StopRule.from_dict(stop)
            self.seed: int = int(meta["seed"])
            self.options: dict = dict(meta.get("options") or {})
            self.created: str = str(meta["created"])
            self.study_id: str | None = None if meta.get("study_id") is None else str(meta["study_id"])
        except (KeyError, TypeError, ValueError) as exc:
            conn.close()
            raise StorageError(f"{path}: the study's meta table is incomplete or invalid ({exc!r})") from exc
        #: why this study cannot be written (opened read-only), or None
        self.read_only: str | None = self._store.read_only
        #: the operator channel of the pending real trials (:mod:`mfgait.study.channel`)
        self.channel = channel.OperatorChannel(self._store, self._resolve, self.validate_params)

    # ------------------------------------------------------------------ creation and opening
    @classmethod
    def create(
        cls,
        path: str | Path,
        params: Mapping[str, tuple[float, float]],
        sources: Mapping[str, float],
        method: str = "mfes",
        model: ModelSpec | dict | None = None,
        stop: StopRule | dict | None = None,
        seed: int = 0,
        options: dict | None = None,
        name: str | None = None,
    ) -> Study:
        """Create a new study file at ``path`` (it must not exist).

        params: ordered mapping name -> (low, high); sources: {"sim": u_sim, "real": u_real} with the costs
        u_i > 0 of MF-ES (4.21) ("real" is required, "sim" optional); method: one of ``mfgait.bo.METHODS``;
        model: GP hyperparameters (``ModelSpec`` or its dict; default ``ModelSpec()``: a MAP fit at every
        proposal around a data-scaled prior, :mod:`mfgait.bo.hyperfit`; ``ModelSpec(fit=False)`` is the
        thesis's fixed model); stop: termination
        criteria (``StopRule`` or its dict; default: none); seed: base of the proposals' random streams;
        options (JSON-able): the method's settings (:mod:`mfgait.bo.options`, validated here: an unknown key
        raises) and the study's own entries (:data:`mfgait.study.settings.STUDY_KEYS`); ``options["falls"] =
        "constraint"
        makes the study read each trial's fall outcome from its user_attrs (:meth:`model_data`).
        """
        path = Path(path)
        plist = settings.validate_params(params)
        srcs = settings.validate_sources(sources)
        if method not in METHODS:
            raise StudyInputError(f"study method {method!r} is unknown; choose one of {', '.join(METHODS)}")
        try:
            spec = model if isinstance(model, ModelSpec) else ModelSpec.from_dict(dict(model or {}))
            rule = stop if isinstance(stop, StopRule) else StopRule.from_dict(dict(stop or {}))
        except (TypeError, ValueError) as exc:
            raise StudyInputError(f"study model/stop settings are invalid: {exc}") from exc
        settings.validate_model(spec, len(plist))
        if spec.lengthscales is not None and len(spec.lengthscales) != len(plist):
            raise StudyInputError(
                f"study model: {len(spec.lengthscales)} lengthscales for {len(plist)} parameters"
            )
        if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
            raise StudyInputError(f"study seed must be a non-negative integer, got {seed!r}")
        opts = dict(options or {})
        _check_json(opts, "study options", path)
        settings.method_options(method, opts)
        meta = {
            "name": name if name is not None else path.stem,
            "method": method,
            "params": [[n, lo, hi] for n, lo, hi in plist],
            "sources": srcs,
            "model": _jsonable(spec.to_dict()),
            "stop": _jsonable(rule.to_dict()),
            "seed": int(seed),
            "options": opts,
            "created": _now(),
            "stop_reason": None,
            "study_id": uuid.uuid4().hex,
        }
        conn = storage.create_database(path, meta)
        return cls(path, conn)

    @classmethod
    def load(cls, path: str | Path, *, any_thread: bool = False) -> Study:
        """Open an existing study; its history, pending trials and settings come from the file. ``any_thread``:
        the study may be used from any thread, one at a time (the caller's lock; SQLite's
        ``check_same_thread=False``)."""
        path = Path(path)
        return cls(path, storage.open_database(path, any_thread))

    def close(self) -> None:
        self._store.close()

    def data_version(self) -> int:
        """SQLite's ``PRAGMA data_version``: it changes when another connection has committed since the last call."""
        return self._store.data_version()

    def snapshot(self, mirror: TrialMirror | None = None) -> Any:
        """A block in which every read of the trials answers from one read (:meth:`StudyStore.snapshot`), or,
        with ``mirror``, from the trials of that :class:`~mfgait.study.mirror.TrialMirror` as of its last
        refresh (it must mirror this study)."""
        if mirror is None:
            return self._store.snapshot(self.study_id)
        if mirror.study_id != self.study_id or (not mirror.trials and self._store.count()):
            raise ValueError(f"{self.path}: the mirror does not hold this study's trials (refresh it first)")
        return self._store.snapshot(self.study_id, mirror.trials)

    def changes_since(self, last: int) -> tuple[list[Trial], int, int] | None:
        """The trials inserted or updated after change number ``last`` (-1: all), the newest change number and
        the number of trials, from one read (:meth:`StudyStore.changes_since`; None for a read-only file older
        than the change counter). :class:`~mfgait.study.mirror.TrialMirror` keeps the trials up to date with it."""
        return self._store.changes_since(self.study_id, last)

    def __enter__(self) -> Study:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"Study({str(self.path)!r}, method={self.method!r}, trials={self._store.count()})"

    # ------------------------------------------------------------------ read access
    @property
    def param_names(self) -> list[str]:
        return [n for n, _, _ in self._params]

    @property
    def bounds(self) -> np.ndarray:
        """(d, 2) array of (low, high) in parameter order."""
        return np.array([[lo, hi] for _, lo, hi in self._params], dtype=float)

    @property
    def stop_reason(self) -> str | None:
        """Why the study stopped (recorded by :meth:`should_stop`), or ``None``."""
        return self._store.stop_reason()

    def _rows(self, *states: str) -> list[Trial]:
        return self._store.trials(self.study_id, states or None)

    @property
    def trials(self) -> list[Trial]:
        """All trials, by number."""
        return self._rows()

    def trial(self, number: int) -> Trial:
        rows = self._store.trials(self.study_id, number=int(number))
        if not rows:
            raise TrialStateError(f"{self.path}: no trial number {number} (the study has {self._store.count()} "
                                  "trials)")
        return rows[0]

    def pending(self) -> list[Trial]:
        """Trials asked but never told (state running), oldest first: re-run or abandon them."""
        return self._rows(TrialState.RUNNING)

    def waiting(self) -> list[Trial]:
        """Enqueued trials not handed out yet, oldest first."""
        return self._rows(TrialState.WAITING)

    def complete_trials(self) -> list[Trial]:
        """The complete trials (not the excluded ones): the data the model is built from."""
        return self._rows(TrialState.COMPLETE)

    def spent_trials(self) -> list[Trial]:
        """The trials that were evaluated and told a cost: complete and excluded ones (what the budget counts)."""
        return self._rows(TrialState.COMPLETE, TrialState.EXCLUDED)

    def history(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(X, delta, y) of the complete trials, in trial order: the data the model is built from."""
        done = self.complete_trials()
        d = len(self._params)
        X = np.array([t.x for t in done], dtype=float).reshape(-1, d)
        delta = np.array([t.delta for t in done], dtype=int)
        y = np.array([t.value for t in done], dtype=float)
        return X, delta, y

    @property
    def fall_mode(self) -> str:
        """``options["falls"]`` (:func:`mfgait.study.history.fall_mode`): ``"constraint"`` or ``"clip"``."""
        return history.fall_mode(self.options)

    def model_data(self, done: list[Trial] | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, FallData | None]:
        """(X, delta, y) and fall data of the complete (or ``done``) and declined trials (history.model_data)."""
        done = self.complete_trials() if done is None else done
        return history.model_data(done, len(self._params), self.fall_mode, history.declined_at(self.trials))

    def fall_budget(self, done: list[Trial] | None = None) -> BudgetState | None:
        """The fall budget's state after the complete trials ``done`` (default: all), or None without a budget
        (:func:`.history.fall_budget_state`)."""
        done = self.complete_trials() if done is None else done
        return history.fall_budget_state(self.options, done, self.stop.max_real)

    def best_real(self, done: list[Trial] | None = None) -> Trial | None:
        """The complete real trial with the lowest cost (the first one on ties) among those in which the robot
        did not fall (:attr:`Trial.fell`), or ``None``. A fall is never the best observed trial, whatever value
        it was told (J_max in both fall modes: lower than an unclipped cost in ``constraint`` mode, tied with
        the clipped ones in ``clip`` mode). ``done``: these complete trials instead of all of them."""
        best: Trial | None = None
        for t in self.complete_trials() if done is None else done:
            if t.source == "real" and not t.fell and (best is None or t.value < best.value):
                best = t
        return best

    def total_cost(self) -> float:
        """Sum of the source costs u_i over the evaluated trials (complete and excluded: both were run)."""
        return float(sum(self.sources[t.source] for t in self.spent_trials()))

    def last_kld_filtered(self) -> float | None:
        """The filtered KLD of the newest complete trial that has one (:func:`.history.last_kld_filtered`)."""
        return history.last_kld_filtered(self.complete_trials())

    def should_stop(self) -> str | None:
        """The stored stop rule's reason to stop now, or ``None``; a reason is recorded as ``stop_reason``.

        n_iter = evaluated trials, n_real = evaluated real trials, total cost = sum of u_i over them (evaluated:
        complete or excluded; an excluded trial left the model, not the budget), KLD = the filtered KLD
        (5.14), (5.15) of the last complete trial that has one.
        """
        spent = self.spent_trials()
        done = [t for t in spent if t.state == TrialState.COMPLETE]
        n_real = sum(1 for t in spent if t.source == "real")
        cost = float(sum(self.sources[t.source] for t in spent))
        reason = self.stop.check(len(spent), n_real, cost, history.last_kld_filtered(done),
                                 real_source="real" in self.sources)
        if reason is not None and self.stop_reason != reason and not self.read_only:
            self._store.record_stop_reason(reason)
        return reason

    # ------------------------------------------------------------------ validation helpers
    def _check_point(self, params: Any, source: Any) -> tuple[dict[str, float], str]:
        return checked_point(str(self.path), params, source, tuple(self.sources), self._params)

    def validate_params(self, params: Any) -> dict[str, float]:
        """``params`` checked as ``ask``/``enqueue`` check them (names, numbers, within bounds); StudyInputError."""
        return self._check_point(params, "real")[0]

    def _default_source(self, source: str | None) -> str:
        if source is not None:
            return source
        if len(self.sources) == 1:
            return next(iter(self.sources))
        raise StudyInputError(f"{self.path}: say which source to evaluate ({', '.join(self.sources)})")

    def _resolve(self, trial_or_number: Trial | int) -> Trial:
        """The stored trial; a :class:`Trial` object must be this study's (study id, source and parameters)."""
        number = trial_or_number.number if isinstance(trial_or_number, Trial) else trial_or_number
        if isinstance(number, bool) or not isinstance(number, numbers.Integral):
            raise TrialStateError(f"{self.path}: a trial number must be an integer, got {number!r}")
        stored = self.trial(int(number))
        if isinstance(trial_or_number, Trial):
            t = trial_or_number
            if t.study_id is not None and self.study_id is not None and t.study_id != self.study_id:
                raise TrialStateError(f"{self.path}: trial {t.number} given belongs to another study (study id "
                                      f"{t.study_id}, this study is {self.study_id}); nothing was stored")
            if t.source != stored.source or t.params != stored.params:
                raise TrialStateError(
                    f"{self.path}: the trial object given as #{t.number} ({t.source}, {t.params}) is not this "
                    f"study's trial #{t.number} ({stored.source}, {stored.params}); nothing was stored")
        return stored

    # ------------------------------------------------------------------ ask / enqueue
    def enqueue(self, params: Mapping[str, float], source: str | None = None) -> Trial:
        """Queue a user-chosen point (initial design, calibration); ``ask`` hands it out before proposing."""
        p, src = self._check_point(params, self._default_source(source))
        number = self._store.add_trial(TrialState.WAITING, src, p, _ORIGIN_ENQUEUED, {"origin": _ORIGIN_ENQUEUED})
        return self.trial(number)

    def ask(self, params: Mapping[str, float] | None = None, source: str | None = None, *, new: bool = False,
            fantasize_pending: bool = False, only_sources: tuple[str, ...] | None = None) -> Trial:
        """The next trial to evaluate (state running, committed before return).

        With ``params`` (and ``source`` if the study has two sources): that user-chosen point. Otherwise, in
        this order: the oldest pending (asked, never told) trial again unless ``new=True``; the oldest
        enqueued trial; a new proposal of the study's method from the complete trials.

        For an asynchronous loop (``new=True``): ``fantasize_pending`` adds every pending trial to the
        proposal's history at its believed value (the kriging believer, :mod:`mfgait.bo.fantasy`; recorded in
        the trial's ``info["fantasized"]``; the recommendation uses the complete trials only), and
        ``only_sources`` restricts the sources the method may choose (``mfes`` only), e.g. ``("sim",)``.
        """
        if only_sources is not None:
            bad = [s for s in only_sources if s not in self.sources]
            if bad or not only_sources:
                raise StudyInputError(f"{self.path}: only_sources {only_sources!r}: sources are "
                                      f"{', '.join(self.sources)}")
            if self.method != "mfes":
                raise StudyInputError(f"{self.path}: only_sources needs the mfes method, not {self.method!r}")
        if params is not None:
            p, src = self._check_point(params, self._default_source(source))
            return self.trial(self._store.add_trial(TrialState.RUNNING, src, p, _ORIGIN_USER, {"origin": _ORIGIN_USER}))
        if source is not None:
            raise StudyInputError(f"{self.path}: ask(source=...) needs params too (the method picks the source)")
        if not new:
            pend = self.pending()
            if pend:
                return pend[0]
        claimed = self._store.claim_waiting()
        if claimed is not None:
            return self.trial(claimed)
        return self._ask_proposal(fantasize_pending, only_sources)

    def _ask_proposal(self, fantasize_pending: bool = False, only_sources: tuple[str, ...] | None = None) -> Trial:
        number, done, d = self._store.next_number(), self.complete_trials(), len(self._params)
        skipped = history.declined_at(self.trials)  # read once: the model data, the move off them, the record
        X, delta, y, falls = history.model_data(done, d, self.fall_mode, skipped)
        covariates = history.study_covariates(self.options, done, self.fall_mode, skipped)
        bounds = self.bounds
        t0 = time.perf_counter()
        pend = self.pending() if fantasize_pending and self.method != "random" else []
        extra_settings: dict[str, Any] = {} if only_sources is None else {"sources": list(only_sources)}
        budget = self.fall_budget(done) if falls is not None and self.method != "random" else None
        if budget is not None:  # the method sees the budget's state (bo.fall_budget), not the bare number
            extra_settings["fall_budget"] = {"state": budget.to_dict()}
        opts = settings.method_options(self.method, self.options, **extra_settings)
        extra: dict[str, Any] = {"falls": falls} if falls is not None else {}
        if covariates is not None:
            extra["covariates"] = covariates
        if pend:  # the kriging believer in the proposal's own cost GP (bo.fantasy); fall data unchanged
            extra["pending"] = (np.array([t.x for t in pend], dtype=float).reshape(-1, d),
                                np.array([t.delta for t in pend], dtype=int))
        spec = self.model_for_fit()
        def run(o: MethodOptions) -> Any:
            return propose(self.method, bounds, dict(self.sources), spec, X, delta, y,
                           np.random.default_rng([self.seed, number]), o, **extra)
        try:
            prop = declined.off_declined(self, run(opts), run, opts, skipped)  # off the trials the operator declined
        except ProposalRefused as exc:  # no query the fall budget covers: the study's stop, with its reason
            if not self.read_only:
                self._store.record_stop_reason(str(exc))
            raise
        fantasized = [{"number": t.number, **f}
                      for t, f in zip(pend, prop.info.pop(info_keys.FANTASIZED, []), strict=True)]
        t_prop = time.perf_counter() - t0
        x = np.asarray(prop.x, dtype=float).reshape(-1)
        if x.shape != (d,) or not np.all(np.isfinite(x)):
            raise RuntimeError(f"method {self.method!r} proposed an invalid point {x!r}")
        width = bounds[:, 1] - bounds[:, 0]
        if np.any(x < bounds[:, 0] - 1e-9 * width) or np.any(x > bounds[:, 1] + 1e-9 * width):
            raise RuntimeError(f"method {self.method!r} proposed {x!r}, outside the bounds {bounds.tolist()}")
        x = np.clip(x, bounds[:, 0], bounds[:, 1])
        if prop.source not in self.sources:
            raise RuntimeError(f"method {self.method!r} proposed source {prop.source!r}, not one of {self.sources}")
        t0 = time.perf_counter()
        # with a MAP fit: the proposal's hyperparameters, not a second fit
        fitted = prop.info.get(info_keys.FITTED_SPEC)
        # the proposal's own models (cost GP of the complete data, fall classifier) when they were built as
        # recommend builds them (one BLAS thread), so the record is the same as from a rebuild
        reuse = prop.models if opts.blas_threads == 1 else None
        rec, rec_err = self._recommendation(X, delta, y, number,
                                            ModelSpec.from_dict(dict(fitted)) if fitted else None, falls, reuse,
                                            best=self.best_real(done), cov=covariates)
        t_rec = time.perf_counter() - t0
        raw = prop.info.get(info_keys.DH_SELECTED)
        kld_f = None
        if raw is not None and math.isfinite(float(raw)):
            kld_f = kld_filter_update(history.last_kld_filtered(done), float(raw), self.stop.v, self.stop.filter)
        info = _jsonable(dict(prop.info))
        info.update({
            "origin": _ORIGIN_PROPOSED,
            "method": self.method,
            "rng_key": [self.seed, number],
            "n_history": int(len(y)),
            "kld_raw": None if raw is None else float(raw),
            "kld_filtered": kld_f,
            "recommendation": _jsonable(rec),
            "recommendation_error": rec_err,
            "seconds_propose": t_prop,
            "seconds_recommend": t_rec,
        })
        info.update(declined.described(skipped, self.fall_mode, prop.info))
        if fantasized or only_sources is not None:
            info[info_keys.FANTASIZED] = fantasized
            info[info_keys.ONLY_SOURCES] = None if only_sources is None else list(only_sources)
        params = {n: float(v) for n, v in zip(self.param_names, x, strict=True)}
        self._store.add_trial(TrialState.RUNNING, prop.source, params, _ORIGIN_PROPOSED, info, number=number)
        return self.trial(number)

    def _recommendation(self, X: np.ndarray, delta: np.ndarray, y: np.ndarray, number: int,
                        gp_spec: ModelSpec | None = None, falls: FallData | None = None, models: Any = None,
                        best: Trial | None = None, cov: np.ndarray | None = None) -> tuple[dict | None, str | None]:
        """The recommendation from this history: Random Search's is its best observed real point
        (theta_best of Algorithm 1); the GP methods' is :func:`mfgait.bo.recommend` with the study's model
        (``gp_spec``: a proposal's fitted hyperparameters, used as they are) and, in ``constraint`` mode,
        the fall constraint ``p_fall_recommend``; ``models``: the proposal's fitted models of this history
        (``Proposal.models``), reused instead of built again.

        ``best``: the best observed real trial of this history (:meth:`best_real`), never a fall. It is the
        record's ``best_observed_x`` / ``best_observed_y`` (``bo.recommend`` sees only costs: in ``clip`` mode
        a fall is a cost J_max to it) and Random Search's recommendation; a study whose real trials all fell
        has none."""
        observed = {"best_observed_x": None if best is None else best.x.tolist(),
                    "best_observed_y": None if best is None else float(best.value)}
        if self.method == "random":
            if best is None:
                return None, "no real trial without a fall yet"
            return {"x": best.x.tolist(), "mean": None, "std": None, **observed}, None
        rec = recommend(self.bounds, self.model, X, delta, y, np.random.default_rng([self.seed, number, 1]),
                        falls=falls, options=self.method_options, gp_spec=gp_spec, models=models,
                        covariates=cov)
        return {**dict(rec), **observed}, None

    @property
    def method_options(self) -> MethodOptions:
        """The method's validated settings (:mod:`mfgait.bo.options`) from the stored options."""
        return settings.method_options(self.method, self.options)

    @property
    def model_options(self) -> ModelOptions:
        """The cost and fall models' settings (:func:`mfgait.study.settings.model_options`)."""
        return settings.model_options(self.method, self.options)

    def model_for_fit(self) -> ModelSpec:
        """The study's model, warm-started (``fit_start``) from the newest proposal's fitted hyperparameters
        when it is fitted (:mod:`mfgait.bo.hyperfit`); the stored model itself otherwise."""
        if not self.model.fit:
            return self.model
        last = self._store.latest_fitted_spec()
        return replace(self.model, fit_start=dict(last)) if isinstance(last, dict) else self.model

    def model_at(self, number: int):
        """The cost and fall models the proposal of trial ``number`` used (:func:`mfgait.study.model_view.at_trial`)."""
        self.trial(number)  # an unknown number is a TrialStateError naming it
        return model_view.at_trial(self.trials, int(number), self._setup())

    def model_after(self, n_complete: int | None = None):
        """The models after the first ``n_complete`` complete trials, all if None
        (:func:`mfgait.study.model_view.after`)."""
        return model_view.after(self.trials, n_complete, self._setup())

    def _setup(self) -> model_view.ModelSetup:
        return model_view.ModelSetup(self.bounds, dict(self.sources), self.model, self.model_options,
                                     len(self._params), self.fall_mode,
                                     history.offsets_protocol(self.options))

    def fitted_model(self) -> ModelSpec:
        """The hyperparameters of the newest proposal (its ``fitted_spec``), or the study's fixed model."""
        spec = self.model_for_fit()
        return ModelSpec.from_dict(spec.fit_start) if spec.fit_start else spec

    def recommend(self) -> dict | None:
        """The recommendation from all complete trials now (what the next ``ask`` would store)."""
        X, delta, y, falls = self.model_data()
        spec, done = self.model_for_fit(), self.complete_trials()
        cov = history.study_covariates(self.options, done, self.fall_mode, history.declined_at(self.trials))
        gp_spec = ModelSpec.from_dict(dict(spec.fit_start)) if spec.fit_start else None
        rec, _ = self._recommendation(X, delta, y, self._store.next_number(), gp_spec, falls, best=self.best_real(),
                                      cov=cov)
        return None if rec is None else _jsonable(rec)

    # ------------------------------------------------------------------ tell / fail / abandon
    def _finish(self, trial_or_number: Trial | int, state: str, value: float | None, reason: str | None,
                user_attrs: dict | None, raw: Any) -> Trial:
        t = self._resolve(trial_or_number)
        if t.state not in TrialState.OPEN:
            told = f"told cost {t.value!r}" if t.state == TrialState.COMPLETE else f"finished as {t.state}"
            raise TrialStateError(f"{self.path}: trial {t.number} is already {told}; it cannot be changed")
        attrs_text = None
        if user_attrs is not None:
            if not isinstance(user_attrs, Mapping) or not all(isinstance(k, str) for k in user_attrs):
                raise StudyInputError(f"{self.path}: user_attrs must be a mapping with string keys, got {user_attrs!r}")
            attrs_text = _check_json(dict(t.user_attrs) | _jsonable(dict(user_attrs)), "user_attrs", self.path)
        raw_text = None if raw is None else _check_json(_jsonable(raw), "raw", self.path)
        self._store.finish_trial(t.number, state, value, reason, attrs_text, raw_text)
        return self.trial(t.number)

    def tell(self, trial_or_number: Trial | int, cost: float, *, user_attrs: dict | None = None,
             raw: Any = None) -> Trial:
        """Record the cost of a running (or waiting) trial; committed before return.

        user_attrs: extra JSON data kept with the trial (merged into existing ones), e.g. ``fell``, the
        costs of the single runs of an averaged trial, a log file path. raw: any JSON-able raw result.
        """
        if isinstance(cost, bool) or not isinstance(cost, numbers.Real):
            raise StudyInputError(f"{self.path}: the cost must be a real number, got {cost!r}")
        value = float(cost)
        if not math.isfinite(value):
            raise StudyInputError(
                f"{self.path}: the cost must be finite, got {value!r} (use fail() for a failed trial)"
            )
        return self._finish(trial_or_number, TrialState.COMPLETE, value, None, user_attrs, raw)

    def fail(self, trial_or_number: Trial | int, reason: str = "", *, user_attrs: dict | None = None) -> Trial:
        """Mark a trial as failed (no cost; it does not enter the model)."""
        return self._finish(trial_or_number, TrialState.FAIL, None, str(reason), user_attrs, None)

    def abandon(self, trial_or_number: Trial | int, reason: str = "") -> Trial:
        """Give up a waiting or pending trial (e.g. one left over by a crash that will not be re-run)."""
        return self._finish(trial_or_number, TrialState.ABANDONED, None, str(reason), None, None)

    def exclude(self, trial_or_number: Trial | int, reason: str) -> Trial:
        """Take a complete trial out of the model (state ``excluded``): its cost and ``reason`` stay stored and it
        stays listed, but it no longer enters :meth:`history`, the recommendation or the best real trial. It still
        counts in the budget of the stop rule (it was run). Nothing is deleted."""
        why = str(reason).strip()
        if not why:
            raise StudyInputError(f"{self.path}: say why the trial is excluded (the reason is kept with it)")
        t = self._resolve(trial_or_number)
        if t.state != TrialState.COMPLETE:
            hint = "; use abandon for a waiting or running trial" if t.state in TrialState.OPEN else ""
            raise TrialStateError(f"{self.path}: trial {t.number} is {t.state}; only a complete trial can be "
                                  f"excluded{hint}")
        attrs = _check_json(dict(t.user_attrs) | {"excluded_at": _now()}, "user_attrs", self.path)
        self._store.exclude_trial(t.number, why, attrs)
        return self.trial(t.number)

    def add_trial(self, params: Mapping[str, float], source: str | None, cost: float, *,
                  user_attrs: dict | None = None) -> Trial:
        """Add an already evaluated point as a complete trial in one transaction (import of old data)."""
        p, src = self._check_point(params, self._default_source(source))
        if isinstance(cost, bool) or not isinstance(cost, numbers.Real) or not math.isfinite(float(cost)):
            raise StudyInputError(f"{self.path}: the cost must be a finite real number, got {cost!r}")
        attrs = _check_json(_jsonable(dict(user_attrs or {})), "user_attrs", self.path)
        number = self._store.add_complete_trial(src, p, _ORIGIN_USER, {"origin": _ORIGIN_USER}, float(cost), attrs)
        return self.trial(number)

    # ------------------------------------------------------------------ notes
    def annotate(self, trial_or_number: Trial | int, text: str, by: str = "user") -> Trial:
        """Append a note to any trial's ``user_attrs["notes"]`` (its state, cost and parameters never change)."""
        t = self._resolve(trial_or_number)
        channel.add_note(self._store, t, text, by)
        return self.trial(t.number)
