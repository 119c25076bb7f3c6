"""The stability cost of a trial log (thesis Sec. 5.1): the integral of the proportional Fused Feedback.

One code path for simulated and real logs:

1. resample the log to the controller grid (``FeedbackConfig.dt``, 100 Hz) by linear interpolation of the
   measured and expected angles (a log already on that grid is used as is);
2. deviation ``d = measured - expected`` (the thesis's (5.2)/(5.3) use the opposite sign, which does not
   change ``|e_P|``);
3. ``e_P = gainAll * SD(Mean_N(d), r)`` with the SAME filters and constants as the controller
   (:func:`mfgait.gait.filters.mean_filter`, :func:`mfgait.gait.filters.smooth_deadband_array`,
   :class:`mfgait.gait.feedback.FeedbackConfig`), so a 100 Hz log gives exactly the controller's ``e_P``;
4. ``int |e_P| dt`` realised as ``dt * sum_k |e_P,k|`` over the grid samples inside the window
   (the filters run over the whole log, so the window start is warmed up);
5. ``J = int |e_P,alpha| dt + nu(theta)`` (5.7) or the lateral twin (5.8).

Planes: ``"sagittal"`` (fused pitch, alpha, gains ``*Y.*``) and ``"lateral"`` (fused roll, beta, ``*X.*``);
the aliases ``pitch/Y/alpha`` and ``roll/X/beta`` are accepted.
"""

from __future__ import annotations

import numpy as np

from mfgait.cost.penalty import penalty as _penalty
from mfgait.errors import ConfigError, LogFormatError
from mfgait.gait.feedback import FeedbackConfig
from mfgait.gait.filters import mean_filter, smooth_deadband_array
from mfgait.gait.trial_log import TrialLog

__all__ = [
    "PLANES",
    "plane_angle",
    "resample_to_grid",
    "proportional_feedback",
    "integral_abs",
    "feedback_integral",
    "log_feedback",
    "log_integral",
    "trial_cost",
]

PLANES = ("sagittal", "lateral")
_ALIASES = {
    "sagittal": "pitch", "pitch": "pitch", "Y": "pitch", "alpha": "pitch",
    "lateral": "roll", "roll": "roll", "X": "roll", "beta": "roll",
}  # fmt: skip


def plane_angle(plane: str) -> str:
    """``'sagittal'`` -> ``'pitch'``, ``'lateral'`` -> ``'roll'`` (aliases accepted); else ConfigError."""
    try:
        return _ALIASES[plane]
    except (KeyError, TypeError):
        raise ConfigError(f"unknown plane {plane!r}; known: sagittal (pitch), lateral (roll)") from None


def resample_to_grid(t: np.ndarray, *values: np.ndarray, dt: float = 0.01) -> tuple[np.ndarray, ...]:
    """Sample ``values`` (each 1-D, same length as ``t``) on the grid ``t0 + k dt`` covering ``[t0, t_end]``.

    Linear interpolation, no anti-alias filter: the 100 Hz controller also just samples its sensor. A log
    whose steps already equal ``dt`` (within 1e-6 relative) is returned unchanged. Returns
    ``(t_grid, *resampled)``.
    """
    t = np.asarray(t, dtype=float)
    vals = [np.asarray(v, dtype=float) for v in values]
    if t.ndim != 1 or any(v.shape != t.shape for v in vals):
        raise ValueError("resample_to_grid: t and values must be 1-D arrays of equal length")
    if t.size == 0:
        raise ValueError("resample_to_grid: no samples")
    if t.size == 1:
        return (t.copy(), *(v.copy() for v in vals))
    steps = np.diff(t)
    if np.any(steps <= 0):
        raise ValueError("resample_to_grid: t must be strictly increasing")
    if np.allclose(steps, dt, rtol=1e-6, atol=0.0):
        return (t.copy(), *(v.copy() for v in vals))
    k = int(np.floor((t[-1] - t[0]) / dt + 1e-9)) + 1
    grid = t[0] + dt * np.arange(k)
    return (grid, *(np.interp(grid, t, v) for v in vals))


def proportional_feedback(
    t: np.ndarray,
    measured: np.ndarray,
    expected: np.ndarray,
    plane: str,
    config: FeedbackConfig | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """e_P of one plane on the controller grid: ``gainAll * SD(Mean_N(measured - expected), r)``.

    Returns ``(t_grid, e_P)``.
    """
    c = config if config is not None else FeedbackConfig()
    ang = plane_angle(plane)
    tg, m, e = resample_to_grid(t, measured, expected, dt=c.dt)
    if ang == "pitch":
        gain, r = c.p_gain_all_pitch, c.p_deadband_pitch
    else:
        gain, r = c.p_gain_all_roll, c.p_deadband_roll
    return tg, gain * smooth_deadband_array(mean_filter(m - e, c.p_filter_n), r)


def integral_abs(t_grid: np.ndarray, v: np.ndarray, dt: float, t_start: float | None = None,
                 t_end: float | None = None) -> float:
    """``dt * sum |v_k|`` over grid samples with ``t_start <= t_k <= t_end`` (None: unbounded)."""
    t_grid = np.asarray(t_grid, dtype=float)
    sel = np.ones(t_grid.shape, dtype=bool)
    if t_start is not None:
        sel &= t_grid >= t_start - 1e-9
    if t_end is not None:
        sel &= t_grid <= t_end + 1e-9
    return float(dt * np.abs(np.asarray(v, dtype=float)[sel]).sum())


def feedback_integral(
    t: np.ndarray,
    measured: np.ndarray,
    expected: np.ndarray,
    plane: str,
    config: FeedbackConfig | None = None,
    t_start: float | None = None,
    t_end: float | None = None,
) -> float:
    """``int |e_P| dt`` of one plane from raw (time, measured, expected) samples of any rate."""
    c = config if config is not None else FeedbackConfig()
    tg, ep = proportional_feedback(t, measured, expected, plane, c)
    return integral_abs(tg, ep, c.dt, t_start, t_end)


def log_feedback(log: TrialLog, plane: str, config: FeedbackConfig | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``(t_grid, e_P)`` of a :class:`TrialLog` in one plane (recomputed from the angles, not from ``log.e``)."""
    ang = plane_angle(plane)
    return proportional_feedback(log.t, getattr(log, f"fused_{ang}"), getattr(log, f"exp_{ang}"), plane, config)


def log_integral(
    log: TrialLog,
    plane: str,
    config: FeedbackConfig | None = None,
    t_start: float | None = None,
    t_end: float | None = None,
) -> float:
    """``int |e_P| dt`` of a trial log in one plane (the cost without the penalty, 5.7/5.8).

    A fallen trial's log ends at the fall, so this integrates up to the fall; callers clip falls with
    :func:`mfgait.cost.clip_cost` (5.11, 5.12).
    """
    c = config if config is not None else FeedbackConfig()
    if log.n < 2:
        raise LogFormatError(f"trial log has {log.n} sample(s); the cost needs at least 2")
    tg, ep = log_feedback(log, plane, c)
    return integral_abs(tg, ep, c.dt, t_start, t_end)


def trial_cost(
    log: TrialLog,
    plane: str,
    theta=None,
    penalty=None,
    config: FeedbackConfig | None = None,
    t_start: float | None = None,
    t_end: float | None = None,
) -> float:
    """J_exp = int |e_P| dt + nu(theta) of one trial   (5.7 sagittal, 5.8 lateral).

    ``penalty`` is a :class:`mfgait.cost.Penalty` (or any callable of theta); without ``theta`` (or with
    ``penalty=None`` and no theta) no penalty is added. With ``theta`` but no ``penalty``, Fig. 5.2's
    constants are used.
    """
    j = log_integral(log, plane, config, t_start, t_end)
    if theta is not None:
        nu = penalty(theta) if penalty is not None else _penalty(theta)
        j += float(nu)
    return j
