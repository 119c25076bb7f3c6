"""Filters of the Fused Feedback pipeline (thesis Ch. 3, Fig. 3.1; cap_gait "basicFeedback").

Each filter exists twice:

* a streaming class (:class:`MeanFilter`, :class:`WLBFSlope`, :class:`HalfLifeIntegrator`) whose ``update``
  costs O(1) Python-float work per sample and allocates nothing (ring buffers are preallocated lists;
  running sums are recomputed exactly from the buffer once per buffer wrap, so rounding does not drift);
* a vectorized offline function on whole numpy arrays (:func:`mean_filter`, :func:`wlbf_slope`,
  :func:`half_life_integrate`) that gives the same numbers as feeding the samples one by one.

Start-up: before ``N`` samples have arrived, the mean filter averages the samples it has and the slope filter
fits a line through the samples it has (slope 0 for a single sample), like rc_utils' filters.

Deadbands: :func:`smooth_deadband` (the C^1 ``SD(x, r)`` of the pipeline) and :func:`sharp_deadband`, each with an
``*_array`` twin.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "MeanFilter",
    "WLBFSlope",
    "HalfLifeIntegrator",
    "mean_filter",
    "wlbf_slope",
    "half_life_integrate",
    "half_life_factor",
    "smooth_deadband",
    "smooth_deadband_array",
    "sharp_deadband",
    "sharp_deadband_array",
    "INTEGRATE",
    "HOLD",
    "DECAY",
]


def _check_n(n: int, what: str) -> int:
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
        raise ValueError(f"{what}: window length must be an integer >= 1, got {n!r}")
    return int(n)


# --------------------------------------------------------------------------------------------------------------
# deadbands


def smooth_deadband(x: float, r: float) -> float:
    """Smooth deadband ``SD(x, r)``: ``sign(x) x^2 / (4r)`` for ``|x| < 2r``, else ``x - sign(x) r``.

    It is C^1 (value ``r`` and slope 1 at ``|x| = 2r``); ``r <= 0`` gives the identity.
    """
    if r <= 0.0:
        return x
    if x >= 0.0:
        return x * x / (4.0 * r) if x < 2.0 * r else x - r
    return -x * x / (4.0 * r) if x > -2.0 * r else x + r


def sharp_deadband(x: float, r: float) -> float:
    """Sharp deadband: 0 for ``|x| < r``, else ``x - sign(x) r``."""
    if x >= r:
        return x - r
    if x <= -r:
        return x + r
    return 0.0


def smooth_deadband_array(x: np.ndarray, r: float) -> np.ndarray:
    """Vectorized :func:`smooth_deadband`."""
    x = np.asarray(x, dtype=float)
    if r <= 0.0:
        return x.copy()
    ax = np.abs(x)
    return np.where(ax < 2.0 * r, np.sign(x) * x * x / (4.0 * r), x - np.sign(x) * r)


def sharp_deadband_array(x: np.ndarray, r: float) -> np.ndarray:
    """Vectorized :func:`sharp_deadband`."""
    x = np.asarray(x, dtype=float)
    return np.where(np.abs(x) >= r, x - np.sign(x) * r, 0.0)


# --------------------------------------------------------------------------------------------------------------
# mean filter


class MeanFilter:
    """Moving average over the last ``n`` samples (``Mean_N``); O(1) per update."""

    __slots__ = ("n", "_buf", "_i", "_count", "_sum", "value")

    def __init__(self, n: int) -> None:
        self.n = _check_n(n, "MeanFilter")
        self._buf = [0.0] * self.n
        self.reset()

    def reset(self) -> None:
        """Forget all samples."""
        buf = self._buf
        for k in range(self.n):
            buf[k] = 0.0
        self._i = 0
        self._count = 0
        self._sum = 0.0
        self.value = 0.0

    def update(self, x: float) -> float:
        """Add a sample and return the mean of the last ``min(n, samples seen)`` samples."""
        buf = self._buf
        i = self._i
        n = self.n
        if self._count < n:
            self._count += 1
            self._sum += x
        else:
            self._sum += x - buf[i]
        buf[i] = x
        i += 1
        if i == n:
            i = 0
            self._sum = math.fsum(buf)  # exact refresh once per wrap: no drift (the buffer is full here)
        self._i = i
        v = self._sum / self._count
        self.value = v
        return v


def mean_filter(x: np.ndarray, n: int) -> np.ndarray:
    """Offline :class:`MeanFilter` over a 1-D array (same start-up behaviour)."""
    n = _check_n(n, "mean_filter")
    x = np.asarray(x, dtype=float)
    if x.ndim != 1:
        raise ValueError(f"mean_filter expects a 1-D array, got shape {x.shape}")
    m = x.size
    out = np.empty(m)
    if m == 0:
        return out
    c = np.cumsum(x)
    head = min(n, m)
    out[:head] = c[:head] / np.arange(1, head + 1)
    if m > n:
        out[n:] = np.lib.stride_tricks.sliding_window_view(x, n)[1:].sum(axis=1) / n
    return out


# --------------------------------------------------------------------------------------------------------------
# least-squares slope (WLBF)


class WLBFSlope:
    """Slope of the least-squares line through the last ``n`` samples taken every ``dt`` seconds.

    This is rc_utils' ``WLBFFilter`` with uniform weights (the pipeline's use); the result is in units of
    the input per second. O(1) per update via running sums of ``y`` and ``k*y`` (``k`` = position in the
    window, oldest 0).
    """

    __slots__ = ("n", "dt", "_buf", "_i", "_count", "_S", "_T", "_den", "_sk", "value")

    def __init__(self, n: int, dt: float) -> None:
        self.n = _check_n(n, "WLBFSlope")
        if not (dt > 0.0 and math.isfinite(dt)):
            raise ValueError(f"WLBFSlope: dt must be positive, got {dt!r}")
        self.dt = float(dt)
        self._buf = [0.0] * self.n
        # For m samples at positions 0..m-1: slope = (m*T - Sk*S) / (m*Skk - Sk^2) / dt.
        self._sk = [0.0] * (self.n + 1)
        self._den = [0.0] * (self.n + 1)
        for m in range(2, self.n + 1):
            sk = m * (m - 1) / 2.0
            skk = (m - 1) * m * (2 * m - 1) / 6.0
            self._sk[m] = sk
            self._den[m] = 1.0 / ((m * skk - sk * sk) * self.dt)
        self.reset()

    def reset(self) -> None:
        """Forget all samples."""
        buf = self._buf
        for k in range(self.n):
            buf[k] = 0.0
        self._i = 0
        self._count = 0
        self._S = 0.0
        self._T = 0.0
        self.value = 0.0

    def update(self, y: float) -> float:
        """Add a sample and return the current slope estimate (0 until two samples have arrived)."""
        buf = self._buf
        i = self._i
        n = self.n
        m = self._count
        if m < n:
            self._T += m * y
            self._S += y
            m += 1
            self._count = m
        else:
            y0 = buf[i]  # the oldest sample leaves; every other position shifts down by one
            self._T += (n - 1) * y - (self._S - y0)
            self._S += y - y0
        buf[i] = y
        i += 1
        if i == n:
            i = 0  # the buffer is full and chronological (buf[0] oldest): refresh the sums exactly
            self._S = math.fsum(buf)
            T = 0.0
            for k in range(1, n):
                T += k * buf[k]
            self._T = T
        self._i = i
        if m < 2:
            self.value = 0.0
            return 0.0
        v = (m * self._T - self._sk[m] * self._S) * self._den[m]
        self.value = v
        return v


def wlbf_slope(y: np.ndarray, n: int, dt: float | None = None, t: np.ndarray | None = None) -> np.ndarray:
    """Offline least-squares slope over the last ``n`` samples; give either a uniform ``dt`` or times ``t``.

    With ``dt`` this equals feeding :class:`WLBFSlope` sample by sample. With ``t`` (strictly increasing
    times) each window's line is fitted against its actual sample times.
    """
    n = _check_n(n, "wlbf_slope")
    y = np.asarray(y, dtype=float)
    if y.ndim != 1:
        raise ValueError(f"wlbf_slope expects a 1-D array, got shape {y.shape}")
    if (dt is None) == (t is None):
        raise ValueError("wlbf_slope: give exactly one of dt and t")
    if t is None:
        if not (dt > 0.0):
            raise ValueError(f"wlbf_slope: dt must be positive, got {dt!r}")
        t = np.arange(y.size, dtype=float) * float(dt)
    else:
        t = np.asarray(t, dtype=float)
        if t.shape != y.shape:
            raise ValueError(f"wlbf_slope: t has shape {t.shape}, y has {y.shape}")
    m = y.size
    out = np.zeros(m)
    for k in range(1, min(n - 1, m)):  # start-up: partial windows 0..k
        tw = t[: k + 1] - t[: k + 1].mean()
        out[k] = np.dot(tw, y[: k + 1] - y[: k + 1].mean()) / np.dot(tw, tw)
    if m >= n and n >= 2:
        Tw = np.lib.stride_tricks.sliding_window_view(t, n)
        Yw = np.lib.stride_tricks.sliding_window_view(y, n)
        Tc = Tw - Tw.mean(axis=1, keepdims=True)
        Yc = Yw - Yw.mean(axis=1, keepdims=True)
        out[n - 1 :] = np.einsum("ij,ij->i", Tc, Yc) / np.einsum("ij,ij->i", Tc, Tc)
    return out


# --------------------------------------------------------------------------------------------------------------
# half-life integrator

INTEGRATE = 0
HOLD = 1
DECAY = 2


def half_life_factor(dt: float, half_life: float) -> float:
    """Per-step decay ``a = 0.5^(dt / halfLife)``: an unfed integrator halves every ``half_life`` seconds."""
    if not (half_life > 0.0 and math.isfinite(half_life)):
        raise ValueError(f"half-life must be positive and finite, got {half_life!r}")
    return 0.5 ** (dt / half_life)


class HalfLifeIntegrator:
    """Leaky integrator ``I <- x + a I`` with ``a = 0.5^(dt/halfLife)`` and the freeze/decay gating.

    Gating by the time ``u`` since the integrator's output was last *used* (``used=True`` in
    :meth:`update` resets ``u`` to 0; otherwise ``u`` grows by ``dt``):

    * ``u <= time_to_freeze``: integrate normally;
    * ``time_to_freeze < u <= time_to_decay``: hold the value;
    * ``u > time_to_decay``: decay, i.e. integrate 0 (``I <- a I``).

    With a constant input ``d`` it saturates at ``d / (1 - a)`` (about ``d * halfLife / (dt ln 2)``).
    """

    __slots__ = ("dt", "half_life", "a", "time_to_freeze", "time_to_decay", "_unused_ticks", "value", "mode")

    def __init__(self, half_life: float, dt: float, time_to_freeze: float = 0.1, time_to_decay: float = 20.0) -> None:
        if not (dt > 0.0 and math.isfinite(dt)):
            raise ValueError(f"HalfLifeIntegrator: dt must be positive, got {dt!r}")
        self.dt = float(dt)
        self.half_life = float(half_life)
        self.a = half_life_factor(self.dt, self.half_life)
        self.time_to_freeze = float(time_to_freeze)
        self.time_to_decay = float(time_to_decay)
        self.reset()

    def reset(self, value: float = 0.0) -> None:
        """Set the integral (default 0) and mark it as just used."""
        self._unused_ticks = 0
        self.value = float(value)
        self.mode = INTEGRATE

    def update(self, x: float, used: bool = True) -> float:
        """Advance one step with input ``x``; ``used`` says whether the output is consumed this step."""
        if used:
            self._unused_ticks = 0
        else:
            self._unused_ticks += 1
        u = self._unused_ticks * self.dt
        if u <= self.time_to_freeze:
            self.value = x + self.a * self.value
            self.mode = INTEGRATE
        elif u > self.time_to_decay:
            self.value = self.a * self.value
            self.mode = DECAY
        else:
            self.mode = HOLD
        return self.value


def half_life_integrate(
    x: np.ndarray,
    dt: float,
    half_life: float,
    used: np.ndarray | bool = True,
    time_to_freeze: float = 0.1,
    time_to_decay: float = 20.0,
    initial: float = 0.0,
) -> np.ndarray:
    """Offline :class:`HalfLifeIntegrator` over a 1-D array sampled every ``dt`` seconds.

    The recurrence is linear with piecewise-constant coefficients, so each run of one gating mode is solved
    in closed form: while integrating, ``y_k = a^k (y_0 + sum_j x_j a^-j)`` (evaluated in blocks short
    enough that ``a^-j`` stays far from overflow), a constant while holding, a geometric sequence while
    decaying.
    """
    x = np.asarray(x, dtype=float)
    if x.ndim != 1:
        raise ValueError(f"half_life_integrate expects a 1-D array, got shape {x.shape}")
    a = half_life_factor(dt, half_life)
    m = x.size
    used_arr = np.broadcast_to(np.asarray(used, dtype=bool), (m,))
    # unused tick counter: resets to 0 where used, else counts up
    idx = np.arange(m)
    last_used = np.where(used_arr, idx, -1)
    last_used = np.maximum.accumulate(last_used) if m else last_used
    ticks = np.where(last_used >= 0, idx - last_used, idx + 1)
    u = ticks * float(dt)
    mode = np.where(u <= time_to_freeze, INTEGRATE, np.where(u > time_to_decay, DECAY, HOLD))
    out = np.empty(m)
    if m == 0:
        return out
    edges = np.flatnonzero(np.diff(mode)) + 1
    starts = np.concatenate(([0], edges))
    stops = np.concatenate((edges, [m]))
    prev = float(initial)
    for s, e in zip(starts.tolist(), stops.tolist(), strict=True):
        md = mode[s]
        if md == INTEGRATE:
            out[s:e] = _leaky_sum(x[s:e], a, prev)
        elif md == HOLD:
            out[s:e] = prev
        else:
            out[s:e] = prev * a ** np.arange(1, e - s + 1)
        prev = float(out[e - 1])
    return out


def _leaky_sum(x: np.ndarray, a: float, y_prev: float) -> np.ndarray:
    """``y_k = x_k + a y_{k-1}`` with ``y_{-1} = y_prev``, vectorized in blocks (a in (0, 1))."""
    out = np.empty(x.size)
    block = max(1, int(200.0 / -math.log(a))) if a < 1.0 else x.size  # a^-block <= e^200
    for s in range(0, x.size, block):
        xb = x[s : s + block]
        j = np.arange(1, xb.size + 1)
        w = a ** (-j.astype(float))  # a^-j
        out[s : s + xb.size] = (y_prev + np.cumsum(xb * w)) / w
        y_prev = float(out[s + xb.size - 1])
    return out
