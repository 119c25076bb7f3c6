"""Experiment config validation: every error names the file, the key and the value."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from mfgait.errors import ConfigError, MfgaitError
from mfgait.experiment.config import calibration_path_for, load_config

BASE = """
[experiment]
name = "t"
plane = "sagittal"
seed = 3

[parameters]
"FootAngleY.P" = [0.0, 4.0]
"FootAngleY.D" = { bounds = [0.0, 2.0], default = 0.5 }

[fixed_gains]
"ArmAngleY.P" = 1.5

[sim]
trials = 4
average = "median"
workers = 1

[real]
backend = "proxy"

[sources]
sim = 1.0
real = 8.0

[cost]
s = 7.5
gamma = 6.0
lambda = 0.75
psi_j = 25.0

[model]
s_tot = 10.0
kappa = 0.6

[stop]
eps_kld = 0.01
max_iter = 40
max_real = 20
"""


def write(tmp_path: Path, text: str, name: str = "exp.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def replace(text: str, old: str, new: str) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


def test_valid_config_and_derived_values(tmp_path):
    cfg = load_config(write(tmp_path, BASE))
    assert cfg.names == ["FootAngleY.P", "FootAngleY.D"]
    assert cfg.bounds == [(0.0, 4.0), (0.0, 2.0)]
    assert cfg.parameters[1].default == 0.5
    assert cfg.theta_max == [4.0, 2.0]  # default: the upper bounds
    assert cfg.lengthscales == [0.5, 0.25]  # Sec. 5.2: theta_max / 8
    assert cfg.gains({"FootAngleY.P": 1.0, "FootAngleY.D": 0.2}) == {
        "ArmAngleY.P": 1.5, "FootAngleY.P": 1.0, "FootAngleY.D": 0.2}
    spec = cfg.model_spec()
    assert spec.std_sim == pytest.approx(6.0) and spec.std_err == pytest.approx(8.0)  # (5.13)
    assert cfg.stop_rule().max_real == 20
    assert cfg.sim.average == "median" and cfg.sim.trials == 4
    assert cfg.costs == {"sim": 1.0, "real": 8.0}


@pytest.mark.parametrize(
    "old,new,fragments",
    [
        # unknown key, in a section and at the top level
        ("trials = 4", "trials = 4\ntrails = 5", ["[sim] trails", "= 5", "unknown key"]),
        ("[sources]", "[sourcez]\nx = 1\n[sources]", ["unknown section [sourcez]"]),
        # wrong type
        ("trials = 4", 'trials = "four"', ["[sim] trials", "'four'", "integer"]),
        ("s = 7.5", 's = "big"', ["[cost] s", "'big'", "number"]),
        ("workers = 1", "workers = true", ["[sim] workers", "True", "integer"]),
        # bad bounds
        ('"FootAngleY.P" = [0.0, 4.0]', '"FootAngleY.P" = [4.0, 1.0]',
         ['"FootAngleY.P"', "[4.0, 1.0]", "low must be < high"]),
        ('"FootAngleY.P" = [0.0, 4.0]', '"FootAngleY.P" = [1.0, 1.0]', ["low must be < high"]),
        ('"FootAngleY.P" = [0.0, 4.0]', '"FootAngleY.P" = [0.0, inf]', ['"FootAngleY.P"', "inf", "finite"]),
        ('"FootAngleY.P" = [0.0, 4.0]', '"FootAngleY.P" = [0.0, nan]', ["nan", "finite"]),
        ('"FootAngleY.P" = [0.0, 4.0]', '"FootAngleY.P" = [0.0]', ["[0.0]", "[low, high]"]),
        ("default = 0.5", "default = 3.0", ['"FootAngleY.D".default', "3.0", "within the bounds"]),
        # missing source (section and key)
        ("sim = 1.0\nreal = 8.0", "sim = 1.0", ["[sources] real", "missing source cost"]),
        ("[sources]\nsim = 1.0\nreal = 8.0", "", ["missing section [sources]"]),
        ("real = 8.0", "real = 0.0", ["[sources] real", "0.0", "> 0"]),
        ("real = 8.0", 'real = 8.0\nrule = "ucb"', ["[sources] rule", "'ucb'", "dh, threshold"]),
        # unknown gain name, and a gain of the other plane
        ('"FootAngleY.P" = [0.0, 4.0]', '"FootAngelY.P" = [0.0, 4.0]', ['"FootAngelY.P"', "unknown gain name"]),
        ('"ArmAngleY.P" = 1.5', '"ArmAngleY.Q" = 1.5', ["[fixed_gains]", '"ArmAngleY.Q"', "unknown gain name"]),
        ('"FootAngleY.P" = [0.0, 4.0]', '"FootAngleX.P" = [0.0, 4.0]', ["FootAngleX.P", "lateral plane"]),
        ('"ArmAngleY.P" = 1.5', '"FootAngleY.P" = 1.5', ["[fixed_gains]", "also a learned parameter"]),
        # bad choice values
        ('plane = "sagittal"', 'plane = "frontal"', ["[experiment] plane", "'frontal'", "sagittal, lateral"]),
        ('average = "median"', 'average = "mode"', ["[sim] average", "'mode'", "mean, median"]),
        ('backend = "proxy"', 'backend = "robot"', ["[real] backend", "'robot'", "proxy, operator, command"]),
        ('backend = "proxy"', 'backend = "command"', ["[real] command", "missing"]),
        ('name = "t"', 'name = "t"\nmethod = "ei"', ["[experiment] method", "'ei'", "mfes, random"]),
        ("kappa = 0.6", 'kappa = 0.6\nkernel = "matern"', ["[model] kernel", "'matern'"]),
        ("kappa = 0.6", "kappa = 1.5", ["[model] kappa", "1.5", "[0, 1]"]),
        ("lambda = 0.75", "lambda = 2.0", ["[cost] lambda", "2.0"]),
        ("s_tot = 10.0", "s_tot = -1.0", ["[model] s_tot", "-1.0", "> 0"]),
        ("kappa = 0.6", 'kappa = 0.6\nfit = "yes"', ["[model] fit", "'yes'", "true or false"]),
        ("s_tot = 10.0", "s_tot = 10.0\nlengthscales = [1.0]", ["[model] lengthscales", "expected 2 values"]),
        # bad budgets
        ("max_real = 20", "max_real = 0", ["[stop] max_real", "0", ">= 1"]),
        ("max_real = 20", "max_real = 50", ["[stop] max_real", "50", "exceeds max_iter = 40"]),
        ("max_iter = 40", "max_iter = 4.5", ["[stop] max_iter", "4.5", "integer"]),
        ("eps_kld = 0.01", "eps_kld = -0.01", ["[stop] eps_kld", "-0.01", "> 0"]),
        ("eps_kld = 0.01", "eps_kld = 0.01\nv = 1.0", ["[stop] v", "1.0", "(0, 1)"]),
        ("trials = 4", "trials = 0", ["[sim] trials", "0", ">= 1"]),
        ("psi_j = 25.0", "psi_j = nan", ["[cost] psi_j", "nan", "finite"]),
    ],
)
def test_each_bad_config_names_file_key_and_value(tmp_path, old, new, fragments):
    path = write(tmp_path, replace(BASE, old, new))
    with pytest.raises(ConfigError) as info:
        load_config(path)
    msg = str(info.value)
    assert str(path) in msg
    for frag in fragments:
        assert frag in msg, (frag, msg)
    assert isinstance(info.value, MfgaitError)


def test_no_stop_criterion_left_is_an_error(tmp_path):
    text = replace(BASE, "eps_kld = 0.01\nmax_iter = 40\nmax_real = 20",
                   'eps_kld = "none"\nmax_iter = "none"\nmax_real = "none"')
    with pytest.raises(ConfigError, match="no stop criterion"):
        load_config(write(tmp_path, text))


def test_missing_file_and_bad_toml(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_config(tmp_path / "nope.toml")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(write(tmp_path, "[experiment\nname = 1"))


def test_command_backend_accepts_string_or_list(tmp_path):
    text = replace(BASE, 'backend = "proxy"', 'backend = "command"\ncommand = "python robot.py --fast"')
    assert load_config(write(tmp_path, text)).real.command == ["python", "robot.py", "--fast"]
    text = replace(BASE, 'backend = "proxy"', 'backend = "command"\ncommand = ["run me", "{params}"]')
    assert load_config(write(tmp_path, text)).real.command == ["run me", "{params}"]


def test_calibration_file_is_merged_and_validated(tmp_path):
    path = write(tmp_path, BASE)
    cal = calibration_path_for(path)
    assert cal.name == "exp.calibration.toml"
    cal.write_text("[model]\nmu_sim = 30.5\nmu_eps = -4.0\nnoise_sim = 0.3\n\n[measured]\nsim = [1.0]\n")
    cfg = load_config(path)
    assert cfg.calibration_path == cal
    assert (cfg.model.mu_sim, cfg.model.mu_eps, cfg.model.noise_sim) == (30.5, -4.0, 0.3)
    assert cfg.model.s_tot == 10.0  # not in the calibration: the config's value
    assert load_config(path, use_calibration=False).model.mu_sim == 0.0
    cal.write_text("[model]\nmu_sim = nan\n")
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert str(cal) in str(info.value) and "mu_sim" in str(info.value)
    cal.write_text("[model]\nkappa = 0.1\n")
    with pytest.raises(ConfigError, match="kappa"):
        load_config(path)


def test_model_fit_flag_reaches_the_model_spec(tmp_path):
    base = load_config(write(tmp_path, BASE))
    spec = base.model_spec()
    assert base.model.s_tot_given  # BASE sets s_tot: "auto" centres the fit on the config's values
    assert spec.fit is True and spec.prior == "spec" and spec.std_sim == pytest.approx(0.6 * 10.0)
    no_scale = load_config(write(tmp_path, "\n".join(line for line in BASE.splitlines()
                                                      if not line.startswith("s_tot"))))
    spec = no_scale.model_spec()
    assert spec.fit is True and spec.prior == "data" and spec.lengthscales is None  # no scale given: data prior
    cfg = load_config(write(tmp_path, replace(BASE, "kappa = 0.6", "kappa = 0.6\nprior = \"data\"")))
    assert cfg.model_spec().prior == "data"
    cfg = load_config(write(tmp_path, replace(BASE, "kappa = 0.6", "kappa = 0.6\nfit = false")))
    assert cfg.model.fit is False and cfg.model_spec().fit is False  # the thesis's fixed values (5.13)
    assert cfg.model_spec().lengthscales == cfg.lengthscales
    cfg = load_config(write(tmp_path, replace(BASE, "kappa = 0.6", "kappa = 0.6\nprior = \"config\"")))
    assert cfg.model_spec().prior == "spec" and cfg.model_spec().std_sim == pytest.approx(0.6 * cfg.model.s_tot)
    with pytest.raises(ConfigError, match="prior"):
        load_config(write(tmp_path, replace(BASE, "kappa = 0.6", "kappa = 0.6\nprior = \"guess\"")))
    with pytest.raises(ConfigError, match="filter"):
        load_config(write(tmp_path, replace(BASE, "eps_kld = 0.01", "eps_kld = 0.01\nfilter = \"median\"")))
    lit = load_config(write(tmp_path, replace(BASE, "eps_kld = 0.01", "eps_kld = 0.01\nfilter = \"literal\"")))
    assert lit.stop_rule().filter == "literal"


def test_example_configs_are_valid():
    root = Path(__file__).resolve().parents[1] / "src" / "mfgait" / "examples"
    paths = sorted(root.glob("*.toml"))
    names = {p.stem for p in paths}
    assert {"arm2d", "foot2d", "gait4d"} <= names
    for p in paths:
        if p.name.endswith(".calibration.toml"):
            continue
        cfg = load_config(p)
        assert math.isfinite(cfg.cost.psi_j)
        if cfg.real.backend == "sim":  # a simulation-only run: no real experiments to budget
            assert cfg.method == "es"
            continue
        d = len(cfg.parameters)
        assert cfg.stop.max_real is not None and cfg.stop.max_real <= (25 if d == 2 else 30)


def test_config_kernels_are_the_optimizers_kernels() -> None:
    """The config's kernel names (kept apart so that parsing a config does not import mfgait.bo) are bo's."""
    from mfgait.bo.kernels import KERNELS as BO_KERNELS
    from mfgait.experiment.config import KERNELS

    assert KERNELS == BO_KERNELS


def test_set_overrides_values_nested_tables_and_strings(tmp_path):
    from mfgait.experiment.config import apply_overrides

    path = write(tmp_path, BASE)
    cfg = load_config(path, overrides=["safety.p_fall_real=0.01", "stop.max_real=5", "safety.fit_fall_model=true",
                                       "sim.world.friction=0.7", 'parameters."FootAngleY.P"=[0.0, 2.0]'])
    assert cfg.safety.p_fall_real == 0.01 and cfg.stop.max_real == 5 and cfg.safety.fit_fall_model is True
    assert cfg.sim.world == {"friction": 0.7} and list(cfg.bounds[0]) == [0.0, 2.0]
    assert load_config(path).safety.p_fall_real == 0.05  # the file itself is unchanged
    data = {"real": {"backend": "proxy"}}
    out = apply_overrides(data, ["real.backend=operator", 'experiment.name="x y"'])
    assert out == {"real": {"backend": "operator"}, "experiment": {"name": "x y"}}
    assert data == {"real": {"backend": "proxy"}}  # not changed in place


@pytest.mark.parametrize("item, match", [
    ("safety.p_fall_real", r"--set 'safety.p_fall_real': expected SECTION.KEY=VALUE"),
    ("p_fall_real=0.1", r"expected SECTION.KEY=VALUE"),
    ("experiment.name.first=1", r"'name' is a value in the config, not a table"),
])
def test_set_syntax_errors_name_the_argument(tmp_path, item, match):
    with pytest.raises(ConfigError, match=match):
        load_config(write(tmp_path, BASE), overrides=[item])


def test_set_values_are_validated_like_the_file(tmp_path):
    path = write(tmp_path, BASE)
    with pytest.raises(ConfigError, match=r"\[safety\] p_fall_real.*2"):
        load_config(path, overrides=["safety.p_fall_real=2"])
    with pytest.raises(ConfigError, match=r"nonesuch"):
        load_config(path, overrides=["safety.nonesuch=1"])


def test_learn_cli_set_reaches_the_study_and_bad_values_exit_2(tmp_path, capsys):
    from mfgait.cli import main
    from mfgait.study import Study

    text = replace(BASE, 'backend = "proxy"', 'backend = "proxy"\n')
    text = replace(text, "[sim]\n", '[sim]\nrunner = "mfgait.experiment.toy:toy_runner"\n')
    text = replace(replace(text, "max_iter = 40", "max_iter = 3"), "max_real = 20", "max_real = 2")
    path = write(tmp_path, text)
    db = tmp_path / "s.db"
    assert main(["learn", str(path), "--study", str(db), "--no-calibration", "--set", "stop.max_iter=2",
                 "--set", "stop.max_real=1", "--set", "safety.p_fall_real=0.02"]) == 0
    with Study.load(db) as st:
        assert len(st.complete_trials()) == 2 and st.options["p_fall_real"] == 0.02
        assert st.options["config"]["stop"]["max_iter"] == 2
    capsys.readouterr()
    assert main(["learn", str(path), "--study", str(tmp_path / "t.db"), "--set", "safety.p_fall_real=2"]) == 2
    err = capsys.readouterr().err
    assert "p_fall_real" in err and "Traceback" not in err
