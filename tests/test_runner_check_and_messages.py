"""A runner that cannot be a trial-function factory is refused before anything is created; small
messages."""

from __future__ import annotations

import io
import re
from pathlib import Path

import pytest

from mfgait.cli import main
from mfgait.errors import ConfigError
from mfgait.experiment.config import parse_config
from mfgait.experiment.learn import learn
from mfgait.robot.outcome import build_trial_function, load_factory

ROOT = Path(__file__).resolve().parents[1]

CONFIG = """
[experiment]
name = "r"
[parameters]
"FootAngleY.P" = [0.0, 2.0]
[sim]
runner = "{runner}"
workers = {workers}
trials = 2
[stop]
eps_kld = "none"
max_iter = 1
max_real = 1
[sources]
sim = 1.0
real = 3.0
"""


@pytest.mark.parametrize("runner", ["os:system", "math:pi", "json:dumps"])
def test_a_runner_that_is_no_factory_is_refused_before_the_study_is_created(tmp_path, capsys, runner):
    cfg = tmp_path / "r.toml"
    cfg.write_text(CONFIG.format(runner=runner, workers=1))
    db = tmp_path / "r.db"
    assert main(["learn", str(cfg), "--study", str(db)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"[sim] runner = {runner!r}" in err
    assert not db.exists()


def test_the_signature_is_named_in_the_message():
    with pytest.raises(ConfigError, match=r"system\(command\) is not a runner factory; one is called as"):
        load_factory("os:system")
    assert callable(load_factory("mfgait.experiment.toy:toy_runner"))


def test_a_factory_returning_no_function_is_a_config_error():
    with pytest.raises(ConfigError, match="the factory returned a dict, not a trial function"):
        build_trial_function("builtins:dict", "sim", {}, {}, "sagittal")


def test_the_header_says_where_the_trials_run_in_good_english(tmp_path):
    data = {
        "experiment": {"name": "h"},
        "parameters": {"FootAngleY.P": [0.0, 2.0]},
        "sim": {"runner": "mfgait.experiment.toy:toy_runner", "trials": 2},
        "sources": {"sim": 1.0, "real": 3.0},
        "real": {"backend": "proxy"},
        "stop": {"eps_kld": "none", "max_iter": 1, "max_real": 1},
    }
    cfg = parse_config(data, tmp_path / "h.toml")
    for workers, where in ((1, "trials in this process;"), (2, "trials on 2 worker processes;")):
        out = io.StringIO()
        learn(cfg, tmp_path / f"h{workers}.db", workers=workers, out=out)
        header = out.getvalue().splitlines()[1]
        assert where in header and "1 workers" not in header


def test_bench_with_zero_seeds_is_an_error(capsys):
    assert main(["bench", "--seeds", "0", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "--seeds 0" in err and "at least 1" in err


def test_docs_named_in_the_sources_exist():
    named = set()
    for path in (ROOT / "src").rglob("*.py"):
        named |= set(re.findall(r"docs/[\w./-]+\.md", path.read_text()))
    assert named, "no docs/*.md named in the sources?"
    missing = sorted(n for n in named if not (ROOT / n).is_file())
    assert not missing, f"the sources refer to missing docs: {missing}"
