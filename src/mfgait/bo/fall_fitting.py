"""The fall classifier conditioned on data, with its optional type-II MAP fits: :func:`fit_fall_model`.

It sits above the classifier (:mod:`mfgait.bo.fall_model`) and the two fits that need it
(:mod:`mfgait.bo.fall_fit`: the lengthscales; :mod:`mfgait.bo.fall_error_fit`: the error latent), so that
each of those imports downward only.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from mfgait.bo.fall_error_fit import fit_error_latent
from mfgait.bo.fall_fit import fit_lengthscales
from mfgait.bo.fall_model import FallData, FallGP, FallSpec

__all__ = ["fit_fall_model"]


def fit_fall_model(data: FallData, lengthscales: np.ndarray, spec: FallSpec | None = None,
                   widths: np.ndarray | None = None) -> FallGP:
    """A :class:`FallGP` with ``spec`` (default :class:`FallSpec`) conditioned on ``data``.

    With ``spec.fit`` (and no fixed ``spec.lengthscales``) its lengthscales are the type-II MAP fit of
    :func:`mfgait.bo.fall_fit.fit_lengthscales` centred on ``lengthscales`` (``widths``: the box widths, the
    cap of the fit's bounds); the result's ``fall_fit`` is that fit (None without it). With ``spec.fit_err``
    the error latent's amplitude and lengthscales are then fitted on top of these lengthscales
    (:func:`mfgait.bo.fall_error_fit.fit_error_latent`); the result's ``error_fit`` is that fit (None
    without it) and its ``spec`` carries the fitted ``std_err`` and ``lengthscales_err``."""
    spec = spec or FallSpec()
    ls = np.asarray(lengthscales, dtype=float)
    fit = None
    if spec.fit and spec.lengthscales is None:
        fit = fit_lengthscales(data, spec, ls, widths)
        ls = fit.lengthscales
    err = None
    if spec.fit_err:
        err = fit_error_latent(data, spec, ls, widths)
        spec = replace(spec, std_err=err.std_err, lengthscales_err=err.lengthscales_err.tolist(), fit_err=False)
    gp = FallGP(spec, ls).fit(data)
    gp.fall_fit = fit
    gp.error_fit = err
    return gp
