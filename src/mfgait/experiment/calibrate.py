"""``mfgait calibrate``: estimate the GP's prior means, noise levels and signal scale (thesis Sec. 5.2).

The thesis set its hyperparameters from "5 evaluations of the real robot and simulation each" at the
hand-tuned gains. This module does the same and a little more:

- the penalty's scale: the mean real integral at the default gains (before the penalty) is the
  *default cost*; s and psi_J are the configured ratios times it (the thesis's s = 7.5 and psi_J = 25 at
  its default cost 16.28: ``[cost] s_ratio``, ``psi_j_ratio``), unless the config gives them absolutely;
- ``sim_evals`` simulation evaluations at the default gains (each the mean/median of N trials, as
  the study will evaluate it, penalty included): ``mu_sim`` = their mean, ``noise_sim``
  (sigma_sim) = their standard deviation;
- ``real_evals`` real evaluations at the default gains: ``mu_eps`` = mean(real) - mu_sim, so the real
  prior mean mu_sim + mu_eps is the default's real cost; ``noise_real`` (sigma_eps) = the standard
  deviation of the paired differences real_k - sim_k (the thesis's "standard deviation of the
  difference between a simulation and a real experiment");
- ``spread_evals`` simulation evaluations at seeded random points in the box, valued as the study
  will value them (a fall counts as J_max = mu_sim + psi_J, 5.11/5.12): their standard deviation
  (with the default's values) estimates the signal std s_sim of the simulated cost, so
  s_tot = s_sim / kappa (5.13).
  With ``spread_evals = 0``, s_tot is left as configured.

The default-gain values are not clipped (J_max depends on the prior mean being estimated); falls
there are counted and reported, and a real fall at the default gains is not used.

The result goes to ``<config>.calibration.toml`` next to the config (a ``[model]`` table and ``[cost]
default_cost`` that ``mfgait learn`` merges over the config's, and a ``[measured]`` table with the raw
numbers). The real experiments are real data: ``[measured] real_trials`` keeps each one (measured
integral without the penalty, fall, seed, backend, log file), and ``mfgait learn`` adds them to a new
study made with this calibration as told real trials at the default gains.

Standard deviations use ddof = 1 and are floored at 1% of the mean cost (a GP needs some noise).
"""

from __future__ import annotations

import copy
import json
import math
import sys
import time
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from mfgait.errors import AbortRequested, ConfigError
from mfgait.experiment import costing
from mfgait.experiment.config import ExperimentConfig, calibration_path_for, scale_penalty
from mfgait.experiment.sim_eval import CALIBRATE_STREAM, SimBatch, trial_seed
from mfgait.robot.base import RealBackend, RealRequest

STD_FLOOR_REL = 0.01  # noise and signal std are at least 1% of the cost scale


@dataclass
class Calibration:
    default: dict[str, float]
    sim: list[float] = field(default_factory=list)
    real: list[float] = field(default_factory=list)
    spread: list[float] = field(default_factory=list)
    spread_points: list[list[float]] = field(default_factory=list)
    sim_falls: int = 0
    real_falls: int = 0
    model: dict[str, float] = field(default_factory=dict)
    default_cost: float | None = None  # mean real integral at the default gains (scales s and psi_J)
    s: float | None = None
    psi_j: float | None = None
    # every real experiment run (not the skipped ones): {"cost": integral or None, "fell", "seed", "backend", ...}
    real_trials: list[dict[str, Any]] = field(default_factory=list)


def default_params(cfg: ExperimentConfig) -> dict[str, float]:
    """The default (hand-tuned) value of each learned gain: ``default`` in [parameters], else the sim's."""
    out: dict[str, float] = {}
    sim_defaults: dict[str, float] | None = None
    for p in cfg.parameters:
        if p.default is not None:
            out[p.name] = p.default
            continue
        if sim_defaults is None:
            sim_defaults = _sim_default_gains()
        if p.name not in sim_defaults:
            raise ConfigError(
                f"{cfg.path}: [parameters] \"{p.name}\": no default value; write "
                f"\"{p.name}\" = {{ bounds = [{p.low:g}, {p.high:g}], default = ... }}"
            )
        v = float(sim_defaults[p.name])
        if not p.low <= v <= p.high:
            raise ConfigError(f"{cfg.path}: [parameters] \"{p.name}\": the simulator's default {v:g} is outside the "
                              f"bounds [{p.low:g}, {p.high:g}]; give a default in the config")
        out[p.name] = v
    return out


def _sim_default_gains() -> dict[str, float]:
    try:
        from mfgait.sim import DEFAULT_GAINS  # the hand-tuned reference gains of the simulated robot
    except ImportError:
        return {}
    return dict(DEFAULT_GAINS)


def estimate(cfg: ExperimentConfig, cal: Calibration) -> dict[str, float]:
    """The [model] values from the measurements (see the module docstring)."""
    sim = np.asarray(cal.sim, dtype=float)
    real = np.asarray(cal.real, dtype=float)
    mu_sim = float(np.mean(sim))
    mu_eps = float(np.mean(real) - mu_sim)
    noise_sim = _floored_std(sim, mu_sim)
    n = min(sim.size, real.size)
    noise_real = _floored_std(real[:n] - sim[:n] if n >= 2 else real, float(np.mean(real)))
    out = {"mu_sim": mu_sim, "mu_eps": mu_eps, "noise_sim": noise_sim, "noise_real": noise_real}
    if len(cal.spread) >= 2:
        s_sim = _floored_std(np.concatenate([cal.spread, sim]), mu_sim)
        kappa = cfg.model.kappa if cfg.model.kappa > 0 else 1.0
        out["s_tot"] = s_sim / kappa
    return out


def _floored_std(values: np.ndarray, scale: float) -> float:
    """Sample std (ddof 1), at least STD_FLOOR_REL * |scale| (a GP needs some noise)."""
    return max(float(np.std(np.asarray(values, dtype=float), ddof=1)), STD_FLOOR_REL * abs(scale), 1e-12)


def run_calibration(
    cfg: ExperimentConfig,
    sim: SimBatch,
    real: RealBackend,
    out: TextIO | None = None,
) -> Calibration:
    """Make the calibration evaluations, printing progress; returns the measurements and estimates."""
    out = out if out is not None else sys.stdout

    def say(text: str) -> None:
        out.write(text + "\n")
        out.flush()

    c = cfg.calibrate
    default = default_params(cfg)
    cal = Calibration(default=default)
    work = copy.deepcopy(cfg)  # s and psi_J are scaled by the default cost measured below
    shown = ", ".join(f"{k}={v:g}" for k, v in default.items())
    say(f"calibrating {cfg.name} at the default gains {shown}: {c.sim_evals} sim "
        f"evaluations of {cfg.sim.trials} trials, {c.real_evals} real ({cfg.real.backend}), {c.spread_evals} sim "
        "at random points")
    t0 = time.perf_counter()
    _sim_at_default(cfg, sim, cal, say, t0)
    sim_as_real = getattr(real, "batch", None) if getattr(real, "name", None) == "sim" else None
    if sim_as_real is not None:
        _sim_as_real_at_default(cfg, sim_as_real, cal, say, t0)
    _real_at_default(cfg, real, cal, say, t0)
    # the penalty's scale (thesis: s = 7.5, psi_J = 25 at a default cost of 16.28): the mean real integral
    # at the default gains, before the penalty (which depends on s), times the configured ratios
    cal.default_cost = float(np.mean(cal.real))
    scale_penalty(work.cost, cal.default_cost)
    cal.s, cal.psi_j = work.cost.s, work.cost.psi_j
    nu = costing.penalty(work, default)
    cal.sim = [v + nu for v in cal.sim]
    cal.real = [v + nu for v in cal.real]
    say(f"  default cost {cal.default_cost:.4g}: penalty s = {work.cost.s:.4g}, psi_J = {work.cost.psi_j:.4g}"
        f"{' (as configured)' if work.cost.scaled_by == 'absolute' else ''}; nu at the default = {nu:.3g}")
    _spread(cfg, work, sim, cal, say)
    cal.model = estimate(cfg, cal)
    return cal


def _sim_at_default(cfg: ExperimentConfig, sim: SimBatch, cal: Calibration, say, t0: float) -> None:
    """``sim_evals`` simulation evaluations at the default gains (integrals only; the penalty is added once s
    is known)."""
    c = cfg.calibrate
    gains = cfg.gains(cal.default)
    for k in range(c.sim_evals):
        seeds = [trial_seed(cfg.seed, CALIBRATE_STREAM, k, r) for r in range(cfg.sim.trials)]
        outs = sim.run(gains, seeds)
        v, falls = _sim_eval_value(cfg, outs)
        cal.sim.append(v)
        cal.sim_falls += falls
        fell = f"  ({falls} fell)" if falls else ""
        say(f"  sim  {k + 1}/{c.sim_evals}: {v:.4f}{fell}  [{time.perf_counter() - t0:.0f} s]")


def _sim_as_real_at_default(cfg: ExperimentConfig, batch: SimBatch, cal: Calibration, say, t0: float) -> None:
    """[real] backend = "sim": a "real" evaluation is a simulation evaluation (N trials) on other seeds."""
    c = cfg.calibrate
    gains = cfg.gains(cal.default)
    while len(cal.real) < c.real_evals:
        seeds = [trial_seed(cfg.seed, CALIBRATE_STREAM, 1000 + len(cal.real), r) for r in range(cfg.sim.trials)]
        v, falls = _sim_eval_value(cfg, batch.run(gains, seeds))
        cal.real.append(v)
        cal.real_falls += falls
        say(f"  real {len(cal.real)}/{c.real_evals}: {v:.4f}{f'  ({falls} fell)' if falls else ''}  "
            f"[{time.perf_counter() - t0:.0f} s]")


def _real_at_default(cfg: ExperimentConfig, real: RealBackend, cal: Calibration, say, t0: float) -> None:
    """The real experiments at the default gains until ``real_evals`` are usable (a fall or a skip is not;
    at most 3 x ``real_evals`` attempts)."""
    c = cfg.calibrate
    default = cal.default
    gains = cfg.gains(default)
    k = 0
    attempts = 0
    while len(cal.real) < c.real_evals:
        attempts += 1
        if attempts > 3 * c.real_evals:
            raise ConfigError(f"calibration: too many skipped real trials ({attempts - 1}); giving up")
        seed = trial_seed(cfg.seed, CALIBRATE_STREAM, 1000 + k)
        req = RealRequest(
            number=1000 + k, params=dict(default), gains=gains, plane=cfg.plane,
            seed=seed, protocol=_protocol(cfg), disturbance=cfg.protocol.draw(seed),
            predicted_sim=(float(np.mean(cal.sim)), float(np.std(cal.sim))) if cal.sim else None,
            penalty=costing.penalty(cfg, default), n_real_done=len(cal.real), max_real=c.real_evals,
            title=f"calibration: real experiment {len(cal.real) + 1} of {c.real_evals} at the default gains",
        )
        k += 1
        try:
            res = real.run(req)
        except AbortRequested:
            say("  calibration aborted by the operator; nothing written")
            raise
        if res.kind == "skip":
            say("  real: skipped")
            continue
        cal.real_trials.append({"cost": None if res.cost is None else float(res.cost), "fell": bool(res.fell),
                                "seed": int(req.seed), "backend": str(getattr(real, "name", "")),
                                **({"log_path": str(res.log_path)} if res.log_path else {})})
        if res.fell or res.cost is None:
            cal.real_falls += 1
            say("  real: the robot fell at the default gains; this evaluation is not used")
            continue
        v = float(res.cost)
        cal.real.append(v)
        say(f"  real {len(cal.real)}/{c.real_evals}: {v:.4f}  [{time.perf_counter() - t0:.0f} s]")


def _spread(cfg: ExperimentConfig, work: ExperimentConfig, sim: SimBatch, cal: Calibration, say) -> None:
    """``spread_evals`` simulation evaluations at random points of the box (for the signal std), valued with
    the penalty scaled by the measured default cost (``work``)."""
    c = cfg.calibrate
    rng = np.random.default_rng([cfg.seed, CALIBRATE_STREAM, 7])
    lo = np.array([p.low for p in cfg.parameters])
    hi = np.array([p.high for p in cfg.parameters])
    for k in range(c.spread_evals):
        x = lo + rng.random(lo.size) * (hi - lo)
        params = {n: float(v) for n, v in zip(cfg.names, x, strict=True)}
        seeds = [trial_seed(cfg.seed, CALIBRATE_STREAM, 2000 + k, r) for r in range(cfg.sim.trials)]
        outs = sim.run(cfg.gains(params), seeds)
        v, falls = _spread_value(work, params, outs, float(np.mean(cal.sim)))
        cal.spread.append(v)
        cal.spread_points.append([float(a) for a in x])
        say(f"  spread {k + 1}/{c.spread_evals} at [{', '.join(f'{a:.3f}' for a in x)}]: {v:.4f}"
            f"{f'  ({falls} fell)' if falls else ''}")


def _protocol(cfg: ExperimentConfig) -> dict[str, float]:
    return {"walk_in_place": cfg.cost.walk_in_place, "walk_forward": cfg.cost.walk_forward}


def _sim_eval_value(cfg: ExperimentConfig, outs: list) -> tuple[float, int]:
    """The mean/median of the trials' integrals (no clip, no penalty) and the number of falls."""
    per = [float(o.cost) for o in outs]
    if not all(math.isfinite(v) for v in per):
        raise ValueError("a simulated calibration trial gave a non-finite cost")
    avg = float(np.median(per)) if cfg.sim.average == "median" else float(np.mean(per))
    return avg, int(sum(o.fell for o in outs))


def _spread_value(cfg: ExperimentConfig, params: dict[str, float], outs: list, mu_sim: float) -> tuple[float, int]:
    """The sim source's value as the study will see it (falls count as J_max = mu_sim + psi_J, 5.11/5.12),
    with mu_sim the estimate from the default gains."""
    cal_cfg = copy.deepcopy(cfg)
    cal_cfg.model.mu_sim = mu_sim
    value, attrs = costing.sim_value(cal_cfg, params, outs)
    return value, int(attrs["falls"])


def write_calibration(cfg: ExperimentConfig, cal: Calibration, path: Path | None = None) -> Path:
    """Write ``<config>.calibration.toml`` (atomically) and return its path."""
    path = Path(path) if path is not None else calibration_path_for(cfg.path)
    when = datetime.now(UTC).isoformat(timespec="seconds")
    lines = [
        f"# written by `mfgait calibrate {cfg.path.name}` at {when}",
        f"# from {len(cal.sim)} sim and {len(cal.real)} real ({cfg.real.backend}) evaluations at the default gains",
        f"# and {len(cal.spread)} sim evaluations at random points; `mfgait learn` merges [model] over the config's.",
        "",
        "[model]",
    ]
    for key in ("mu_sim", "mu_eps", "noise_sim", "noise_real", "s_tot"):
        if key in cal.model:
            lines.append(f"{key} = {_num(cal.model[key])}")
    if cal.default_cost is not None:
        lines += [
            "",
            "[cost]",
            f"# the real cost at the default gains; s = s_ratio x it = {cal.s:.6g}, psi_J = psi_j_ratio x it = "
            f"{cal.psi_j:.6g} (unless the config gives s, psi_j absolutely)",
            f"default_cost = {_num(cal.default_cost)}",
        ]
    lines += [
        "",
        "[measured]",
        "default = { " + ", ".join(f'"{k}" = {_num(v)}' for k, v in cal.default.items()) + " }",
        f"sim = {_list(cal.sim)}",
        f"real = {_list(cal.real)}",
        f"spread = {_list(cal.spread)}",
        "spread_points = [" + ", ".join(_list(p) for p in cal.spread_points) + "]",
        f"sim_falls = {cal.sim_falls}",
        f"real_falls = {cal.real_falls}",
        f"sim_trials_per_evaluation = {cfg.sim.trials}",
        "real_trials = [" + ", ".join(_inline(t) for t in cal.real_trials) + "]",
        "",
    ]
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text("\n".join(lines))
    tmp.replace(path)
    return path


def _num(v: float) -> str:
    return repr(float(v))


def _inline(d: dict[str, Any]) -> str:
    """A TOML inline table of numbers, booleans and strings (None values are left out)."""
    def val(v: Any) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, int):
            return str(v)
        if isinstance(v, float):
            return _num(v)
        return json.dumps(str(v))  # a JSON string is a valid TOML basic string

    return "{ " + ", ".join(f"{k} = {val(v)}" for k, v in d.items() if v is not None) + " }"


def _list(vals: Any) -> str:
    return "[" + ", ".join(_num(v) for v in vals) + "]"
