"""The keys of a proposal's ``info`` dict (:class:`mfgait.bo.methods.Proposal`), named once.

A study stores this dict with the proposed trial (adding its own keys, :mod:`mfgait.study.info_keys`); the
views, the learner and the benchmark read it back by these names, as Optuna names the keys of its
system attributes (``_CONSTRAINTS_KEY``).
"""

from __future__ import annotations

#: the method's name
METHOD = "method"
#: with a MAP fit: the fitted hyperparameters in GP units (``ModelSpec.to_dict``); the next fit's warm start
FITTED_SPEC = "fitted_spec"
#: the cost transform, when not the identity
TRANSFORM = "transform"
#: the fall classifier's record (counts, Newton iterations, thresholds, the lengthscale fit)
FALL_MODEL = "fall_model"
#: per pending point: source, believed value (cost units) and value in GP units (the kriging believer)
FANTASIZED = "fantasized"
#: best acquisition value per source
ACQ = "acq"
#: expected entropy reduction at each source's best point
DH = "dH"
#: dH at the chosen query: the raw KLD of the stop rule
DH_SELECTED = "dH_selected"
#: source -> [mean, std] of the predicted cost at the chosen point (cost units)
PREDICTED = "predicted"
#: predicted real fall probability at the chosen point (None without fall data)
P_FALL = "p_fall"
#: predicted fall probability of a robustness probe at the chosen point (with probe data)
P_PROBE_FALL = "p_probe_fall"
#: whether a real query was allowed at the chosen point, and why (not)
REAL_ALLOWED = "real_allowed"
REAL_REASON = "real_reason"
#: the real-query threshold in force (with fall data)
P_FALL_REAL = "p_fall_real"
#: MF-ES's source rule record (rule, sigma_sim, gamma, why)
SOURCE_RULE = "source_rule"
#: wall-clock seconds of the proposal's parts
TIMING = "timing"
SECONDS = "seconds"
#: a remark (no data yet, a fallback)
NOTE = "note"
#: with a fall budget: its state, the reference gain and the cap (mfgait.bo.fall_budget)
FALL_BUDGET = "fall_budget"
#: with real_teach: why the real query is where it is, and what it teaches
REAL_WHY = "real_why"
REAL_TEACH = "real_teach"
#: with covariates (a protocol's disturbance classes): their effects' posterior means in GP units, per source
#: part (mfgait.bo.covariate_offsets)
COVARIATE_OFFSETS = "covariate_offsets"

__all__ = ["METHOD", "FITTED_SPEC", "TRANSFORM", "FALL_MODEL", "FANTASIZED", "ACQ", "DH", "DH_SELECTED", "PREDICTED",
           "P_FALL", "P_PROBE_FALL", "REAL_ALLOWED", "REAL_REASON", "P_FALL_REAL", "SOURCE_RULE", "TIMING",
           "SECONDS", "NOTE", "FALL_BUDGET", "REAL_WHY", "REAL_TEACH",
           "COVARIATE_OFFSETS"]
