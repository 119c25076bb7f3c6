"""Speed benchmark: wall-clock seconds per ``Study.ask()`` against the number of observations.

For d in (2, 4) and n in (50, 150, 300, 600): a study (method ``mfes`` by default, sources sim 1 and
real 3) is filled with n complete trials at uniform random points, alternating sim and real, with the
values of a smooth two-source function; then ``ask(new=True)`` is timed ``repeats`` times (each ask is a
full proposal: model build, representer points, p_min, acquisition optimization over both sources,
and the stored recommendation) and the median is reported, with the median of the proposal and
recommendation parts stored by the study in each trial's info. This table uses a fixed model
(``fit=False``), so it times the acquisition machinery alone.

With the MAP fit (the default model, :mod:`mfgait.bo.hyperfit`), :func:`time_ask_fit` runs as a study does:
after n complete trials, one untimed ask (its fit is cold), then ``repeats`` times ask + tell (each ask
warm-started from the previous proposal's fit, one more observation each time). It reports the median
ask, the median seconds of the hyperparameter fit alone (timed separately, just before each ask, on the same
history and warm start) and its share of the proposal, ``info["timing"]["fit"]`` (fit plus GP conditioning), and, since
above ``REFIT_ALWAYS_UNTIL`` observations the cadence reuses the fit between refits, the seconds of one
warm refit as the cadence does it (fitted on n / (1 + REFIT_GROWTH) points, refitted on n).

Three setups of the fitted rows (``setup``): ``"plain"`` (no fall data), ``"falls"`` (fall data and
``bo``'s option defaults for the fall constraint: the fall classifier with fixed hyperparameters) and
``"learn"`` (what ``mfgait learn`` runs by default with falls as a constraint: also :data:`LEARN_OPTIONS`,
the fall budget with its teaching rule for real queries and the fitted error latent of the fall classifier).
"""

from __future__ import annotations

import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from mfgait.bo import ModelSpec
from mfgait.study import Study, info_keys


def smooth_function(X: np.ndarray, source: str) -> np.ndarray:
    """A smooth test function on [0, 1]^d; the sim source adds a smooth bias."""
    X = np.atleast_2d(X)
    real = np.sum(np.sin(3.0 * X) * np.cos(2.0 * X[:, ::-1]), axis=1) + np.sum((X - 0.4) ** 2, axis=1)
    if source == "sim":
        return real + 0.3 * np.sin(4.0 * X[:, 0]) + 0.1
    return real


def time_ask(d: int, n: int, method: str = "mfes", repeats: int = 3, options: dict | None = None,
             seed: int = 0, workdir: Path | None = None) -> dict:
    """Median seconds per ask() with ``n`` observations in ``d`` dimensions."""
    with tempfile.TemporaryDirectory(prefix="mfgait-speed-", dir=workdir) as tmp:
        spec = ModelSpec(kernel="rq", lengthscales=[0.25] * d, alpha=0.25, std_sim=1.0, std_err=0.5,
                         noise_sim=0.01, noise_real=0.05, fit=False)
        study = Study.create(Path(tmp) / "speed.db", {f"x{j}": (0.0, 1.0) for j in range(d)},
                             {"sim": 1.0, "real": 3.0}, method=method, model=spec, seed=seed,
                             options=options or {})
        rng = np.random.default_rng([seed, d, n])
        X = rng.random((n, d))
        for i in range(n):
            src = "real" if i % 2 else "sim"
            study.add_trial({f"x{j}": float(X[i, j]) for j in range(d)}, src,
                            float(smooth_function(X[i], src)[0]))
        total, prop, rec = [], [], []
        for _ in range(repeats):
            t0 = time.perf_counter()
            trial = study.ask(new=True)
            total.append(time.perf_counter() - t0)
            prop.append(trial.info.get(info_keys.SECONDS_PROPOSE))
            rec.append(trial.info.get(info_keys.SECONDS_RECOMMEND))
        study.close()
    return {
        "d": d, "n": n, "method": method, "repeats": repeats,
        "median_ask_seconds": float(np.median(total)),
        "ask_seconds": total,
        "median_propose_seconds": float(np.median([p for p in prop if p is not None])) if any(prop) else None,
        "median_recommend_seconds": float(np.median([r for r in rec if r is not None])) if any(rec) else None,
    }


#: the options ``mfgait learn`` adds to a study with falls as a constraint by default
#: (``mfgait.experiment.study_setup.study_options`` with the default ``[safety]``: ``fall_budget = 0.5``,
#: ``fit_fall_error = true``); tests/test_bench_runner.py checks them against it (bench may not import
#: the experiment layer)
LEARN_OPTIONS: dict[str, Any] = {"fall_model": {"fit_err": True}, "fall_budget": 0.5, "real_teach": True}
SETUPS = ("plain", "falls", "learn")


def _fall_outcome(x: np.ndarray, source: str) -> tuple[float, dict]:
    """The speed study with falls (``time_ask_fit(falls=True)``): a positive cost exp(f) and a fall region
    x0 > 0.8 (real: a fall; sim: all 3 runs fall), as learn stores them (``fell`` / ``falls`` of ``n_runs``)."""
    value = float(np.exp(smooth_function(x, source)[0]))
    fell = bool(x[0] > 0.8)
    return value, ({"fell": fell} if source == "real" else {"falls": 3 if fell else 0, "n_runs": 3})


def fitted_study(path: Path, d: int, n: int, method: str, options: dict, seed: int = 0,
                 falls: bool = False) -> tuple[Study, Callable[[Any], None]]:
    """The study of :func:`time_ask_fit` at ``path``: the default fitted model, ``n`` trials at seeded uniform
    points in [0, 1]^d (odd ones real), with fall outcomes if ``falls``, and one ask already told (the cold
    fit; from there on every fit is warm-started). Returns the study and ``tell(trial)``, which tells a
    trial its outcome."""
    names = [f"x{j}" for j in range(d)]
    study = Study.create(path, {x: (0.0, 1.0) for x in names}, {"sim": 1.0, "real": 3.0},
                         method=method, model=ModelSpec(), seed=seed, options=options)
    X = np.random.default_rng([seed, d, n]).random((n, d))

    def outcome(x: np.ndarray, src: str) -> tuple[float, dict]:
        return _fall_outcome(x, src) if falls else (float(smooth_function(x, src)[0]), {})

    for i in range(n):
        src = "real" if i % 2 else "sim"
        v, attrs = outcome(X[i], src)
        study.add_trial(dict(zip(names, X[i].tolist(), strict=True)), src, v, user_attrs=attrs)

    def tell(trial: Any) -> None:
        v, attrs = outcome(np.asarray(trial.x), trial.source)
        study.tell(trial, v, user_attrs=attrs)

    tell(study.ask())
    return study, tell


def setup_options(setup: str, options: dict | None = None) -> dict:
    """The study options of the fitted row ``setup`` (module docstring) on top of ``options``."""
    if setup not in SETUPS:
        raise ValueError(f"unknown speed setup {setup!r}; choose one of {', '.join(SETUPS)}")
    opts = dict(options or {})
    if setup != "plain":
        opts.update(falls="constraint", transform="log")
    if setup == "learn":
        opts.update(LEARN_OPTIONS)
    return opts


def time_ask_fit(d: int, n: int, method: str = "mfes", repeats: int = 5, options: dict | None = None,
                 seed: int = 0, workdir: Path | None = None, falls: bool = False, setup: str | None = None) -> dict:
    """Median seconds per ask() with the default fitted model (module docstring), n observations, d dims.

    ``setup`` (default ``"falls"`` if ``falls`` else ``"plain"``): with ``"falls"`` the study has fall data and
    falls as a constraint with the log-cost GP, so every ask also fits the fall classifier (about a fifth of
    the trials being falls); ``"learn"`` adds :data:`LEARN_OPTIONS` (``mfgait learn``'s defaults)."""
    from dataclasses import replace

    from mfgait.bo import cost_transform, hyperfit

    setup = setup or ("falls" if falls else "plain")
    opts = setup_options(setup, options)
    falls = setup != "plain"
    with tempfile.TemporaryDirectory(prefix="mfgait-speed-", dir=workdir) as tmp:
        study, tell = fitted_study(Path(tmp) / "speed-fit.db", d, n, method, opts, seed, falls)
        total, prop, fit, share, hyper = [], [], [], [], []
        bounds = np.array([[0.0, 1.0]] * d)
        transform = study.model_options.transform
        for _ in range(repeats):
            Xh, dh, yh, _ = study.model_data()  # the hyperparameter fit alone, as the ask below will do it
            spec = cost_transform.spec_in_gp_units(transform, study.model_for_fit(), dh, yh)
            zh = cost_transform.forward(transform, yh)
            with _one_blas_thread():
                t0 = time.perf_counter()
                hyperfit.fitted(spec, bounds, Xh, dh, zh)
                hyper.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            trial = study.ask()
            total.append(time.perf_counter() - t0)
            p = float(trial.info[info_keys.SECONDS_PROPOSE])
            f = float(trial.info[info_keys.TIMING]["fit"])
            prop.append(p)
            fit.append(f)
            share.append(f / p if p > 0 else float("nan"))
            tell(trial)
        Xh, dh, yh, _ = study.model_data()
        zh = cost_transform.forward(transform, yh)
        study.close()
    m = int(np.floor(Xh.shape[0] / (1.0 + hyperfit.REFIT_GROWTH)))
    with _one_blas_thread():
        old = hyperfit.fit_map(ModelSpec(), bounds, Xh[:m], dh[:m], zh[:m])
        t0 = time.perf_counter()
        hyperfit.fit_map(replace(ModelSpec(), fit_start=old.to_dict()), bounds, Xh, dh, zh)
        refit = time.perf_counter() - t0
    return {
        "d": d, "n": n, "method": method, "repeats": repeats, "model": "fit", "falls": bool(falls), "setup": setup,
        "median_ask_seconds": float(np.median(total)), "ask_seconds": total,
        "median_propose_seconds": float(np.median(prop)),
        "median_fit_seconds": float(np.median(fit)), "fit_seconds": fit, "median_fit_share": float(np.median(share)),
        "median_hyperfit_seconds": float(np.median(hyper)), "hyperfit_seconds": hyper,
        "median_hyperfit_share": float(np.median(np.array(hyper) / np.array(prop))),
        "warm_refit_seconds": refit, "refit_every_proposal": bool(n + repeats <= hyperfit.REFIT_ALWAYS_UNTIL),
    }


def _one_blas_thread():
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - optional
        import contextlib

        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api="blas")


def run_speed_fit(settings: Sequence[tuple[int, int]] = ((4, 150), (4, 1000)), method: str = "mfes",
                  repeats: int = 5, options: dict | None = None, progress: TextIO | None = sys.stderr,
                  setups: Sequence[str] = SETUPS) -> list[dict]:
    """:func:`time_ask_fit` for each (d, n) and setup (module docstring): no fall data, fall data with
    ``bo``'s defaults, and ``mfgait learn``'s defaults (the fall budget and the fitted error latent)."""
    rows = []
    for setup in setups:
        for d, n in settings:
            row = time_ask_fit(d, n, method, repeats, options, setup=setup)
            rows.append(row)
            if progress is not None:
                print(f"  speed {method} with fit, setup {setup}, d={d} n={n}: "
                      f"{row['median_ask_seconds']:.3f} s per ask, fit {row['median_fit_seconds']:.3f} s",
                      file=progress, flush=True)
    return rows


def format_speed_fit(rows: list[dict]) -> str:
    lines = ["  with the MAP fit (default model), warm-started asks (hyperfit: the hyperparameter fit alone;"
             " fit+GP: propose's timing['fit'], with the GP's conditioning;"
             " setup plain: no fall data; falls: fall data, so every ask also fits the fall classifier;"
             " learn: mfgait learn's defaults, also the fall budget and the fitted fall error latent):",
             "  d     n   setup   median ask [s]   propose [s]   hyperfit [s]   share   fit+GP [s]   refit every ask"
             "   one warm refit [s]",
             "  -   ---   -----   --------------   -----------   ------------   -----   ----------   ---------------"
             "   ------------------"]
    for r in rows:
        every = "yes" if r["refit_every_proposal"] else "no (cadence)"
        fl = r.get("setup") or ("falls" if r.get("falls") else "plain")
        lines.append(f"  {r['d']}  {r['n']:4d}   {fl:>5}   {r['median_ask_seconds']:14.3f}"
                     f"   {r['median_propose_seconds']:11.3f}"
                     f"   {r['median_hyperfit_seconds']:12.3f}   {100 * r['median_hyperfit_share']:4.1f}%"
                     f"   {r['median_fit_seconds']:10.3f}   {every:>15}   {r['warm_refit_seconds']:18.3f}")
    return "\n".join(lines)


def run_speed(dims: Sequence[int] = (2, 4), ns: Sequence[int] = (50, 150, 300, 600), method: str = "mfes",
              repeats: int = 3, options: dict | None = None, progress: TextIO | None = sys.stderr,
              settings: Sequence[tuple[int, int]] | None = None) -> dict:
    """:func:`time_ask` (fixed model) for every (d, n) of ``dims`` x ``ns``, or for ``settings`` if given."""
    rows = []
    for d, n in (settings if settings is not None else [(d, n) for d in dims for n in ns]):
        row = time_ask(d, n, method, repeats, options)
        rows.append(row)
        if progress is not None:
            print(f"  speed {method} d={d} n={n}: {row['median_ask_seconds']:.3f} s per ask", file=progress,
                  flush=True)
    return {"method": method, "options": options or {}, "repeats": repeats, "results": rows}


def format_speed(result: dict) -> str:
    lines = ["  d     n   median ask [s]   propose [s]   recommend [s]",
             "  -   ---   --------------   -----------   -------------"]
    for r in result["results"]:
        if "error" in r:
            lines.append(f"  {r['d']}  {r['n']:4d}   {r['error']}")
            continue
        p = r.get("median_propose_seconds")
        q = r.get("median_recommend_seconds")
        lines.append(f"  {r['d']}  {r['n']:4d}   {r['median_ask_seconds']:14.3f}   "
                     f"{'-' if p is None else f'{p:11.3f}'}   {'-' if q is None else f'{q:13.3f}'}")
    return "\n".join(lines)
