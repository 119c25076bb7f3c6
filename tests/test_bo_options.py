"""The methods' typed options (mfgait.bo.options): defaults in one place, every key and value validated at
the bo boundary (propose, recommend, Study.create), errors naming the key."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from mfgait.bo import ModelSpec, propose, recommend
from mfgait.bo.fall_model import FallSpec
from mfgait.bo.methods import METHOD_CLASSES
from mfgait.bo.options import (
    OPTION_CLASSES,
    EIOptions,
    MFESOptions,
    ModelOptions,
    RandomOptions,
    method_settings,
    options_for,
)
from mfgait.errors import ConfigError
from mfgait.study import Study
from mfgait.study.trial import StudyInputError

B = np.array([[0.0, 1.0], [0.0, 1.0]])
COSTS = {"sim": 1.0, "real": 3.0}
SPEC = ModelSpec(lengthscales=[0.3, 0.3], std_sim=1.0, std_err=0.5, noise_sim=0.05, noise_real=0.1, fit=False)


def _history() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(0)
    X = rng.random((6, 2))
    return X, np.array([0, 0, 0, 1, 1, 1]), np.sin(3 * X[:, 0]) + X[:, 1]


def _propose(method: str, options: dict) -> None:
    propose(method, B, COSTS, SPEC, *_history(), np.random.default_rng(0), options)


@pytest.mark.parametrize("method,key,close", [
    ("mfes", "n_representer", "n_representers"),
    ("es", "p_fall_reel", "p_fall_real"),
    ("ei", "n_candidate", "n_candidates"),
    ("random", "rh0", "rho"),
])
def test_a_misspelt_key_is_refused_with_the_close_match(method: str, key: str, close: str) -> None:
    with pytest.raises(ConfigError, match=rf"unknown option '{key}' of method '{method}'; did you mean '{close}'"):
        _propose(method, {key: 5})


@pytest.mark.parametrize("method", ["mfes", "es", "ei", "random"])
def test_the_issue_example_fails_for_every_method(method: str) -> None:
    with pytest.raises(ConfigError, match="n_representer|p_fall_reel"):
        _propose(method, {"n_representer": 5, "p_fall_reel": 2.0})


@pytest.mark.parametrize("method,key,value", [
    ("mfes", "source_rule", "ucb"), ("mfes", "sources", ["robot"]), ("mfes", "n_representers", 0),
    ("es", "p_fall_real", 2.0), ("es", "w_rule", "simpson"), ("es", "dH_method", "exact"),
    ("ei", "ei_dH", "yes"), ("ei", "measure", "ucb"), ("ei", "n_local", -1), ("ei", "transform", "sqrt"),
    ("random", "rho", 0.0), ("random", "blas_threads", 0), ("mfes", "fall_model", {"lengthscale": [1.0]}),
    ("mfes", "p_safe", True), ("es", "n_candidates", 10.5),
])
def test_an_invalid_value_is_refused_naming_the_key(method: str, key: str, value: object) -> None:
    with pytest.raises(ConfigError, match=key if key != "fall_model" else "fall_model.*lengthscale"):
        _propose(method, {key: value})


@pytest.mark.parametrize("method,key,owner", [("es", "source_rule", "mfes"), ("random", "n_representers", "mfes"),
                                              ("mfes", "ei_dH", "ei"), ("ei", "rho", "random")])
def test_another_methods_setting_is_refused(method: str, key: str, owner: str) -> None:
    with pytest.raises(ConfigError, match=rf"'{key}' is not a setting of method '{method}' \(it is one of .*{owner}"):
        _propose(method, {key: MFESOptions().source_rule if key == "source_rule" else 1})


def test_recommend_refuses_a_misspelt_key_and_takes_the_proposal_only_settings() -> None:
    with pytest.raises(ConfigError, match="p_fall_recomend.*did you mean 'p_fall_recommend'"):
        recommend(B, SPEC, *_history(), np.random.default_rng(0), options={"p_fall_recomend": 0.1})
    a = recommend(B, SPEC, *_history(), np.random.default_rng(0), options={"source_rule": "dh", "ei_dH": False})
    assert a == recommend(B, SPEC, *_history(), np.random.default_rng(0))


def test_options_object_and_dict_give_the_same_proposal() -> None:
    d = {"n_representers": 20, "n_candidates": 128, "n_local": 1, "source_rule": "dh"}
    p1 = propose("mfes", B, COSTS, SPEC, *_history(), np.random.default_rng(3), d)
    p2 = propose("mfes", B, COSTS, SPEC, *_history(), np.random.default_rng(3), MFESOptions(**d))
    assert np.array_equal(p1.x, p2.x) and p1.source == p2.source
    with pytest.raises(ConfigError, match="takes MFESOptions"):
        propose("mfes", B, COSTS, SPEC, *_history(), np.random.default_rng(3), EIOptions())


def test_the_method_constructors_take_their_options() -> None:
    for name, cls in METHOD_CLASSES.items():
        m = cls()
        assert type(m.options) is OPTION_CLASSES[name] and m.options == OPTION_CLASSES[name]()
    assert METHOD_CLASSES["mfes"]({"sources": ["sim"]}).options.sources == ("sim",)


def test_defaults_live_in_the_signature_and_are_frozen() -> None:
    o = options_for("mfes")
    assert (o.n_representers, o.n_w, o.n_candidates, o.n_local, o.local_maxiter) == (50, 32, 512, 3, 15)
    assert (o.p_fall_real, o.p_safe, o.p_fall_recommend, o.p_probe_fall) == (0.05, 0.5, 0.05, 0.1)
    assert o.fall_model == FallSpec() and o.source_rule == "threshold" and o.transform == "identity"
    assert RandomOptions().rho == 0.125 and EIOptions().ei_dH is True
    with pytest.raises(dataclasses.FrozenInstanceError):
        o.n_w = 3  # type: ignore[misc]
    assert options_for("mfes", {"fall_model": {"fit": True}}).fall_model == FallSpec(fit=True)
    assert ModelOptions(n_w=8.0).n_w == 8 and type(ModelOptions(n_w=8.0).n_w) is int


def test_method_settings_keeps_unknown_keys_and_drops_other_methods() -> None:
    stored = {"source_rule": "threshold", "transform": "log", "p_fall_real": 0.05, "rho": 0.125, "typo": 1}
    assert method_settings("random", stored) == {"rho": 0.125, "typo": 1}
    assert method_settings("es", stored) == {"transform": "log", "p_fall_real": 0.05, "typo": 1}


def test_study_create_refuses_a_bad_option_and_keeps_its_own_keys(tmp_path) -> None:
    with pytest.raises(StudyInputError, match="n_representer.*did you mean 'n_representers'"):
        Study.create(tmp_path / "a.db", {"x": (0.0, 1.0)}, COSTS, options={"n_representer": 5})
    assert not (tmp_path / "a.db").exists()
    s = Study.create(tmp_path / "b.db", {"x": (0.0, 1.0)}, COSTS, method="es",
                     options={"falls": "constraint", "config": {"name": "x"}, "penalty": {}, "source_rule": "dh",
                              "n_candidates": 64})
    assert s.method_options == options_for("es", {"n_candidates": 64})
    s.close()


def test_the_config_key_p_safe_reaches_the_method(tmp_path) -> None:
    from pathlib import Path

    from mfgait.experiment.config import SafetyConfig, load_config
    from mfgait.experiment.study_setup import study_options
    from mfgait.study.settings import method_options

    assert SafetyConfig().p_safe == ModelOptions().p_safe  # one default: the config takes the methods'
    example = Path(__file__).resolve().parents[1] / "examples" / "foot2d.toml"
    assert "p_safe" not in study_options(load_config(example, use_calibration=False), "mfes")
    cfg = load_config(example, use_calibration=False, overrides=["safety.p_safe=0.3"])
    assert method_options("mfes", study_options(cfg, "mfes")).p_safe == 0.3
    with pytest.raises(ConfigError, match="p_safe"):
        load_config(example, use_calibration=False, overrides=["safety.p_safe=1.5"])
