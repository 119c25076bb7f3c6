"""The fall classifier conditioned on data, with its optional type-II MAP fits: :func:`fit_fall_model`.

It sits above the classifier (:mod:`mfgait.bo.fall_model`) and the two fits that need it
(:mod:`mfgait.bo.fall_fit`: the lengthscales; :mod:`mfgait.bo.fall_error_fit`: the error latent), so that
each of those imports downward only.

When the error latent is refitted. Only the real outcomes inform the error latent's amplitude and
lengthscales (:mod:`mfgait.bo.fall_error_fit`), so they are fitted on the fall outcomes up to the newest real
one (:func:`error_fit_data`; the rows are in trial order, as :func:`mfgait.study.history.model_data` gives
them) and refitted when a real outcome arrives, as the cost model's hyperparameters are refitted on a
cadence (:mod:`mfgait.bo.hyperfit`). Simulation outcomes after the newest real one move that fit only through
the sim latent at the real points; they enter the next fit, and the classifier itself is always conditioned
on all the data. The fit stays a function of the data (the study's views, which rebuild the classifier from
the stored history, reproduce it), and between two real outcomes it is the same fit, which
:func:`fit_fall_model` keeps for the next proposals of the process (:data:`ERROR_FIT_CACHE` fits, keyed by
their inputs) instead of computing it again: at n = 1000 in 4-D one fit took about 4.5 s of a 6 s proposal
(benchmarks/RESULTS.md, "Speed after the new defaults").
"""

from __future__ import annotations

import hashlib
import json
from collections import OrderedDict
from dataclasses import replace

import numpy as np

from mfgait.bo.fall_error_fit import ErrorFit, fit_error_latent
from mfgait.bo.fall_fit import fit_lengthscales
from mfgait.bo.fall_model import FallData, FallGP, FallSpec

__all__ = ["ERROR_FIT_CACHE", "error_fit_data", "fit_fall_model"]

ERROR_FIT_CACHE = 8  # error-latent fits kept per process (a study needs one; a few for views and benchmarks)
_error_fits: OrderedDict[bytes, ErrorFit] = OrderedDict()


def error_fit_data(data: FallData) -> FallData:
    """The fall outcomes the error latent is fitted on: the rows up to and including the newest real one
    (all of them when the last row is real or there is no real row; module docstring)."""
    real = np.flatnonzero(data.delta == 1)
    m = int(real[-1]) + 1 if real.size else len(data)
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
                   centre_lengthscales=fit.centre_lengthscales.copy())


def _error_fit(data: FallData, spec: FallSpec, lengthscales: np.ndarray, widths: np.ndarray | None) -> ErrorFit:
    """:func:`fit_error_latent` on :func:`error_fit_data`, computed once per distinct input (module docstring)."""
    fit_data = error_fit_data(data)
    key = _key(fit_data, spec, lengthscales, widths)
    hit = _error_fits.get(key)
    if hit is None:
        hit = fit_error_latent(fit_data, spec, lengthscales, widths)
        _error_fits[key] = hit
        while len(_error_fits) > ERROR_FIT_CACHE:
            _error_fits.popitem(last=False)
    else:
        _error_fits.move_to_end(key)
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
    gp = FallGP(spec, ls).fit(data)
    gp.fall_fit = fit
    gp.error_fit = err
    return gp
