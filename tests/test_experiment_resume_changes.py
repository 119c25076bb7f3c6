"""Resuming a study with a changed seed, world, runner or source cost is refused, naming the key."""

from __future__ import annotations

import pytest

from mfgait.errors import ConfigError
from mfgait.experiment.config import load_config
from mfgait.experiment.learn import open_study

BASE = """
[experiment]
name = "resume-check"
seed = 2

[parameters]
"FootAngleY.P" = [0.0, 4.0]
"FootAngleY.D" = [0.0, 4.0]

[sim]
trials = 2
runner = "mfgait.experiment.toy:toy_runner"
world = { noise = 0.2 }

[real]
backend = "proxy"
world = { noise = 0.5 }

[sources]
sim = 1.0
real = 10.0
"""


def _cfg(tmp_path, text, name="c.toml"):
    p = tmp_path / name
    p.write_text(text)
    return load_config(p, use_calibration=False)


@pytest.mark.parametrize("old, new, key", [
    ("seed = 2", "seed = 3", "[experiment] seed"),
    ("world = { noise = 0.2 }", "world = { noise = 0.3 }", "[sim] world"),
    ("world = { noise = 0.5 }", "world = { noise = 0.9 }", "[real] world"),
    ('runner = "mfgait.experiment.toy:toy_runner"', 'runner = "mfgait.sim.runner:trial_function"', "[sim] runner"),
    ("real = 10.0", "real = 20.0", "[sources] real"),
    ("sim = 1.0", "sim = 2.0", "[sources] sim"),
])
def test_resume_with_a_changed_setting_is_refused(tmp_path, old, new, key):
    db = tmp_path / "s.db"
    study, created = open_study(_cfg(tmp_path, BASE), db, "mfes")
    assert created
    study.close()
    assert BASE.count(old) == 1
    changed = _cfg(tmp_path, BASE.replace(old, new), "changed.toml")
    with pytest.raises(ConfigError, match=key.replace("[", r"\[").replace("]", r"\]")):
        open_study(changed, db, "mfes")
    study, created = open_study(_cfg(tmp_path, BASE, "same.toml"), db, "mfes")  # the same setup resumes
    assert not created
    study.close()


def test_learn_on_a_read_only_study_is_a_clear_error(tmp_path, monkeypatch):
    import os

    from mfgait.errors import StorageError
    from mfgait.study import storage

    db = tmp_path / "s.db"
    study, _ = open_study(_cfg(tmp_path, BASE), db, "mfes")
    study.close()
    real_access = os.access
    monkeypatch.setattr(storage.os, "access",
                        lambda p, mode, **kw: False if mode & os.W_OK else real_access(p, mode, **kw))
    with pytest.raises(StorageError, match="cannot learn in this study: the study file is read-only"):
        open_study(_cfg(tmp_path, BASE, "same.toml"), db, "mfes")
