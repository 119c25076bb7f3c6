"""Every default of the experiment config is the default the numerics use, and the parser takes its defaults
from the config's dataclasses (one home per value)."""

from __future__ import annotations

import inspect
import math
from dataclasses import fields

from mfgait.bo import ModelSpec, StopRule
from mfgait.bo.choices import KERNELS as BO_KERNELS
from mfgait.bo.choices import SOURCE_RULES as BO_SOURCE_RULES
from mfgait.bo.choices import TRANSFORMS as BO_TRANSFORMS
from mfgait.bo.options import MFESOptions, ModelOptions
from mfgait.bo.safety import Safety
from mfgait.cost.aggregate import AVERAGES as COST_AVERAGES
from mfgait.cost.penalty import Penalty
from mfgait.experiment.config import (
    AVERAGES,
    DEFAULT_PROBE,
    KERNELS,
    SOURCE_RULES,
    TRANSFORMS,
    CalibrateConfig,
    CostConfig,
    ModelConfig,
    RealConfig,
    SafetyConfig,
    SimConfig,
    StopConfig,
    parse_config,
)
from mfgait.sim.protocol import TrialConfig

MINIMAL = {"experiment": {}, "parameters": {"FootAngleY.P": [0.0, 1.0]}, "sources": {"sim": 1.0, "real": 3.0}}


def test_the_parser_takes_its_defaults_from_the_dataclasses():
    cfg = parse_config(MINIMAL, "minimal.toml")
    assert cfg.sim == SimConfig(probe=dict(DEFAULT_PROBE))  # a config without [sim.probe] gets the default probe
    assert cfg.real == RealConfig()
    assert cfg.model == ModelConfig()
    assert cfg.stop == StopConfig()
    assert cfg.safety == SafetyConfig()
    assert cfg.calibrate == CalibrateConfig()
    cost = CostConfig()
    for f in fields(CostConfig):
        if f.name not in ("s", "psi_j"):  # resolved: ratio x the thesis's default cost
            assert getattr(cfg.cost, f.name) == getattr(cost, f.name), f.name
    assert math.isclose(cfg.cost.s, cost.s) and math.isclose(cfg.cost.psi_j, cost.psi_j)


def test_safety_defaults_are_the_fall_constraints():
    d, o = SafetyConfig(), ModelOptions()
    assert (d.p_fall_real, d.p_fall_recommend, d.p_probe_fall) == (o.p_fall_real, o.p_fall_recommend, o.p_probe_fall)
    sig = inspect.signature(Safety.__init__).parameters  # the constraint object's own defaults, if it has any
    for key in ("p_fall_real", "p_fall_recommend", "p_probe_fall"):
        if key in sig and sig[key].default is not inspect.Parameter.empty:
            assert sig[key].default == getattr(o, key), key


def test_source_rule_default_is_mfes():
    from mfgait.experiment.config import SourcesConfig

    assert SourcesConfig().rule == MFESOptions().source_rule


def test_model_defaults_are_model_spec_defaults():
    m, spec = ModelConfig(), ModelSpec()
    assert (m.kernel, m.alpha, m.fit, m.noise_sim, m.noise_real, m.mu_sim, m.mu_eps) == (
        spec.kernel, spec.alpha, spec.fit, spec.noise_sim, spec.noise_real, spec.mean_sim, spec.mean_err)
    thesis = ModelSpec.from_thesis(m.s_tot, m.kappa)  # (5.13): s_sim = kappa s_tot, s_eps = s_tot sqrt(1 - kappa^2)
    assert math.isclose(thesis.std_sim, spec.std_sim) and math.isclose(thesis.std_err, spec.std_err)


def test_penalty_and_protocol_defaults():
    c, p, t = CostConfig(), Penalty(), TrialConfig()
    assert (c.s, c.gamma, c.lam) == (p.s, p.gamma, p.lam)
    assert (c.walk_in_place, c.walk_forward) == (t.walk_in_place, t.walk_forward)


def test_stop_defaults_are_the_stop_rules():
    s, r = StopConfig(), StopRule()
    assert (s.v, s.min_iter, s.filter) == (r.v, r.min_iter, r.filter)
    # the budgets differ on purpose: the library's rule has none, a config stops after 100 trials / 20 real


def test_choice_lists_are_the_numerics_lists():
    from mfgait.bo.choices import FALL_MODES as BO_FALL_MODES
    from mfgait.experiment.config import FALL_MODES
    from mfgait.study.history import FALL_MODES as STUDY_FALL_MODES

    assert FALL_MODES is BO_FALL_MODES and STUDY_FALL_MODES is BO_FALL_MODES
    from mfgait.bo import METHODS
    from mfgait.bo.stopping import FILTER_FORMS
    from mfgait.experiment.config import CONFIG_METHODS, KLD_FILTERS

    assert KLD_FILTERS == FILTER_FORMS and set(CONFIG_METHODS) <= set(METHODS)
    assert set(KERNELS) == set(BO_KERNELS) and set(TRANSFORMS) == set(BO_TRANSFORMS)
    assert set(SOURCE_RULES) == set(BO_SOURCE_RULES) and AVERAGES == COST_AVERAGES


def test_an_unknown_kernel_is_refused_naming_every_kernel():
    import pytest

    from mfgait.errors import MfgaitError
    from mfgait.study.settings import validate_model

    with pytest.raises(MfgaitError, match="kernel 'matern' is unknown; choose one of " + ", ".join(BO_KERNELS)):
        validate_model(ModelSpec(kernel="matern"), 2)
