"""GP posteriors of a 2D study at its snapshots (Fig. 6.3 to 6.5): the models the optimizer used.

At iteration k (after the first k complete trials) the models are those of
:func:`mfgait.study.model_view.after` (``data.model_after``): the cost GP of the proposal made right then,
with its stored hyperparameters and cost transform, on the history it saw (in ``constraint`` mode
without the trials whose runs all fell, whose cost is unknown), and its fall model. On a grid: the real
cost's posterior mean and std in cost units, the lower bound mean - 2 std, the minimum estimate, and
P_real(fall) when there is a fall model. The hypothetical posterior "without sim data" is the same GP
(same hyperparameters) conditioned on the real observations among them only.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from mfgait.report.data import StudyData
from mfgait.study import info_keys
from mfgait.study.model_view import lower_bound


@dataclass
class PosteriorSnapshot:
    """The real-source posterior on a grid after ``iteration`` complete trials, in cost units."""

    iteration: int
    g0: np.ndarray  # grid axis of parameter 0
    g1: np.ndarray  # grid axis of parameter 1
    mean: np.ndarray  # (n1, n0) posterior mean of the real cost
    std: np.ndarray  # (n1, n0)
    mean_real_only: np.ndarray
    std_real_only: np.ndarray
    X: np.ndarray  # the cost data (constraint mode: without the trials whose runs all fell)
    delta: np.ndarray
    y: np.ndarray
    argmin: np.ndarray  # grid minimizer of the mean (with sim data)
    argmin_real_only: np.ndarray
    recommendation: np.ndarray | None  # stored recommendation at this iteration, if any
    recommendation_p_fall: float | None = None  # its predicted fall probability, when the study stores one
    p_fall: np.ndarray | None = None  # (n1, n0) P_real(fall) of the fall model, None without one
    p_fall_real: float | None = None  # the safe-set threshold of real queries
    falls: Any = None  # the fall data (mfgait.bo.FallData) of the history, None without a fall model
    number: int | None = None  # the trial whose proposal used this model, if any
    hyperparameters: str = ""  # where the model's hyperparameters come from (mfgait.study.model_view)
    transform: str = "identity"
    view: Any = None  # the mfgait.study.model_view.ModelView the surfaces were computed from
    lower_bound: np.ndarray | None = None  # (n1, n0) lower 2.3 % quantile (mfgait.study.model_view.lower_bound)
    lower_bound_real_only: np.ndarray | None = None
    median: np.ndarray | None = None  # (n1, n0) posterior median of the real cost (= mean under identity)
    median_real_only: np.ndarray | None = None

    @property
    def center(self) -> np.ndarray:
        """What the figures draw as the predicted cost: the median (the log-normal's mean lies far in its tail
        under the log transform; both are the mean under identity)."""
        return self.mean if self.median is None else self.median

    @property
    def center_real_only(self) -> np.ndarray:
        return self.mean_real_only if self.median_real_only is None else self.median_real_only

    @property
    def lower(self) -> np.ndarray:
        """The lower 2.3 % quantile of the real cost: mean - 2 std (identity transform), exp(m - 2 s) (log)."""
        return self.mean - 2.0 * self.std if self.lower_bound is None else self.lower_bound

    @property
    def lower_real_only(self) -> np.ndarray:
        if self.lower_bound_real_only is None:
            return self.mean_real_only - 2.0 * self.std_real_only
        return self.lower_bound_real_only


def snapshot_iterations(n_complete: int, count: int = 5) -> list[int]:
    """Up to ``count`` iterations spread over 1..n_complete, always including the last."""
    if n_complete <= 0:
        return []
    pts = np.unique(np.round(np.linspace(n_complete / count, n_complete, count)).astype(int))
    return [int(p) for p in pts if p >= 1]


def stored_recommendation_record(data: StudyData, iteration: int) -> dict | None:
    """The recommendation record (``x``, ``mean``, ``std``, maybe ``p_fall`` ...) the study stored from exactly
    ``iteration`` complete trials, if any.

    The study stores with each proposed trial the recommendation from the history it was proposed from
    (``info["n_history"]`` complete trials).
    """
    for t in data.trials:
        rec = t.info.get(info_keys.RECOMMENDATION)
        if t.info.get(info_keys.N_HISTORY) == iteration and isinstance(rec, dict) and rec.get("x") is not None:
            return rec
    return None


def stored_recommendation(data: StudyData, iteration: int) -> np.ndarray | None:
    """The parameters of :func:`stored_recommendation_record` (None if there is none)."""
    rec = stored_recommendation_record(data, iteration)
    return None if rec is None else np.asarray(rec["x"], dtype=float)


def _p_fall(rec: dict | None) -> float | None:
    v = rec.get("p_fall") if rec else None
    try:
        return None if v is None else float(v)
    except (TypeError, ValueError):
        return None


def posterior_snapshot(data: StudyData, iteration: int, resolution: int = 35) -> PosteriorSnapshot:
    """The posterior after the first ``iteration`` complete trials of a 2D study (the last iteration: the
    study's present model)."""
    if data.dim != 2:
        raise ValueError(f"posterior surfaces need a 2D study, this one has {data.dim} parameters")
    if data.model_after is None:
        raise ValueError("posterior surfaces need the study's models (report data loaded from a study file)")
    b = np.asarray(data.bounds, dtype=float)
    g0 = np.linspace(b[0, 0], b[0, 1], resolution)
    g1 = np.linspace(b[1, 0], b[1, 1], resolution)
    G0, G1 = np.meshgrid(g0, g1)
    grid = np.column_stack([G0.ravel(), G1.ravel()])
    last = iteration >= len(data.complete())
    view = data.model_after(None if last else iteration)
    c = view.cost(grid, "real")
    real_only = view.real_only()
    cr = real_only.cost(grid, 1.0)
    pf = view.p_fall(grid)
    rec_record = None
    if view.number is not None:
        t = next((t for t in data.trials if t.number == view.number), None)
        r = None if t is None else t.info.get(info_keys.RECOMMENDATION)
        rec_record = r if isinstance(r, dict) and r.get("x") is not None else None
    elif last and isinstance(data.extra.get("recommendation_now"), dict):
        now = data.extra["recommendation_now"]
        rec_record = now if now.get("x") is not None else None
    if rec_record is None and view.number is None:
        rec_record = stored_recommendation_record(data, iteration)
    rec = None if rec_record is None else np.asarray(rec_record["x"], dtype=float)
    shape = (resolution, resolution)
    return PosteriorSnapshot(
        iteration=iteration,
        g0=g0,
        g1=g1,
        mean=c["mean"].reshape(shape),
        std=c["std"].reshape(shape),
        mean_real_only=cr["mean"].reshape(shape),
        std_real_only=cr["std"].reshape(shape),
        X=view.X,
        delta=view.delta,
        y=view.y,
        argmin=grid[int(np.argmin(c["median"]))],
        argmin_real_only=grid[int(np.argmin(cr["median"]))],
        recommendation=rec,
        recommendation_p_fall=_p_fall(rec_record),
        p_fall=None if pf is None else np.asarray(pf, dtype=float).reshape(shape),
        p_fall_real=view.p_fall_real,
        falls=view.falls,
        number=view.number,
        hyperparameters=view.hyperparameters,
        transform=view.transform,
        view=view,
        lower_bound=view.lower(grid, "real").reshape(shape),
        lower_bound_real_only=lower_bound(real_only, grid, 1.0).reshape(shape),
        median=c["median"].reshape(shape),
        median_real_only=cr["median"].reshape(shape),
    )
