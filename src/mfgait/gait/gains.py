"""The gains of Fused Feedback (thesis Ch. 3): the 5x6 gain matrix ``K_a`` with its named entries, the biases and
enable switches, and the five corrective actions it produces.

Corrective actions: five actions (:data:`ACTIONS`), each with a lateral output ``u_X`` (driven only by the
roll terms) and a sagittal output ``u_Y`` (driven only by the pitch terms)::

    u_{A,X} = bias_{A,X} + K[A.X.P] P_roll  + K[A.X.I] I_roll  + K[A.X.D] D_roll
    u_{A,Y} = bias_{A,Y} + K[A.Y.P] P_pitch + K[A.Y.I] I_pitch + K[A.Y.D] D_pitch

with the feedback vector in the thesis's ordering (Sec. 5.1), ``e = (P_pitch, P_roll, I_pitch, I_roll, D_pitch,
D_roll)`` (:data:`E_LABELS`). The gains are named ``{Action}{Plane}.{Term}`` (e.g. ``FootAngleY.P``);
:meth:`GainMatrix.matrix` gives the thesis's 5x6 ``K_a`` (rows: actions, columns: e's ordering; ``u_X`` uses the
roll columns and ``u_Y`` the pitch columns of a row, the block-diagonal structure per plane). All outputs of a
disabled action (or all actions when ``global_enable`` is off) are zero, bias included. The filters that make
``e`` are :mod:`mfgait.gait.feedback`.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np

from mfgait.errors import ConfigError

__all__ = [
    "ACTIONS",
    "PLANES",
    "TERMS",
    "GAIN_NAMES",
    "BIAS_NAMES",
    "E_LABELS",
    "GainMatrix",
    "FeedbackActions",
    "parse_gain_name",
    "finite_number",
    "source_prefix",
]

ACTIONS: tuple[str, ...] = ("ArmAngle", "HipAngle", "FootAngleCts", "FootAngle", "ComShift")
PLANES: tuple[str, ...] = ("X", "Y")  # X lateral (fused roll), Y sagittal (fused pitch)
TERMS: tuple[str, ...] = ("P", "I", "D")
GAIN_NAMES: tuple[str, ...] = tuple(f"{a}{p}.{t}" for a in ACTIONS for p in PLANES for t in TERMS)
BIAS_NAMES: tuple[str, ...] = tuple(f"{a}{p}" for a in ACTIONS for p in PLANES)
E_LABELS: tuple[str, ...] = ("P_pitch", "P_roll", "I_pitch", "I_roll", "D_pitch", "D_roll")

_GAIN_RE = re.compile(r"^(ArmAngle|HipAngle|FootAngleCts|FootAngle|ComShift)([XY])\.([PID])$")
_BIAS_RE = re.compile(r"^(ArmAngle|HipAngle|FootAngleCts|FootAngle|ComShift)([XY])$")
# column of e used by (plane, term): plane 0 = X (roll), 1 = Y (pitch)
_E_COLUMN = {(0, 0): 1, (0, 1): 3, (0, 2): 5, (1, 0): 0, (1, 1): 2, (1, 2): 4}


def source_prefix(source: str | None) -> str:
    return f"{source}: " if source else ""


def parse_gain_name(name: str, source: str | None = None) -> tuple[int, int, int]:
    """``'FootAngleY.P'`` -> (action index, plane index, term index); unknown names raise ConfigError."""
    m = _GAIN_RE.match(name) if isinstance(name, str) else None
    if m is None:
        raise ConfigError(f"{source_prefix(source)}unknown gain name {name!r}; known: {', '.join(GAIN_NAMES)}")
    return ACTIONS.index(m.group(1)), PLANES.index(m.group(2)), TERMS.index(m.group(3))


def _parse_bias_name(name: str, source: str | None) -> tuple[int, int]:
    m = _BIAS_RE.match(name) if isinstance(name, str) else None
    if m is None:
        raise ConfigError(f"{source_prefix(source)}unknown bias name {name!r}; known: {', '.join(BIAS_NAMES)}")
    return ACTIONS.index(m.group(1)), PLANES.index(m.group(2))


def finite_number(value, what: str, source: str | None) -> float:
    if isinstance(value, bool):
        raise ConfigError(f"{source_prefix(source)}{what} must be a finite number, got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{source_prefix(source)}{what} must be a finite number, got {value!r}") from None
    if not math.isfinite(v):
        raise ConfigError(f"{source_prefix(source)}{what} must be a finite number, got {value!r}")
    return v


# --------------------------------------------------------------------------------------------------------------
# gains and actions


@dataclass(slots=True)
class FeedbackActions:
    """Activations of the five corrective actions; ``_x`` lateral (from roll), ``_y`` sagittal (from pitch).

    Units are those of the pose quantity the engine adds them to (rad for the angle actions; the engine
    decides the CoM-shift scaling).
    """

    arm_angle_x: float = 0.0
    arm_angle_y: float = 0.0
    hip_angle_x: float = 0.0
    hip_angle_y: float = 0.0
    foot_angle_cts_x: float = 0.0
    foot_angle_cts_y: float = 0.0
    foot_angle_x: float = 0.0
    foot_angle_y: float = 0.0
    com_shift_x: float = 0.0
    com_shift_y: float = 0.0

    def as_array(self) -> np.ndarray:
        """(10,) array in the order ArmAngleX, ArmAngleY, HipAngleX, ..., ComShiftY (= BIAS_NAMES)."""
        return np.array([getattr(self, f) for f in self.__slots__])

    def get(self, name: str) -> float:
        """Value by action-plane name, e.g. ``'FootAngleCtsY'``."""
        a, p = _parse_bias_name(name, None)
        return getattr(self, self.__slots__[2 * a + p])


class GainMatrix:
    """The 30 named gains of ``K_a`` plus biases and per-action enable switches.

    ``K`` has shape (5 actions, 2 planes [X, Y], 3 terms [P, I, D]); ``bias`` (5, 2); ``enabled`` (5,).
    """

    def __init__(self) -> None:
        self.K = np.zeros((len(ACTIONS), 2, 3))
        self.bias = np.zeros((len(ACTIONS), 2))
        self.enabled = np.ones(len(ACTIONS), dtype=bool)
        self.global_enable = True

    @classmethod
    def from_dict(
        cls,
        gains: Mapping[str, object] | None = None,
        bias: Mapping[str, object] | None = None,
        enabled: Mapping[str, object] | Iterable[str] | None = None,
        global_enable: bool = True,
        source: str | None = None,
    ) -> GainMatrix:
        """Build from named gains (``{'FootAngleY.P': 0.3}``), biases (``{'FootAngleCtsY': 0.01}``) and
        enable switches (a mapping action -> bool, or an iterable of the enabled actions; default: all)."""
        g = cls()
        for name, value in (gains or {}).items():
            g.set(name, value, source=source)
        for name, value in (bias or {}).items():
            a, p = _parse_bias_name(name, source)
            g.bias[a, p] = finite_number(value, f"bias {name!r}", source)
        if enabled is not None:
            if isinstance(enabled, Mapping):
                for name, on in enabled.items():
                    if name not in ACTIONS:
                        raise ConfigError(f"{source_prefix(source)}unknown action {name!r}; "
                                          f"known: {', '.join(ACTIONS)}")
                    if not isinstance(on, bool | np.bool_):
                        raise ConfigError(f"{source_prefix(source)}enable switch {name!r} must be true or false, "
                                          f"got {on!r}")
                    g.enabled[ACTIONS.index(name)] = bool(on)
            else:
                names = list(enabled)
                for name in names:
                    if name not in ACTIONS:
                        raise ConfigError(f"{source_prefix(source)}unknown action {name!r}; "
                                          f"known: {', '.join(ACTIONS)}")
                g.enabled[:] = [a in names for a in ACTIONS]
        g.global_enable = bool(global_enable)
        return g

    def set(self, name: str, value: object, source: str | None = None) -> None:
        """Set one named gain (validated)."""
        a, p, t = parse_gain_name(name, source)
        self.K[a, p, t] = finite_number(value, f"gain {name!r}", source)

    def get(self, name: str) -> float:
        """One named gain."""
        a, p, t = parse_gain_name(name)
        return float(self.K[a, p, t])

    def to_dict(self, nonzero_only: bool = False) -> dict[str, float]:
        """All 30 gains by name (or only the non-zero ones)."""
        out = {}
        for name in GAIN_NAMES:
            v = self.get(name)
            if v != 0.0 or not nonzero_only:
                out[name] = v
        return out

    def matrix(self) -> np.ndarray:
        """The thesis's 5x6 ``K_a``: rows ACTIONS, columns in E_LABELS order (P_pitch, P_roll, I_pitch, ...).

        Entry (A, P_pitch) is ``{A}Y.P``, entry (A, P_roll) is ``{A}X.P``, and so on.
        """
        M = np.zeros((len(ACTIONS), 6))
        for (p, t), col in _E_COLUMN.items():
            M[:, col] = self.K[:, p, t]
        return M

    def expanded(self) -> np.ndarray:
        """(10, 6) matrix ``G`` with ``u = bias + G @ e`` (rows in BIAS_NAMES order), ignoring enable switches."""
        G = np.zeros((2 * len(ACTIONS), 6))
        for a in range(len(ACTIONS)):
            for p in range(2):
                for t in range(3):
                    G[2 * a + p, _E_COLUMN[(p, t)]] = self.K[a, p, t]
        return G

    def active(self) -> np.ndarray:
        """(5,) bool: action enabled and the global switch on."""
        return self.enabled & bool(self.global_enable)

    def i_used(self) -> tuple[bool, bool]:
        """(pitch, roll): whether any active action consumes the I-term of that plane (integrator gating)."""
        act = self.active()
        return bool(np.any(act & (self.K[:, 1, 1] != 0.0))), bool(np.any(act & (self.K[:, 0, 1] != 0.0)))

    def actions(self, e: np.ndarray | tuple[float, ...], out: FeedbackActions | None = None) -> FeedbackActions:
        """Activations for a feedback vector ``e`` (E_LABELS order); zero for disabled actions."""
        e = np.asarray(e, dtype=float).reshape(6)
        u = self.bias.reshape(-1) + self.expanded() @ e
        u = np.where(np.repeat(self.active(), 2), u, 0.0)
        out = out if out is not None else FeedbackActions()
        for k, f in enumerate(FeedbackActions.__slots__):
            setattr(out, f, float(u[k]))
        return out

    def coefficients(self) -> tuple[float, ...]:
        """Flat (40,) tuple for the fast path: per (action, plane) ``(bias, kP, kI, kD)``, zeros if inactive."""
        act = self.active()
        out: list[float] = []
        for a in range(len(ACTIONS)):
            for p in range(2):
                if act[a]:
                    out.extend([float(self.bias[a, p]), *(float(v) for v in self.K[a, p])])
                else:
                    out.extend([0.0, 0.0, 0.0, 0.0])
        return tuple(out)

    def copy(self) -> GainMatrix:
        g = GainMatrix()
        g.K[:] = self.K
        g.bias[:] = self.bias
        g.enabled[:] = self.enabled
        g.global_enable = self.global_enable
        return g


# --------------------------------------------------------------------------------------------------------------
# the streaming pipeline
