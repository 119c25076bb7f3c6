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

Every write (ask, enqueue, tell, fail, abandon, a recorded stop) is one transaction committed before
the call returns; invalid input raises before anything is written, so a refused call leaves the
stored study unchanged.
"""

from __future__ import annotations

import json
import math
import numbers
import time
import uuid
from collections.abc import Mapping
from dataclasses import replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from mfgait.bo import METHODS, SOURCES, FallData, ModelSpec, StopRule, kld_filter_update, propose, recommend
from mfgait.bo.fall_budget import BudgetState
from mfgait.bo.fall_budget import state as fall_budget_state
from mfgait.bo.kernels import make_kernel
from mfgait.errors import StorageError, TrialStateError
from mfgait.jsonsafe import to_jsonable as _jsonable
from mfgait.study import channel, storage
from mfgait.study.trial import StudyInputError, Trial, TrialState

FALL_MODES = ("clip", "constraint")
_ORIGIN_PROPOSED = "proposed"
_ORIGIN_USER = "user"
_ORIGIN_ENQUEUED = "enqueued"


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="microseconds")


def _check_json(obj: Any, what: str, path: Path) -> str:
    try:
        return storage.dumps(obj)
    except (TypeError, ValueError) as exc:
        raise StudyInputError(f"{path}: {what} must be JSON-serializable ({exc})") from exc


def _validate_params(params: Any) -> list[tuple[str, float, float]]:
    if isinstance(params, Mapping):
        items = list(params.items())
    else:
        try:
            items = [(p[0], (p[1], p[2])) if len(p) == 3 else (p[0], p[1]) for p in params]
        except (TypeError, IndexError) as exc:
            raise StudyInputError(f"study params must be a mapping name -> (low, high), got {params!r}") from exc
    if not items:
        raise StudyInputError("study params: at least one parameter is needed")
    out: list[tuple[str, float, float]] = []
    seen: set[str] = set()
    for name, rng in items:
        if not isinstance(name, str) or not name:
            raise StudyInputError(f"study params: parameter names must be non-empty strings, got {name!r}")
        if name in seen:
            raise StudyInputError(f"study params: duplicate parameter name {name!r}")
        seen.add(name)
        try:
            low, high = (float(v) for v in rng)
        except (TypeError, ValueError) as exc:
            raise StudyInputError(f"study params: {name!r} needs (low, high), got {rng!r}") from exc
        if not (math.isfinite(low) and math.isfinite(high) and low < high):
            raise StudyInputError(f"study params: {name!r} needs finite low < high, got ({low}, {high})")
        if not math.isfinite(high - low):
            raise StudyInputError(f"study params: {name!r}: the width of ({low}, {high}) overflows a float")
        out.append((name, low, high))
    return out


def _validate_model(spec: ModelSpec, d: int) -> None:
    """Refuse hyperparameters no GP can use (else every ``ask`` fails later with a bare ValueError)."""
    try:
        make_kernel(str(spec.kernel), np.ones(d), 1.0, 0.25)
    except (ValueError, AttributeError) as exc:
        raise StudyInputError(f"study model: kernel {spec.kernel!r} is unknown; choose 'se' or 'rq'") from exc

    def number(field: str, v: Any, positive: bool) -> None:
        ok = not isinstance(v, bool) and isinstance(v, numbers.Real) and math.isfinite(float(v))
        if not ok or (float(v) <= 0 if positive else float(v) < 0):
            need = "> 0" if positive else ">= 0"
            raise StudyInputError(f"study model: {field} must be a finite number {need}, got {v!r}")

    if spec.lengthscales is not None:
        ls = spec.lengthscales if isinstance(spec.lengthscales, list | tuple) else [spec.lengthscales]
        for i, v in enumerate(ls):
            number(f"lengthscales[{i}]", v, True)
    number("alpha", spec.alpha, True)
    for field in ("std_sim", "std_err", "noise_sim", "noise_real"):
        number(field, getattr(spec, field), False)
    for field in ("mean_sim", "mean_err"):
        v = getattr(spec, field)
        if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(float(v)):
            raise StudyInputError(f"study model: {field} must be a finite number, got {v!r}")
    if not isinstance(spec.fit, bool):
        raise StudyInputError(f"study model: fit must be true or false, got {spec.fit!r}")


def _validate_sources(sources: Any) -> dict[str, float]:
    if not isinstance(sources, Mapping) or not sources:
        raise StudyInputError(f"study sources must be a mapping source -> cost, e.g. {{'sim': 1, 'real': 3}}, "
                              f"got {sources!r}")
    out: dict[str, float] = {}
    for src in SOURCES:  # canonical order
        if src not in sources:
            continue
        cost = sources[src]
        if isinstance(cost, bool) or not isinstance(cost, numbers.Real) or not (
            math.isfinite(float(cost)) and float(cost) > 0
        ):
            raise StudyInputError(f"study sources: cost of {src!r} must be a finite number > 0, got {cost!r}")
        out[src] = float(cost)
    unknown = [s for s in sources if s not in SOURCES]
    if unknown:
        raise StudyInputError(f"study sources: unknown source {unknown[0]!r}; sources are {', '.join(SOURCES)}")
    if "real" not in out:
        raise StudyInputError("study sources: the 'real' source (the target) is required")
    return out


def fall_outcome(t: Trial) -> tuple[int, int] | None:
    """``(k, n)``: k of the trial's n runs fell, from its user_attrs (``falls`` with ``n_runs`` or ``runs`` for
    an averaged simulation, ``fell`` for a single trial), or None when the trial says nothing about falls."""
    ua = t.user_attrs
    if "falls" in ua and ua.get("falls") is not None:
        n = ua.get("n_runs")
        if n is None and isinstance(ua.get("runs"), list):
            n = len(ua["runs"])
        if n is not None and int(n) >= 1:
            return min(int(ua["falls"]), int(n)), int(n)
    if "fell" in ua and ua.get("fell") is not None:
        return int(bool(ua["fell"])), 1
    return None


def probe_outcome(t: Trial) -> tuple[int, int] | None:
    """``(k, n)``: k of the simulated trial's n robustness probes fell (``probe_falls`` of ``probe_n``), or None."""
    ua = t.user_attrs
    if t.source != "sim" or ua.get("probe_falls") is None or not ua.get("probe_n"):
        return None
    n = int(ua["probe_n"])
    return min(int(ua["probe_falls"]), n), n


class Study:
    """A persistent ask/tell optimization study. Use :meth:`create` or :meth:`load`, not the constructor."""

    def __init__(self, path: Path, conn: Any) -> None:
        self.path = path
        self._conn = conn
        meta = storage.read_meta(conn, path)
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
        self.read_only: str | None = getattr(conn, "read_only", None)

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
        options: passed to ``mfgait.bo.propose`` unchanged (JSON-able); ``options["falls"] = "constraint"``
        makes the study read each trial's fall outcome from its user_attrs (:meth:`model_data`).
        """
        path = Path(path)
        plist = _validate_params(params)
        srcs = _validate_sources(sources)
        if method not in METHODS:
            raise StudyInputError(f"study method {method!r} is unknown; choose one of {', '.join(METHODS)}")
        try:
            spec = model if isinstance(model, ModelSpec) else ModelSpec.from_dict(dict(model or {}))
            rule = stop if isinstance(stop, StopRule) else StopRule.from_dict(dict(stop or {}))
        except (TypeError, ValueError) as exc:
            raise StudyInputError(f"study model/stop settings are invalid: {exc}") from exc
        _validate_model(spec, len(plist))
        if spec.lengthscales is not None and len(spec.lengthscales) != len(plist):
            raise StudyInputError(
                f"study model: {len(spec.lengthscales)} lengthscales for {len(plist)} parameters"
            )
        if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
            raise StudyInputError(f"study seed must be a non-negative integer, got {seed!r}")
        opts = dict(options or {})
        _check_json(opts, "study options", path)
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
    def load(cls, path: str | Path) -> Study:
        """Open an existing study; its history, pending trials and settings come from the file."""
        path = Path(path)
        return cls(path, storage.open_database(path))

    def close(self) -> None:
        self._conn.close()

    def __enter__(self) -> Study:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"Study({str(self.path)!r}, method={self.method!r}, trials={self._count()})"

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
        row = self._conn.execute("SELECT value FROM meta WHERE key = 'stop_reason'").fetchone()
        try:
            return None if row is None else json.loads(row["value"])
        except ValueError as exc:
            raise StorageError(f"{self.path}: meta field 'stop_reason' is not valid JSON ({exc})") from exc

    def _rows(self, where: str = "", args: tuple = ()) -> list[Trial]:
        sql = "SELECT * FROM trials " + where + " ORDER BY number"
        try:
            return [Trial.from_row(r, self.study_id) for r in self._conn.execute(sql, args)]
        except StorageError as exc:
            raise StorageError(f"{self.path}: {exc}; the study file was damaged (edited by hand?)") from None

    def _count(self) -> int:
        return int(self._conn.execute("SELECT COUNT(*) FROM trials").fetchone()[0])

    @property
    def trials(self) -> list[Trial]:
        """All trials, by number."""
        return self._rows()

    def trial(self, number: int) -> Trial:
        rows = self._rows("WHERE number = ?", (int(number),))
        if not rows:
            raise TrialStateError(f"{self.path}: no trial number {number} (the study has {self._count()} trials)")
        return rows[0]

    def pending(self) -> list[Trial]:
        """Trials asked but never told (state running), oldest first: re-run or abandon them."""
        return self._rows("WHERE state = ?", (TrialState.RUNNING,))

    def waiting(self) -> list[Trial]:
        """Enqueued trials not handed out yet, oldest first."""
        return self._rows("WHERE state = ?", (TrialState.WAITING,))

    def complete_trials(self) -> list[Trial]:
        """The complete trials (not the excluded ones): the data the model is built from."""
        return self._rows("WHERE state = ?", (TrialState.COMPLETE,))

    def spent_trials(self) -> list[Trial]:
        """The trials that were evaluated and told a cost: complete and excluded ones (what the budget counts)."""
        return self._rows("WHERE state IN (?, ?)", (TrialState.COMPLETE, TrialState.EXCLUDED))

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
        """``options["falls"]``: ``"constraint"`` (falls are a learned constraint, a fallen trial's cost is
        unknown) or ``"clip"`` (every told value is a cost, the thesis; also every study without the option)."""
        mode = self.options.get("falls", "clip")
        return mode if mode in FALL_MODES else "clip"

    def model_data(self, done: list[Trial] | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, FallData | None]:
        """(X, delta, y) of the cost model and the fall data, from the complete trials.

        ``clip`` mode: every complete trial with its told value, no fall data (the thesis). ``constraint``
        mode: a trial whose runs all fell (a fallen real trial, a simulation batch with k = n) has an unknown
        cost and is left out of (X, delta, y); every trial with a fall outcome (:func:`fall_outcome`) enters
        the fall data; a partly fallen simulation batch enters both (its told value is the cost of the runs
        that did not fall, see ``mfgait.experiment.costing``); the robustness probes of simulated trials
        (:func:`probe_outcome`) are the fall data's ``probe``."""
        done = self.complete_trials() if done is None else done
        d = len(self._params)
        if self.fall_mode != "constraint":
            keep, outs = done, []
        else:
            outs = [(t, fall_outcome(t)) for t in done]
            keep = [t for t, o in outs if o is None or o[0] < o[1]]
            outs = [(t, o) for t, o in outs if o is not None]
        X = np.array([t.x for t in keep], dtype=float).reshape(-1, d)
        delta = np.array([t.delta for t in keep], dtype=int)
        y = np.array([t.value for t in keep], dtype=float)
        if self.fall_mode != "constraint":
            return X, delta, y, None
        probes = [(t, o) for t in done if (o := probe_outcome(t)) is not None]
        probe = None
        if probes:
            probe = FallData(np.array([t.x for t, _ in probes], dtype=float).reshape(-1, d), np.zeros(len(probes)),
                             np.array([o[0] for _, o in probes], dtype=float),
                             np.array([o[1] for _, o in probes], dtype=float))
        falls = FallData(np.array([t.x for t, _ in outs], dtype=float).reshape(-1, d),
                         np.array([t.delta for t, _ in outs], dtype=int),
                         np.array([o[0] for _, o in outs], dtype=float), np.array([o[1] for _, o in outs], dtype=float),
                         probe)
        return X, delta, y, falls

    def fall_budget(self, done: list[Trial] | None = None) -> BudgetState | None:
        """The fall budget's state (:mod:`mfgait.bo.fall_budget`) after the complete trials ``done`` (default:
        all), or None when the study has no budget (option ``fall_budget``; the fall constraint only).

        Spent: the stored ``p_fall`` of the real trials proposed under the fall constraint, plus the falls'
        surprise; real trials left: ``max_real`` of the stop rule minus the real trials made (without
        ``max_real``: the budget's default horizon)."""
        b = self.options.get("fall_budget")
        if b is None or self.options.get("falls") != "constraint":
            return None
        done = self.complete_trials() if done is None else done
        real = [t for t in done if t.source == "real" and t.info.get("p_fall") is not None]
        n_real = sum(1 for t in done if t.source == "real")
        horizon = self.stop.max_real
        left = None if horizon is None else max(0, int(horizon) - n_real)
        return fall_budget_state(float(b), [float(t.info["p_fall"]) for t in real],
                                 [bool(t.user_attrs.get("fell")) for t in real], left, horizon)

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
        for t in reversed(self.complete_trials()):
            if t.info.get("kld_filtered") is not None:
                return float(t.info["kld_filtered"])
        return None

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
        kld = None
        for t in reversed(done):
            if t.info.get("kld_filtered") is not None:
                kld = float(t.info["kld_filtered"])
                break
        reason = self.stop.check(len(spent), n_real, cost, kld)
        if reason is not None and self.stop_reason != reason and not self.read_only:
            with storage.write_transaction(self._conn, self.path) as c:
                c.execute("UPDATE meta SET value = ? WHERE key = 'stop_reason'", (storage.dumps(reason),))
        return reason

    # ------------------------------------------------------------------ validation helpers
    def _check_point(self, params: Any, source: Any) -> tuple[dict[str, float], str]:
        if not isinstance(source, str) or source not in self.sources:
            raise StudyInputError(
                f"{self.path}: unknown source {source!r}; this study's sources are {', '.join(self.sources)}"
            )
        if not isinstance(params, Mapping):
            raise StudyInputError(f"{self.path}: params must be a mapping name -> value, got {params!r}")
        names = self.param_names
        unknown = [k for k in params if k not in names]
        if unknown:
            raise StudyInputError(f"{self.path}: unknown parameter {unknown[0]!r}; parameters are {', '.join(names)}")
        missing = [n for n in names if n not in params]
        if missing:
            raise StudyInputError(f"{self.path}: parameter {missing[0]!r} is missing")
        out: dict[str, float] = {}
        for n, lo, hi in self._params:
            v = params[n]
            if isinstance(v, bool) or not isinstance(v, numbers.Real):
                raise StudyInputError(f"{self.path}: parameter {n!r} must be a number, got {v!r}")
            fv = float(v)
            if not math.isfinite(fv) or not lo <= fv <= hi:
                raise StudyInputError(f"{self.path}: parameter {n!r} = {fv!r} is outside its bounds [{lo}, {hi}]")
            out[n] = fv
        return out, source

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

    def _insert(self, c: Any, number: int, state: str, source: str, params: dict, origin: str, info: dict) -> None:
        now = _now()
        c.execute(
            "INSERT INTO trials (number, state, source, params, origin, created, started, info) "
            "VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
            (number, state, source, storage.dumps(params), origin, now,
             now if state == TrialState.RUNNING else None, storage.dumps(info)),
        )

    def _next_number(self) -> int:
        row = self._conn.execute("SELECT MAX(number) FROM trials").fetchone()
        return 0 if row[0] is None else int(row[0]) + 1

    # ------------------------------------------------------------------ ask / enqueue
    def enqueue(self, params: Mapping[str, float], source: str | None = None) -> Trial:
        """Queue a user-chosen point (initial design, calibration); ``ask`` hands it out before proposing."""
        p, src = self._check_point(params, self._default_source(source))
        with storage.write_transaction(self._conn, self.path) as c:
            number = self._next_number()
            self._insert(c, number, TrialState.WAITING, src, p, _ORIGIN_ENQUEUED, {"origin": _ORIGIN_ENQUEUED})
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
            with storage.write_transaction(self._conn, self.path) as c:
                number = self._next_number()
                self._insert(c, number, TrialState.RUNNING, src, p, _ORIGIN_USER, {"origin": _ORIGIN_USER})
            return self.trial(number)
        if source is not None:
            raise StudyInputError(f"{self.path}: ask(source=...) needs params too (the method picks the source)")
        if not new:
            pend = self.pending()
            if pend:
                return pend[0]
        claimed = self._claim_waiting()
        if claimed is not None:
            return self.trial(claimed)
        return self._ask_proposal(fantasize_pending, only_sources)

    def _claim_waiting(self) -> int | None:
        """Move the oldest waiting trial to running in one write transaction and return its number (None if
        there is none). The select and the update run under the same write lock and the update must change
        exactly one row, so two processes never claim the same enqueued trial."""
        if not self._conn.execute("SELECT 1 FROM trials WHERE state = ? LIMIT 1", (TrialState.WAITING,)).fetchone():
            return None
        with storage.write_transaction(self._conn, self.path) as c:
            row = c.execute("SELECT number FROM trials WHERE state = ? ORDER BY number LIMIT 1",
                            (TrialState.WAITING,)).fetchone()
            if row is None:
                return None
            cur = c.execute("UPDATE trials SET state = ?, started = ? WHERE number = ? AND state = ?",
                            (TrialState.RUNNING, _now(), row[0], TrialState.WAITING))
            if cur.rowcount != 1:
                raise StorageError(f"{self.path}: trial {row[0]} was claimed by another writer")
        return int(row[0])

    def _ask_proposal(self, fantasize_pending: bool = False, only_sources: tuple[str, ...] | None = None) -> Trial:
        number = self._next_number()
        done = self.complete_trials()
        d = len(self._params)
        X, delta, y, falls = self.model_data(done)
        bounds = self.bounds
        t0 = time.perf_counter()
        pend = self.pending() if fantasize_pending and self.method != "random" else []
        opts = dict(self.options)
        if only_sources is not None:
            opts["sources"] = list(only_sources)
        budget = self.fall_budget(done) if falls is not None else None
        if budget is not None:  # the method sees the budget's state (bo.fall_budget), not the bare number
            opts["fall_budget"] = {"state": budget.to_dict()}
        extra: dict[str, Any] = {"falls": falls} if falls is not None else {}
        if pend:  # the kriging believer in the proposal's own cost GP (bo.fantasy); fall data unchanged
            extra["pending"] = (np.array([t.x for t in pend], dtype=float).reshape(-1, d),
                                np.array([t.delta for t in pend], dtype=int))
        prop = propose(self.method, bounds, dict(self.sources), self.model_for_fit(), X, delta, y,
                       np.random.default_rng([self.seed, number]), opts, **extra)
        fantasized = [{"number": t.number, **f} for t, f in zip(pend, prop.info.pop("fantasized", []), strict=True)]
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
        fitted = prop.info.get("fitted_spec")  # with a MAP fit: the proposal's hyperparameters, not a second fit
        # the proposal's own models (cost GP of the complete data, fall classifier) when they were built as
        # recommend builds them (one BLAS thread), so the record is the same as from a rebuild
        reuse = prop.models if int(opts.get("blas_threads", 1)) == 1 else None
        rec, rec_err = self._recommendation(X, delta, y, number,
                                            ModelSpec.from_dict(dict(fitted)) if fitted else None, falls, reuse,
                                            best=self.best_real(done))
        t_rec = time.perf_counter() - t0
        raw = prop.info.get("dH_selected")
        prev = None
        for t in reversed(done):
            if t.info.get("kld_filtered") is not None:
                prev = float(t.info["kld_filtered"])
                break
        kld_f = None
        if raw is not None and math.isfinite(float(raw)):
            kld_f = kld_filter_update(prev, float(raw), self.stop.v, self.stop.filter)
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
        if fantasized or only_sources is not None:
            info["fantasized"] = fantasized
            info["only_sources"] = None if only_sources is None else list(only_sources)
        params = {n: float(v) for n, v in zip(self.param_names, x, strict=True)}
        with storage.write_transaction(self._conn, self.path) as c:
            if self._next_number() != number:
                raise StorageError(f"{self.path}: another process wrote to the study during ask(); one writer only")
            self._insert(c, number, TrialState.RUNNING, prop.source, params, _ORIGIN_PROPOSED, info)
        return self.trial(number)

    def _recommendation(self, X: np.ndarray, delta: np.ndarray, y: np.ndarray, number: int,
                        gp_spec: ModelSpec | None = None, falls: FallData | None = None,
                        models: Any = None, best: Trial | None = None) -> tuple[dict | None, str | None]:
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
                        falls=falls, options=dict(self.options), gp_spec=gp_spec, models=models)
        return {**dict(rec), **observed}, None

    def model_for_fit(self) -> ModelSpec:
        """The study's model, warm-started (``fit_start``) from the newest proposal's fitted hyperparameters
        when it is fitted (:mod:`mfgait.bo.hyperfit`); the stored model itself otherwise."""
        if not self.model.fit:
            return self.model
        row = self._conn.execute("SELECT info FROM trials WHERE info LIKE '%\"fitted_spec\"%' "
                                 "ORDER BY number DESC LIMIT 1").fetchone()
        last = json.loads(row["info"]).get("fitted_spec") if row is not None else None
        return replace(self.model, fit_start=dict(last)) if isinstance(last, dict) else self.model

    def model_at(self, number: int):
        """The cost and fall models the proposal of trial ``number`` used (:func:`mfgait.study.model_view.at_trial`)."""
        from mfgait.study.model_view import at_trial

        return at_trial(self, number)

    def model_after(self, n_complete: int | None = None):
        """The models after the first ``n_complete`` complete trials, all if None
        (:func:`mfgait.study.model_view.after`)."""
        from mfgait.study.model_view import after

        return after(self, n_complete)

    def fitted_model(self) -> ModelSpec:
        """The hyperparameters of the newest proposal (its ``fitted_spec``), or the study's fixed model."""
        spec = self.model_for_fit()
        return ModelSpec.from_dict(spec.fit_start) if spec.fit_start else spec

    def recommend(self) -> dict | None:
        """The recommendation from all complete trials now (what the next ``ask`` would store)."""
        X, delta, y, falls = self.model_data()
        spec = self.model_for_fit()
        gp_spec = ModelSpec.from_dict(dict(spec.fit_start)) if spec.fit_start else None
        rec, _ = self._recommendation(X, delta, y, self._next_number(), gp_spec, falls, best=self.best_real())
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
        with storage.write_transaction(self._conn, self.path) as c:
            cur = c.execute(
                "UPDATE trials SET state = ?, value = ?, reason = ?, finished = ?, "
                "started = COALESCE(started, ?), user_attrs = COALESCE(?, user_attrs), raw = COALESCE(?, raw) "
                "WHERE number = ? AND state IN (?, ?)",
                (state, value, reason, _now(), _now(), attrs_text, raw_text, t.number, *TrialState.OPEN),
            )
            if cur.rowcount != 1:
                raise TrialStateError(f"{self.path}: trial {t.number} was finished by another writer")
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
        with storage.write_transaction(self._conn, self.path) as c:
            cur = c.execute("UPDATE trials SET state = ?, reason = ?, user_attrs = ? WHERE number = ? AND state = ?",
                            (TrialState.EXCLUDED, why, attrs, t.number, TrialState.COMPLETE))
            if cur.rowcount != 1:
                raise TrialStateError(f"{self.path}: trial {t.number} was changed by another writer")
        return self.trial(t.number)

    def add_trial(self, params: Mapping[str, float], source: str | None, cost: float, *,
                  user_attrs: dict | None = None) -> Trial:
        """Add an already evaluated point as a complete trial in one transaction (import of old data)."""
        p, src = self._check_point(params, self._default_source(source))
        if isinstance(cost, bool) or not isinstance(cost, numbers.Real) or not math.isfinite(float(cost)):
            raise StudyInputError(f"{self.path}: the cost must be a finite real number, got {cost!r}")
        attrs = _check_json(_jsonable(dict(user_attrs or {})), "user_attrs", self.path)
        with storage.write_transaction(self._conn, self.path) as c:
            number = self._next_number()
            self._insert(c, number, TrialState.RUNNING, src, p, _ORIGIN_USER, {"origin": _ORIGIN_USER})
            c.execute("UPDATE trials SET state = ?, value = ?, finished = ?, user_attrs = ? WHERE number = ?",
                      (TrialState.COMPLETE, float(cost), _now(), attrs, number))
        return self.trial(number)

    # ------------------------------------------------------------------ operator channel and notes
    def _update_user_attrs(self, trial_or_number: Trial | int, update: Any, open_only: bool) -> Trial:
        """Read-modify-write of a trial's user_attrs inside one write transaction (no lost update between
        processes). ``update(row, attrs)`` returns the new attrs or raises ChannelError / StudyInputError."""
        t = self._resolve(trial_or_number)
        with storage.write_transaction(self._conn, self.path) as c:
            row = c.execute("SELECT state, source, user_attrs FROM trials WHERE number = ?", (t.number,)).fetchone()
            if open_only and row["state"] != TrialState.RUNNING:
                raise StudyInputError(f"{self.path}: trial {t.number} is {row['state']}, not pending; "
                                      "there is nothing to answer")
            try:
                attrs = update(row, json.loads(row["user_attrs"]))
            except channel.ChannelError as exc:
                raise StudyInputError(f"{self.path}: trial {t.number}: {exc}") from None
            text = _check_json(_jsonable(attrs), "user_attrs", self.path)
            c.execute("UPDATE trials SET user_attrs = ? WHERE number = ?", (text, t.number))
        return self.trial(t.number)

    def operator_publish(self, trial_or_number: Trial | int, phase: str, request: dict | None = None,
                         note: str | None = None) -> Trial:
        """The operator backend's side of the channel (:mod:`mfgait.study.channel`): its phase for a
        pending real trial and what the operator is shown."""
        def update(row: Any, attrs: dict) -> dict:
            if row["source"] != "real":
                raise channel.ChannelError("only a real trial has an operator")
            attrs[channel.KEY] = channel.publish(attrs.get(channel.KEY), phase, request, note, _now())
            return attrs

        return self._update_user_attrs(trial_or_number, update, open_only=True)

    def operator_answer(self, trial_or_number: Trial | int, answer: Mapping[str, Any], by: str = "dashboard"
                        ) -> dict:
        """Post an operator's answer for a pending real trial (validated against the backend's phase and the
        study's bounds; refused with StudyInputError otherwise). Returns the stored answer."""
        stored: dict = {}

        def update(row: Any, attrs: dict) -> dict:
            state = attrs.get(channel.KEY)
            ans = channel.check_answer(state, answer, self.validate_params)
            ans.update({"by": str(by), "at": _now()})
            state["answers"] = [*state.get("answers", []), ans]
            stored.update(ans)
            return attrs

        self._update_user_attrs(trial_or_number, update, open_only=True)
        return stored

    def operator_answers(self, trial_or_number: Trial | int) -> list[dict]:
        """The answers posted since the backend last published ``proposed`` (what it has to consume)."""
        return channel.new_answers(self._resolve(trial_or_number).user_attrs.get(channel.KEY))

    def annotate(self, trial_or_number: Trial | int, text: str, by: str = "user") -> Trial:
        """Append a note to any trial's ``user_attrs["notes"]`` (its state, cost and parameters never change)."""
        def update(row: Any, attrs: dict) -> dict:
            note = channel.check_note(text)
            attrs["notes"] = [*attrs.get("notes", []), {"text": note, "by": str(by), "at": _now()}]
            return attrs

        return self._update_user_attrs(trial_or_number, update, open_only=False)
