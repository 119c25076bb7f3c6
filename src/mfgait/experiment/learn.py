"""``mfgait learn``: open or create the study of a config and run it to its stop rule (:func:`learn`).

The loop itself is :class:`mfgait.experiment.learner.Learner` (sequential) or
:mod:`mfgait.experiment.async_loop` (simulations during a real trial); the study's setup from the config is
:mod:`mfgait.experiment.study_setup`. The names callers used from this module are re-exported here.
"""

from __future__ import annotations

from pathlib import Path
from typing import TextIO

from mfgait.experiment.async_loop import asynchronous_learner
from mfgait.experiment.config import ExperimentConfig
from mfgait.experiment.learner import (
    MAX_CONSECUTIVE_FAILURES,
    WARN_MIN_SIMS,
    Learner,
    LearnSummary,
    real_fall_calibration,
    real_fall_record,
    sim_budget,
    source_ratio,
)
from mfgait.experiment.sim_eval import SimBatch
from mfgait.experiment.study_setup import (
    SimAsReal,
    add_calibration_trials,
    check_setup,
    default_study_path,
    importing_calibration,
    kept_settings,
    make_real_backend,
    make_sim_batch,
    open_study,
    study_options,
    with_study_model,
)
from mfgait.robot.base import RealBackend

__all__ = [
    "MAX_CONSECUTIVE_FAILURES", "WARN_MIN_SIMS", "LearnSummary", "Learner", "SimAsReal", "add_calibration_trials",
    "check_setup", "default_study_path", "kept_settings", "learn", "make_real_backend", "make_sim_batch",
    "open_study", "real_fall_calibration", "real_fall_record", "sim_budget", "source_ratio", "study_options",
    "with_study_model",
]


def learn(
    cfg: ExperimentConfig,
    study_path: Path | None = None,
    method: str | None = None,
    workers: int | None = None,
    out: TextIO | None = None,
    sim: SimBatch | None = None,
    real: RealBackend | None = None,
) -> LearnSummary:
    """Open or create the study and run it to its stop rule (what ``mfgait learn`` does)."""
    method = method or cfg.method
    path = Path(study_path) if study_path is not None else default_study_path(cfg, method)
    check_setup(cfg)  # before anything is created
    study, new = open_study(cfg, path, method)
    note = None
    if not new and study.model.to_dict() != cfg.model_spec().to_dict():
        note = "note: the study keeps the GP model it was created with (the config's [model] now differs)"
    kept = [] if new else kept_settings(cfg, study, method)
    if kept:
        note = (note + "\n" if note else "") + (
            "note: the study keeps the settings it was created with, where the config (with this run's --set) now "
            "differs: " + "; ".join(f"{k} = {a!r} (now {b!r})" for k, a, b in kept)
            + ". Run with the same --set (or config) to go on as created, or use --study for a new study")
    cfg = with_study_model(cfg, study)
    own_sim = sim is None and "sim" in study.sources
    if own_sim:
        sim = make_sim_batch(cfg, workers)
    if real is None:
        real = make_real_backend(cfg, path, study)
    learner = Learner(cfg, study, sim, real, out)
    if cfg.real.asynchronous:
        learner = asynchronous_learner(learner)
    try:
        for batch in (sim if own_sim else None, getattr(real, "batch", None) if isinstance(real, SimAsReal) else None):
            if batch is not None:
                batch.start()  # a Dask cluster is reached (or started) before the first trial
        learner.header(new)
        if note:
            learner.say(note)
        if new or importing_calibration(cfg, study):
            added = add_calibration_trials(cfg, study)
            if added:
                learner.say(f"  added the {len(added)} real experiment(s) of the calibration at the default gains as "
                            "trials " + ", ".join(f"#{t.number} ({t.value:.4g})" for t in added))
        return learner.run()
    finally:
        if own_sim and sim is not None:
            sim.close()
        real.close()
        study.close()
