"""The fall classifier conditioned on data, with its optional type-II MAP fits: :func:`fit_fall_model`.

It sits above the classifier (:mod:`mfgait.bo.fall_model`) and the two fits that need it
(:mod:`mfgait.bo.fall_fit`: the lengthscales; :mod:`mfgait.bo.fall_error_fit`: the error latent), so that
each of those imports downward only.

When the error latent is refitted. Only the real outcomes inform the error latent's amplitude and
lengthscales (:mod:`mfgait.bo.fall_error_fit`), so the fit is redone only when a real outcome arrives, and
then on the same cadence as the cost model's hyperparameters (:func:`mfgait.bo.hyperfit.needs_refit`): at
every real outcome while there are at most ``REFIT_ALWAYS_UNTIL`` fall outcomes, beyond that when they grew
by ``REFIT_GROWTH`` since the last fit, and at every real fall whatever the size. A real fall is the
surprise the fit exists for (the robot falls where the simulation walks): it must raise the risk around it
at once. A fall-free real outcome left out of a fit can only make the classifier trust the simulation more
than a refit would where the robot walked, and the classifier is still conditioned on it. The fit uses the
fall outcomes up to the real one that triggered it (:func:`error_fit_rows`; the rows are in trial order, as
:func:`mfgait.study.history.model_data` gives them); later simulation outcomes move it only through the sim
latent at the real points, and they enter the next fit. So the fit stays a function of the data (the study's
views, which rebuild the classifier from the stored history, reproduce it), and between two refits it is the
same fit, which :func:`fit_fall_model` keeps for the next proposals of the process (:data:`ERROR_FIT_CACHE`
fits, keyed by their inputs) instead of computing it again: at n = 1000 in 4-D one fit took about 4.5 s of a
6 s proposal before its evaluation was made cheaper, 1.3 s after (benchmarks/RESULTS.md, "Speed after the new
defaults"). The classifier on all the data then starts Newton at the fit's last mode (extended by the
predictive mean at the newer points), a start within the fit's tolerance of the cold one's mode.
"""

from __future__ import annotations

import hashlib
import json
import threading
from collections import OrderedDict
from dataclasses import replace

import numpy as np

from mfgait.bo.fall_error_fit import ErrorFit, fit_error_latent
from mfgait.bo.fall_fit import fit_lengthscales
from mfgait.bo.fall_model import FallData, FallGP, FallSpec
from mfgait.bo.hyperfit import REFIT_ALWAYS_UNTIL, REFIT_GROWTH

__all__ = ["ERROR_FIT_CACHE", "error_fit_data", "error_fit_rows", "fit_fall_model"]

ERROR_FIT_CACHE = 8  # error-latent fits kept per process (a study needs one; a few for views and benchmarks)
_error_fits: OrderedDict[bytes, ErrorFit] = OrderedDict()
_error_fits_lock = threading.Lock()  # a dashboard's threads may fit beside each other


def error_fit_rows(data: FallData) -> int:
    """How many leading rows of ``data`` the error latent is fitted on (module docstring): up to the newest
    real outcome that triggered a refit (the first real one; a real fall; any real one while the rows are at
    most ``REFIT_ALWAYS_UNTIL``; one after which they are at least ``1 + REFIT_GROWTH`` times those of the
    previous refit). All rows when there is no real outcome (the fit then evaluates nothing)."""
    last = None
    for i in np.flatnonzero(data.delta == 1):
        m = int(i) + 1
        if last is None or data.k[i] > 0 or m <= REFIT_ALWAYS_UNTIL or m >= (1.0 + REFIT_GROWTH) * last:
            last = m
    return len(data) if last is None else last


def error_fit_data(data: FallData) -> FallData:
    """The fall outcomes the error latent is fitted on: the first :func:`error_fit_rows` rows."""
    m = error_fit_rows(data)
    if m == len(data):
        return data
    return FallData(data.X[:m], data.delta[:m], data.k[:m], data.n[:m])


def _key(data: FallData, spec: FallSpec, lengthscales: np.ndarray, widths: np.ndarray | None) -> bytes:
    h = hashlib.blake2b(digest_size=20)
    parts = (data.X, data.delta, data.k, data.n, lengthscales, np.zeros(0) if widths is None else widths)
    for a in parts:
        a = np.ascontiguousarray(np.asarray(a, dtype=float))
        h.update(repr(a.shape).encode())
        h.update(a.tobytes())
    h.update(json.dumps(spec.to_dict(), sort_keys=True).encode())
    return h.digest()


def _copy(fit: ErrorFit) -> ErrorFit:
    return replace(fit, lengthscales_err=fit.lengthscales_err.copy(),
                   centre_lengthscales=fit.centre_lengthscales.copy(),
                   mode=None if fit.mode is None else fit.mode.copy())


def _error_fit(data: FallData, spec: FallSpec, lengthscales: np.ndarray, widths: np.ndarray | None) -> ErrorFit:
    """:func:`fit_error_latent` on :func:`error_fit_data`, computed once per distinct input (module docstring)."""
    fit_data = error_fit_data(data)
    key = _key(fit_data, spec, lengthscales, widths)
    with _error_fits_lock:
        hit = _error_fits.get(key)
        if hit is not None:
            _error_fits.move_to_end(key)
    if hit is None:
        hit = fit_error_latent(fit_data, spec, lengthscales, widths)  # outside the lock: seconds at n = 1000
        with _error_fits_lock:
            _error_fits[key] = hit
            while len(_error_fits) > ERROR_FIT_CACHE:
                _error_fits.popitem(last=False)
    return _copy(hit)


def fit_fall_model(data: FallData, lengthscales: np.ndarray, spec: FallSpec | None = None,
                   widths: np.ndarray | None = None) -> FallGP:
    """A :class:`FallGP` with ``spec`` (default :class:`FallSpec`) conditioned on ``data``.

    With ``spec.fit`` (and no fixed ``spec.lengthscales``) its lengthscales are the type-II MAP fit of
    :func:`mfgait.bo.fall_fit.fit_lengthscales` centred on ``lengthscales`` (``widths``: the box widths, the
    cap of the fit's bounds); the result's ``fall_fit`` is that fit (None without it). With ``spec.fit_err``
    the error latent's amplitude and lengthscales are then fitted on top of these lengthscales
    (:func:`mfgait.bo.fall_error_fit.fit_error_latent`) on the outcomes up to the newest real one (module
    docstring); the result's ``error_fit`` is that fit (None without it; its ``n_fitted``: the outcomes it
    was fitted on) and its ``spec`` carries the fitted ``std_err`` and ``lengthscales_err``."""
    spec = spec or FallSpec()
    ls = np.asarray(lengthscales, dtype=float)
    fit = None
    if spec.fit and spec.lengthscales is None:
        fit = fit_lengthscales(data, spec, ls, widths)
        ls = fit.lengthscales
    err = None
    if spec.fit_err:
        err = _error_fit(data, spec, ls, widths)
        spec = replace(spec, std_err=err.std_err, lengthscales_err=err.lengthscales_err.tolist(), fit_err=False)
    a0 = None
    if err is not None and err.mode is not None and err.n_fitted is not None:
        a0 = np.r_[err.mode, np.zeros(len(data) - err.n_fitted)]  # f = m + K a0: the predictive mean there
    gp = FallGP(spec, ls).fit(data, a0=a0)
    gp.fall_fit = fit
    gp.error_fit = err
    return gp
