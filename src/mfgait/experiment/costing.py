"""From trial outcomes to the value a study is told (thesis Sec. 5.1).

Simulation (5.9)/(5.10): the mean (or median, for outliers) of the N trials' integrals of |e_P|, plus
the penalty nu(theta) (5.6). Real (5.7)/(5.8): one trial's integral plus nu(theta). Both are then
clipped at J_max = mu_i + psi_J (5.11, 5.12), mu_i the source's prior mean (mu_sim for the
simulation, mu_sim + mu_eps for the real robot). A trial in which the robot fell ended early, so its
integral is not comparable: it counts as J_max (the maximum cost) before averaging.

With ``[cost] falls = "constraint"`` (the default) a fall is not a cost: a fallen real trial's cost is
unknown, and a simulated batch's value is the mean (median) of the runs that did not fall plus nu, not
clipped; when every run fell the value is unknown. The study is still told a finite number for such a
trial (J_max, for display) and ``cost_known = False``; the study leaves it out of the cost model and puts
its fall outcome (``falls`` of ``n_runs``, or ``fell``) into the fall model (``mfgait.study``). With
``falls = "clip"`` every value is as in the thesis.

The penalty and the clip are computed by :mod:`mfgait.cost`; this module only composes them.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mfgait import cost
from mfgait.experiment.config import ExperimentConfig
from mfgait.robot.outcome import TrialOutcome


def penalty(cfg: ExperimentConfig, params: dict[str, float]) -> float:
    """nu(theta) of Eq. (5.6) for the learned parameters, with the config's s, gamma, lambda, theta_max."""
    theta = np.array([params[n] for n in cfg.names], dtype=float)
    c = cfg.cost
    return float(cost.penalty(theta, s=c.s, gamma=c.gamma, lam=c.lam, theta_max=np.asarray(cfg.theta_max)))


def j_max(cfg: ExperimentConfig, source: str) -> float:
    """J_i,max = mu_i + psi_J (5.11); mu_real = mu_sim + mu_eps is the real source's prior mean."""
    mu = cfg.model.mu_sim + (cfg.model.mu_eps if source == "real" else 0.0)
    return cost.j_max(mu, cfg.cost.psi_j)


def sim_value(cfg: ExperimentConfig, params: dict[str, float], outcomes: list[TrialOutcome], source: str = "sim",
              probes: list[TrialOutcome] = ()) -> tuple[float, dict]:
    """The simulation source's value (5.9/5.10 then 5.12) and what to store with it.

    ``source="real"`` when the simulation stands in for the real source (``[real] backend = "sim"``): the
    clip then uses the real source's prior mean. ``probes`` (``[sim] probes``, falls = "constraint" only) are
    robustness runs under a disturbance: stored as ``probe_falls`` of ``probe_n`` (the robustness classifier's
    data, :mod:`mfgait.bo.safety`) and ``probe_runs``; they change neither the cost nor ``falls`` / ``n_runs``.
    """
    if probes and cfg.cost.falls != "constraint":
        raise ValueError('robustness probes need falls = "constraint"')
    if not outcomes:
        raise ValueError("no simulated trial to average")
    jm = j_max(cfg, source)
    nu = penalty(cfg, params)
    for o in outcomes:
        if not math.isfinite(o.cost) and not o.fell:
            raise ValueError(f"simulated trial (seed {o.seed}) gave a non-finite cost {o.cost!r}")
    constraint = cfg.cost.falls == "constraint"
    if constraint:
        per = [float(o.cost) for o in outcomes if not o.fell]  # only the runs that walked have a cost
        known = bool(per)
        avg = cost.average_trials(per, cfg.sim.average) if known else None
        value = cost.averaged_cost(per, nu, cfg.sim.average) if known else jm
        total = value
    else:
        per = [jm - nu if o.fell else float(o.cost) for o in outcomes]  # a fall counts as J_max once nu is added
        known = True
        avg = cost.average_trials(per, cfg.sim.average)
        total = cost.averaged_cost(per, nu, cfg.sim.average)  # (5.9)/(5.10)
        value = cost.clip_cost(total, jm)  # (5.12)
    attrs: dict[str, Any] = {
        "runs": [o.to_dict() for o in outcomes],
        "run_costs": [float(o.cost) if math.isfinite(o.cost) else None for o in outcomes],
        "falls": int(sum(o.fell for o in outcomes)),
        "n_runs": len(outcomes),
        "average": cfg.sim.average,
        "integral": avg,
        "penalty": nu,
        "j_max": jm,
        "clipped": bool(not constraint and total > jm),
        "cost_known": known,
        "falls_mode": cfg.cost.falls,
    }
    if probes:
        attrs["probe_runs"] = [o.to_dict() for o in probes]
        attrs["probe_falls"] = int(sum(o.fell for o in probes))
        attrs["probe_n"] = len(probes)
    return value, attrs


def real_value(cfg: ExperimentConfig, params: dict[str, float], integral: float | None, fell: bool
               ) -> tuple[float, dict]:
    """The real source's value (5.7/5.8 then 5.12); a fall is stored as J_max (with ``falls = "constraint"``
    its cost is unknown: ``cost_known = False``, and a trial that walked is not clipped)."""
    jm = j_max(cfg, "real")
    nu = penalty(cfg, params)
    constraint = cfg.cost.falls == "constraint"
    mode = {"falls_mode": cfg.cost.falls}
    if fell:
        return jm, {"fell": True, "integral": integral, "penalty": nu, "j_max": jm, "clipped": not constraint,
                    "cost_known": not constraint, **mode}
    if integral is None or not math.isfinite(integral):
        raise ValueError(f"real trial gave a non-finite cost {integral!r}")
    total = cost.averaged_cost([float(integral)], nu)  # (5.7)/(5.8)
    value = total if constraint else cost.clip_cost(total, jm)
    return value, {"fell": False, "integral": float(integral), "penalty": nu, "j_max": jm,
                   "clipped": bool(not constraint and total > jm), "cost_known": True, **mode}
