"""Fused Feedback (thesis Ch. 3, Fig. 3.1; Allgeuer & Behnke, Humanoids 2016; cap_gait "basicFeedback").

Pipeline, per 10 ms controller tick and per plane (pitch = sagittal, roll = lateral):

* expected angle ``exp = offset + mag * sin(mu - phase)`` in the gait phase ``mu`` (:class:`ExpectedAngles`,
  fitted to undisturbed walking with :meth:`ExpectedAngles.fit`);
* deviation ``dev = measured - expected`` (the controller's sign; the thesis's (5.2)/(5.3) write
  ``expected - measured``, which only flips the sign and does not change the cost's ``|e_P|``);
* ``P = gainAll * SD(Mean_N(dev), r)``;
* ``D = dGainAll * SD(WLBF_N(dev).slope, r_D)`` (slope in rad/s);
* ``I = 1e-3 * iGainAll * Mean_N(Iacc)``, ``Iacc <- dev + a Iacc``, ``a = 0.5^(dt/halfLife)``, with the
  freeze/decay gating of :class:`~mfgait.gait.filters.HalfLifeIntegrator`.

The feedback vector follows the thesis's ordering (Sec. 5.1)::

    e = (P_pitch, P_roll, I_pitch, I_roll, D_pitch, D_roll)      # E_LABELS

The corrective actions ``u_{A,X}``, ``u_{A,Y}`` of the five actions, the gain matrix ``K_a``, the gain
names ``{Action}{Plane}.{Term}`` (e.g. ``FootAngleY.P``) and their formulas are :mod:`mfgait.gait.gains`
(re-exported here).

Naming caveats against the reference code:

* X is always lateral (from roll) and Y sagittal (from pitch) here, also for ComShift (cap_gait swaps the
  letters for its CoM-shift gains). How the engine applies ``com_shift_x`` (lateral) and ``com_shift_y``
  (sagittal) to the feet is the engine's business.
* cap_gait drives the continuous foot angle (FootAngleCts) with the I-term and the bias only. Here all three
  terms are available through the matrix; set only ``FootAngleCts{X,Y}.I`` to match the reference.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields

import numpy as np

from mfgait.errors import ConfigError
from mfgait.gait.filters import (
    WLBFSlope,
    half_life_factor,
    half_life_integrate,
    mean_filter,
    smooth_deadband_array,
    wlbf_slope,
)
from mfgait.gait.gains import (
    ACTIONS,
    BIAS_NAMES,
    E_LABELS,
    GAIN_NAMES,
    PLANES,
    TERMS,
    FeedbackActions,
    GainMatrix,
    finite_number,
    parse_gain_name,
    source_prefix,
)

__all__ = [
    "ACTIONS",
    "PLANES",
    "TERMS",
    "GAIN_NAMES",
    "BIAS_NAMES",
    "E_LABELS",
    "FeedbackConfig",
    "ExpectedAngles",
    "GainMatrix",
    "FeedbackActions",
    "FusedFeedback",
    "parse_gain_name",
    "feedback_offline",
    "fit_sinusoid",
]

# --------------------------------------------------------------------------------------------------------------
# configuration


@dataclass(frozen=True)
class FeedbackConfig:
    """Filter constants of the pipeline (cap_gait ``CL/basicFeedback/{fused,dFused,iFused}``).

    Defaults: filter lengths and integrator timing are cap_gait's igus (xs0) values (N 10 / 35 / 1, half-life
    5 s, freeze 0.1 s, decay 20 s). The igus config ships its deadbands unset, so the radii are the tuned
    NimbRo-OP2 values (P: lateral 0.02 rad, sagittal 0.035 rad; D: 0.08 rad/s) and the D pre-gain is the
    OP2's 0.2. ``i_gain_all`` defaults to 1 (cap_gait: 0, i.e. off) so that the I gains of the matrix act.
    The cost (thesis Sec. 5.1) reuses ``p_*`` and ``dt``.
    """

    dt: float = 0.01
    p_filter_n: int = 10
    p_deadband_pitch: float = 0.035
    p_deadband_roll: float = 0.02
    p_gain_all_pitch: float = 1.0
    p_gain_all_roll: float = 1.0
    d_filter_n: int = 35
    d_deadband_pitch: float = 0.08
    d_deadband_roll: float = 0.08
    d_gain_all_pitch: float = 0.2
    d_gain_all_roll: float = 0.2
    i_filter_n: int = 1
    i_half_life: float = 5.0
    i_time_to_freeze: float = 0.1
    i_time_to_decay: float = 20.0
    i_gain_all_pitch: float = 1.0
    i_gain_all_roll: float = 1.0

    def __post_init__(self) -> None:
        self.validate()

    def validate(self, source: str | None = None) -> None:
        """Raise ConfigError naming the field and value if a constant is out of range."""
        pre = source_prefix(source)
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name.endswith("_filter_n"):
                if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 1:
                    raise ConfigError(f"{pre}feedback.{f.name} must be an integer >= 1, got {v!r}")
                continue
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ConfigError(f"{pre}feedback.{f.name} must be a finite number, got {v!r}")
            if "deadband" in f.name and v < 0:
                raise ConfigError(f"{pre}feedback.{f.name} must be >= 0, got {v!r}")
        for name in ("dt", "i_half_life"):
            if getattr(self, name) <= 0:
                raise ConfigError(f"{pre}feedback.{name} must be > 0, got {getattr(self, name)!r}")
        if self.i_time_to_freeze < 0:
            raise ConfigError(f"{pre}feedback.i_time_to_freeze must be >= 0, got {self.i_time_to_freeze!r}")
        if self.i_time_to_decay < self.i_time_to_freeze:
            raise ConfigError(
                f"{pre}feedback.i_time_to_decay must be >= i_time_to_freeze ({self.i_time_to_freeze!r}), "
                f"got {self.i_time_to_decay!r}"
            )

    @classmethod
    def from_dict(cls, d: Mapping[str, object], source: str | None = None) -> FeedbackConfig:
        """Build from a mapping (e.g. a TOML table); unknown keys and bad values raise ConfigError."""
        known = [f.name for f in fields(cls)]
        for k in d:
            if k not in known:
                raise ConfigError(f"{source_prefix(source)}unknown feedback key {k!r}; known: {', '.join(known)}")
        cfg = object.__new__(cls)  # bypass __post_init__ so that validate() can name the source
        for k, v in {**asdict(cls()), **dict(d)}.items():
            object.__setattr__(cfg, k, v)
        cfg.validate(source)
        return cfg

    def to_dict(self) -> dict[str, float | int]:
        """The constants as a JSON-able dict."""
        return asdict(self)


# --------------------------------------------------------------------------------------------------------------
# expected fused angles


def fit_sinusoid(mu: np.ndarray, angle: np.ndarray) -> tuple[float, float, float]:
    """Least-squares ``angle ~ offset + mag * sin(mu - phase)``; returns (offset, mag >= 0, phase in (-pi, pi]).

    Linear in (offset, a, b) with ``angle = offset + a sin(mu) + b cos(mu)``, ``a = mag cos(phase)``,
    ``b = -mag sin(phase)``.
    """
    mu = np.asarray(mu, dtype=float).ravel()
    y = np.asarray(angle, dtype=float).ravel()
    if mu.shape != y.shape:
        raise ValueError(f"fit_sinusoid: mu has {mu.size} samples, angle has {y.size}")
    ok = np.isfinite(mu) & np.isfinite(y)
    mu, y = mu[ok], y[ok]
    A = np.column_stack([np.ones_like(mu), np.sin(mu), np.cos(mu)])
    if mu.size < 3 or np.linalg.matrix_rank(A) < 3:
        raise ValueError("fit_sinusoid needs at least 3 finite samples spread over the gait phase")
    (c, a, b), *_ = np.linalg.lstsq(A, y, rcond=None)
    mag = math.hypot(a, b)
    phase = math.atan2(-b, a) if mag > 0 else 0.0
    return float(c), float(mag), float(phase)


@dataclass(frozen=True)
class ExpectedAngles:
    """Expected fused pitch and roll as sinusoids in the gait phase (cap_gait ``expected{X,Y}Sin*``)."""

    pitch_offset: float = 0.0
    pitch_mag: float = 0.0
    pitch_phase: float = 0.0
    roll_offset: float = 0.0
    roll_mag: float = 0.0
    roll_phase: float = 0.0

    def pitch(self, mu: float | np.ndarray) -> float | np.ndarray:
        """Expected fused pitch at phase ``mu`` (float or array)."""
        if isinstance(mu, float | int):
            return self.pitch_offset + self.pitch_mag * math.sin(mu - self.pitch_phase)
        return self.pitch_offset + self.pitch_mag * np.sin(np.asarray(mu, dtype=float) - self.pitch_phase)

    def roll(self, mu: float | np.ndarray) -> float | np.ndarray:
        """Expected fused roll at phase ``mu`` (float or array)."""
        if isinstance(mu, float | int):
            return self.roll_offset + self.roll_mag * math.sin(mu - self.roll_phase)
        return self.roll_offset + self.roll_mag * np.sin(np.asarray(mu, dtype=float) - self.roll_phase)

    @classmethod
    def fit(cls, mu: np.ndarray, pitch: np.ndarray, roll: np.ndarray) -> ExpectedAngles:
        """Fit both sinusoids to (phase, measured pitch, measured roll) samples of undisturbed walking."""
        po, pm, pp = fit_sinusoid(mu, pitch)
        ro, rm, rp = fit_sinusoid(mu, roll)
        return cls(po, pm, pp, ro, rm, rp)

    @classmethod
    def from_dict(cls, d: Mapping[str, object], source: str | None = None) -> ExpectedAngles:
        """From a mapping with keys among the field names; bad keys/values raise ConfigError."""
        known = [f.name for f in fields(cls)]
        out = {}
        for k, v in d.items():
            if k not in known:
                raise ConfigError(f"{source_prefix(source)}unknown expected-angle key {k!r}; known: {', '.join(known)}")
            out[k] = finite_number(v, f"expected.{k}", source)
        return cls(**out)

    def to_dict(self) -> dict[str, float]:
        return asdict(self)


class _PlaneChannel:
    """P, I and D of one plane in a single O(1) update.

    This is :class:`~mfgait.gait.filters.MeanFilter` (P), :class:`~mfgait.gait.filters.WLBFSlope` (D),
    :class:`~mfgait.gait.filters.HalfLifeIntegrator` plus a mean filter (I) and the smooth deadband, inlined
    into one method so that a controller tick pays one Python call per plane instead of eight. The tests
    check it against those classes' formulas and the offline pipeline.
    """

    __slots__ = (
        "np_", "nd", "ni", "rp", "gp", "rd", "gd", "gi", "a", "dt", "freeze", "decay",
        "pbuf", "pi", "pc", "ps",
        "dbuf", "di", "dc", "dS", "dT", "dsk", "dden",
        "ibuf", "ii", "ic", "isum", "iacc", "unused",
    )  # fmt: skip

    def __init__(self, c: FeedbackConfig, plane: str) -> None:
        self.np_, self.nd, self.ni = c.p_filter_n, c.d_filter_n, c.i_filter_n
        if plane == "pitch":
            self.rp, self.gp = float(c.p_deadband_pitch), float(c.p_gain_all_pitch)
            self.rd, self.gd = float(c.d_deadband_pitch), float(c.d_gain_all_pitch)
            self.gi = 1e-3 * float(c.i_gain_all_pitch)
        else:
            self.rp, self.gp = float(c.p_deadband_roll), float(c.p_gain_all_roll)
            self.rd, self.gd = float(c.d_deadband_roll), float(c.d_gain_all_roll)
            self.gi = 1e-3 * float(c.i_gain_all_roll)
        self.dt = float(c.dt)
        self.a = half_life_factor(self.dt, float(c.i_half_life))
        self.freeze, self.decay = float(c.i_time_to_freeze), float(c.i_time_to_decay)
        self.pbuf = [0.0] * self.np_
        self.dbuf = [0.0] * self.nd
        self.ibuf = [0.0] * self.ni
        slope = WLBFSlope(self.nd, self.dt)  # reuse its precomputed least-squares denominators
        self.dsk, self.dden = slope._sk, slope._den
        self.reset()

    def reset(self) -> None:
        for buf in (self.pbuf, self.dbuf, self.ibuf):
            for k in range(len(buf)):
                buf[k] = 0.0
        self.pi = self.pc = 0
        self.ps = 0.0
        self.di = self.dc = 0
        self.dS = self.dT = 0.0
        self.ii = self.ic = 0
        self.isum = self.iacc = 0.0
        self.unused = 0

    def update(self, x: float, used: bool) -> tuple[float, float, float]:
        """One sample of the deviation in; (P, I, D) out.

        Kept in one piece: the eight filters of a plane are inlined on purpose (see the class docstring), so
        that a controller tick pays one Python call per plane; this runs for both planes at every tick of every
        simulated trial."""
        # P: mean filter, then smooth deadband
        n = self.np_
        buf = self.pbuf
        i = self.pi
        if self.pc < n:
            self.pc += 1
            self.ps += x
        else:
            self.ps += x - buf[i]
        buf[i] = x
        i += 1
        if i == n:
            i = 0
            self.ps = math.fsum(buf)
        self.pi = i
        v = self.ps / self.pc
        r = self.rp
        if r > 0.0:
            if v >= 0.0:
                v = v * v / (4.0 * r) if v < 2.0 * r else v - r
            else:
                v = -v * v / (4.0 * r) if v > -2.0 * r else v + r
        p = self.gp * v

        # D: least-squares slope over the last nd samples, then smooth deadband
        n = self.nd
        buf = self.dbuf
        i = self.di
        m = self.dc
        if m < n:
            self.dT += m * x
            self.dS += x
            m += 1
            self.dc = m
        else:
            y0 = buf[i]
            self.dT += (n - 1) * x - (self.dS - y0)
            self.dS += x - y0
        buf[i] = x
        i += 1
        if i == n:
            i = 0
            self.dS = math.fsum(buf)
            T = 0.0
            for k in range(1, n):
                T += k * buf[k]
            self.dT = T
        self.di = i
        if m < 2:
            v = 0.0
        else:
            v = (m * self.dT - self.dsk[m] * self.dS) * self.dden[m]
            r = self.rd
            if r > 0.0:
                if v >= 0.0:
                    v = v * v / (4.0 * r) if v < 2.0 * r else v - r
                else:
                    v = -v * v / (4.0 * r) if v > -2.0 * r else v + r
        d = self.gd * v

        # I: gated half-life integrator, then mean filter
        if used:
            self.unused = 0
        else:
            self.unused += 1
        u = self.unused * self.dt
        if u <= self.freeze:
            self.iacc = x + self.a * self.iacc
        elif u > self.decay:
            self.iacc = self.a * self.iacc
        acc = self.iacc
        n = self.ni
        if n == 1:
            v = acc
        else:
            buf = self.ibuf
            i = self.ii
            if self.ic < n:
                self.ic += 1
                self.isum += acc
            else:
                self.isum += acc - buf[i]
            buf[i] = acc
            i += 1
            if i == n:
                i = 0
                self.isum = math.fsum(buf)
            self.ii = i
            v = self.isum / self.ic
        return p, self.gi * v, d


class FusedFeedback:
    """The per-tick Fused Feedback pipeline: measured fused pitch/roll and gait phase in, actions out.

    Usage (every controller tick of ``config.dt`` seconds)::

        fb = FusedFeedback(FeedbackConfig(), GainMatrix.from_dict({"FootAngleY.P": 0.3}), ExpectedAngles())
        acts = fb.update(fused_pitch, fused_roll, gait_phase)
        pose.foot_angle_y += acts.foot_angle_y ...

    ``update`` returns the same :class:`FeedbackActions` object each tick (overwritten in place; copy it
    if you keep it). After ``update`` the attributes ``exp_pitch``, ``exp_roll``, ``dev_pitch``, ``dev_roll``
    and the six terms ``p_pitch, p_roll, i_pitch, i_roll, d_pitch, d_roll`` hold this tick's values;
    :attr:`e` gives them as a tuple in E_LABELS order.
    """

    def __init__(
        self,
        config: FeedbackConfig | None = None,
        gains: GainMatrix | None = None,
        expected: ExpectedAngles | None = None,
    ) -> None:
        self.config = config if config is not None else FeedbackConfig()
        self._pitch = _PlaneChannel(self.config, "pitch")
        self._roll = _PlaneChannel(self.config, "roll")
        self.actions = FeedbackActions()
        self.set_expected(expected if expected is not None else ExpectedAngles())
        self.set_gains(gains if gains is not None else GainMatrix())
        self.reset()

    def set_gains(self, gains: GainMatrix) -> None:
        """Replace the gain matrix (takes effect at the next tick; filter state is kept)."""
        self.gains = gains
        self._coef = gains.coefficients()
        self._i_used_pitch, self._i_used_roll = gains.i_used()

    def set_expected(self, expected: ExpectedAngles) -> None:
        """Replace the expected-angle sinusoids."""
        self.expected = expected
        ex = expected
        self._exp = (
            float(ex.pitch_offset), float(ex.pitch_mag), float(ex.pitch_phase),
            float(ex.roll_offset), float(ex.roll_mag), float(ex.roll_phase),
        )  # fmt: skip

    def reset(self) -> None:
        """Clear all filter state (start of a trial)."""
        self._pitch.reset()
        self._roll.reset()
        self.exp_pitch = self.exp_roll = 0.0
        self.dev_pitch = self.dev_roll = 0.0
        self.p_pitch = self.p_roll = self.i_pitch = self.i_roll = self.d_pitch = self.d_roll = 0.0
        a = self.actions
        for f in FeedbackActions.__slots__:
            setattr(a, f, 0.0)

    @property
    def e(self) -> tuple[float, float, float, float, float, float]:
        """This tick's feedback vector (P_pitch, P_roll, I_pitch, I_roll, D_pitch, D_roll)."""
        return (self.p_pitch, self.p_roll, self.i_pitch, self.i_roll, self.d_pitch, self.d_roll)

    def update(self, fused_pitch: float, fused_roll: float, phase: float) -> FeedbackActions:
        """Advance one tick; returns the (reused) action object."""
        po, pm, pph, ro, rm, rph = self._exp
        exp_p = po + pm * math.sin(phase - pph)
        exp_r = ro + rm * math.sin(phase - rph)
        dp = fused_pitch - exp_p
        dr = fused_roll - exp_r
        self.exp_pitch = exp_p
        self.exp_roll = exp_r
        self.dev_pitch = dp
        self.dev_roll = dr
        pp, ip, dpt = self._pitch.update(dp, self._i_used_pitch)
        pr, ir, drl = self._roll.update(dr, self._i_used_roll)
        self.p_pitch = pp
        self.p_roll = pr
        self.i_pitch = ip
        self.i_roll = ir
        self.d_pitch = dpt
        self.d_roll = drl

        (b0, k1, k2, k3, b4, k5, k6, k7, b8, k9, k10, k11, b12, k13, k14, k15, b16, k17, k18, k19,
         b20, k21, k22, k23, b24, k25, k26, k27, b28, k29, k30, k31, b32, k33, k34, k35, b36, k37, k38, k39,
         ) = self._coef  # fmt: skip
        a = self.actions
        a.arm_angle_x = b0 + k1 * pr + k2 * ir + k3 * drl
        a.arm_angle_y = b4 + k5 * pp + k6 * ip + k7 * dpt
        a.hip_angle_x = b8 + k9 * pr + k10 * ir + k11 * drl
        a.hip_angle_y = b12 + k13 * pp + k14 * ip + k15 * dpt
        a.foot_angle_cts_x = b16 + k17 * pr + k18 * ir + k19 * drl
        a.foot_angle_cts_y = b20 + k21 * pp + k22 * ip + k23 * dpt
        a.foot_angle_x = b24 + k25 * pr + k26 * ir + k27 * drl
        a.foot_angle_y = b28 + k29 * pp + k30 * ip + k31 * dpt
        a.com_shift_x = b32 + k33 * pr + k34 * ir + k35 * drl
        a.com_shift_y = b36 + k37 * pp + k38 * ip + k39 * dpt
        return a


# --------------------------------------------------------------------------------------------------------------
# offline (vectorized) pipeline


def feedback_offline(
    pitch: np.ndarray,
    roll: np.ndarray,
    phase: np.ndarray | None,
    config: FeedbackConfig | None = None,
    expected: ExpectedAngles | None = None,
    i_used: tuple[bool, bool] = (True, True),
    exp_pitch: np.ndarray | None = None,
    exp_roll: np.ndarray | None = None,
) -> np.ndarray:
    """The pipeline on whole arrays sampled every ``config.dt``: returns e of shape (n, 6) (E_LABELS order).

    The expected angles come from ``expected`` at ``phase``, or are given directly as ``exp_pitch`` and
    ``exp_roll`` (then ``phase`` may be None). ``i_used`` = (pitch, roll) integrator gating, constant over
    the run. Equal to feeding :class:`FusedFeedback` tick by tick.
    """
    c = config if config is not None else FeedbackConfig()
    pitch = np.asarray(pitch, dtype=float)
    roll = np.asarray(roll, dtype=float)
    if exp_pitch is None or exp_roll is None:
        if phase is None:
            raise ValueError("feedback_offline: give the gait phase or the expected angles")
        ex = expected if expected is not None else ExpectedAngles()
        exp_pitch = ex.pitch(np.asarray(phase, dtype=float))
        exp_roll = ex.roll(np.asarray(phase, dtype=float))
    dp = pitch - np.asarray(exp_pitch, dtype=float)
    dr = roll - np.asarray(exp_roll, dtype=float)
    e = np.empty((dp.size, 6))
    e[:, 0] = c.p_gain_all_pitch * smooth_deadband_array(mean_filter(dp, c.p_filter_n), c.p_deadband_pitch)
    e[:, 1] = c.p_gain_all_roll * smooth_deadband_array(mean_filter(dr, c.p_filter_n), c.p_deadband_roll)
    for col, d, used, gain in ((2, dp, i_used[0], c.i_gain_all_pitch), (3, dr, i_used[1], c.i_gain_all_roll)):
        acc = half_life_integrate(d, c.dt, c.i_half_life, used, c.i_time_to_freeze, c.i_time_to_decay)
        e[:, col] = 1e-3 * gain * mean_filter(acc, c.i_filter_n)
    e[:, 4] = c.d_gain_all_pitch * smooth_deadband_array(wlbf_slope(dp, c.d_filter_n, dt=c.dt), c.d_deadband_pitch)
    e[:, 5] = c.d_gain_all_roll * smooth_deadband_array(wlbf_slope(dr, c.d_filter_n, dt=c.dt), c.d_deadband_roll)
    return e
