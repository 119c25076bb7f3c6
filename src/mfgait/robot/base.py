"""The interface of a real-trial backend (proxy world, operator console, external command)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

from mfgait.errors import BackendError

RESULT_KINDS = ("cost", "fall", "skip")


@dataclass
class RealRequest:
    """What a backend needs to run one real experiment, and what the operator is shown.

    params: the learned gains; gains: the full gain set (fixed plus learned).
    predicted_real / predicted_sim: the GP's (mean, std) of the source costs at ``params``
    (``None`` when no model prediction exists, e.g. for Random Search); predicted_real_band /
    predicted_sim_band: the same prediction as (median, lower, upper) of its central 90 % band
    (:func:`mfgait.bo.cost_transform.band_of_moments`), what the operator is shown (under the log transform
    the mean and std of a log-normal lie far in its tail).
    """

    number: int
    params: dict[str, float]
    gains: dict[str, float]
    plane: str
    seed: int
    protocol: dict[str, float] = field(default_factory=dict)
    predicted_real: tuple[float, float] | None = None
    predicted_sim: tuple[float, float] | None = None
    predicted_real_band: tuple[float, float, float] | None = None
    predicted_sim_band: tuple[float, float, float] | None = None
    penalty: float = 0.0
    n_real_done: int = 0
    max_real: int | None = None
    title: str | None = None  # shown instead of "real experiment #N" (e.g. by calibrate)
    p_fall: float | None = None  # the fall model's predicted real fall probability here (None: no fall model)
    fall_check: dict | None = None  # the real falls so far against the fall model (bo.fall_calibration), or None
    fall_budget: dict | None = None  # the study's fall budget before this trial (bo.fall_budget.BudgetState), or None
    # the disturbance to apply in this trial (mfgait.sim.disturbance_classes.Disturbance.to_dict(): name, seed,
    # instruction for the operator, world overrides of its simulated twin), or None: undisturbed
    disturbance: dict | None = None


@dataclass
class RealResult:
    """The outcome of a real experiment.

    kind: ``"cost"`` (a measured integral of |e_P| in ``cost``, without the penalty, Eq. 5.7/5.8),
    ``"fall"`` (the robot fell; with ``[cost] falls = "clip"`` the study stores the clipped cost J_max, Eq.
    5.11/5.12; with ``"constraint"`` the cost is unknown and the fall goes to the fall model) or ``"skip"``
    (no result; the trial is marked failed). An abort is raised as
    :class:`mfgait.errors.AbortRequested` instead. ``params``: the gains that were actually run when the
    operator edited the proposed ones (``None``: the request's ``params``).
    """

    kind: str
    cost: float | None = None
    log_path: str | None = None
    detail: dict[str, Any] = field(default_factory=dict)
    params: dict[str, float] | None = None

    @property
    def fell(self) -> bool:
        return self.kind == "fall"


class TrialFailed(BackendError):
    """A backend could not evaluate this trial (the trial is marked failed with this reason; learning goes on)."""


class RealBackend(Protocol):
    name: str

    def run(self, request: RealRequest) -> RealResult: ...

    def close(self) -> None: ...
