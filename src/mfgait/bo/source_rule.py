"""MF-ES's source rule after (4.21): whether the simulation the argmax chose is still worth its cost.

:class:`mfgait.bo.methods.MultiFidelityES` documents the rules (``"dh"``: (4.21) alone, the thesis;
``"threshold"``: the fidelity rule of MF-GP-UCB, Kandasamy et al., NeurIPS 2016, Sec. 3) and why
``"threshold"`` is the default; this module applies them to one proposal.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mfgait.bo import info_keys

__all__ = ["sim_threshold", "apply"]


def sim_threshold(u_sim: float, u_real: float, std_err: float) -> float:
    """gamma = sqrt(u_sim / u_real) * zeta of Kandasamy et al. (NeurIPS 2016, Sec. 3, two fidelities), with
    zeta, the bound on |f_real - f_sim|, taken as the error latent's prior std s_eps (the model's own scale
    of the sim-real gap, in GP units)."""
    return float(np.sqrt(u_sim / u_real) * std_err)


def apply(rule: str, models: Any, u: dict[str, float], best: dict, x: np.ndarray, chosen: str, reason: str,
          info: dict) -> tuple[np.ndarray, str, str]:
    """The point, the source and the safety reason after the source ``rule``, from (4.21)'s argmax ``x`` of
    source ``chosen`` and each source's best (``best[s] = (x, acq, dH)``) under the proposal's ``models``;
    ``info["source_rule"]`` records why."""
    if models.spec.rho == 0.0:
        info[info_keys.SOURCE_RULE] = {"rule": rule, "why": "independent model (mfgait.bo.sim_coupling): the "
                                       "real observations are predicted better without the simulation"}
        return x, chosen, reason
    if rule == "dh" or "sim" not in u or "real" not in u:  # one source (e.g. sim only while a real trial is out)
        info[info_keys.SOURCE_RULE] = {"rule": rule, "why": "argmax of dH_i / u_i (4.21)"}
        return x, chosen, reason
    gamma = sim_threshold(u["sim"], u["real"], models.spec.std_err)
    _, v = models.gp.predict(x[None], np.zeros(1))
    sig = float(np.sqrt(v[0]))
    rec: dict[str, Any] = {"rule": rule, "sigma_sim": sig, "gamma": gamma, "source_dh": chosen}
    info[info_keys.SOURCE_RULE] = rec
    if chosen == "real":
        rec["why"] = "argmax of dH_i / u_i (4.21) is real"
        return x, chosen, reason
    if sig > gamma and rule == "target" and "real" in best:
        # MF-GP-UCB's fidelity test at the target fidelity's point: x_real, the argmax of dH_real over the
        # real-allowed set, is where a real trial would go; once the simulation is resolved there, more
        # simulation adds nothing the real trial needs, whatever the simulation may still teach elsewhere
        _, vr = models.gp.predict(best["real"][0][None], np.zeros(1))
        sig_r = float(np.sqrt(vr[0]))
        rec["sigma_sim_real"] = sig_r
        rec["x_t"] = [float(v) for v in x]
        if sig_r <= gamma:
            rec["why"] = ("sigma_sim(x_real) <= gamma: the simulation is resolved where the real trial would go; "
                          "real query at the real source's argmax of dH_real / u_real")
            return best["real"][0], "real", reason or "no fall model"
        rec["why"] = ("sigma_sim(x_real) > gamma: simulation at x_real, the real source's argmax, until it is "
                      "resolved there")
        return best["real"][0], chosen, reason
    if sig > gamma:
        rec["why"] = "sigma_sim(x_t) > gamma: the simulation is still informative at x_t"
        return x, chosen, reason
    if "real" in best and (not models.safety.active or bool(models.safety.real_allowed(x[None])[0])):
        rec["why"] = "sigma_sim(x_t) <= gamma: real query at the real source's argmax of dH_real / u_real"
        rec["x_t"] = [float(v) for v in x]
        return best["real"][0], "real", reason or "no fall model"
    rec["why"] = "sigma_sim(x_t) <= gamma but P_real(fall) > p_fall_real at x_t: simulation at x_t"
    return x, chosen, reason
