"""The operator's path through the public commands: `mfgait learn` with the operator console (scripted console
input) or the command backend (a fake robot script), then `mfgait evaluate` and `mfgait report`."""

from __future__ import annotations

import math

import pytest

from mfgait.study import Study
from operator_path import run_cli, write_config


def nu(p, d, s=7.5, gamma=6.0, lam=0.75, theta_max=(4.0, 4.0)):
    """Eq. (5.6), written out."""
    return s / (1.0 + math.exp(-gamma * (math.hypot(p, d) - lam * math.hypot(*theta_max))))


@pytest.mark.parametrize("falls", ["constraint", "clip"])
def test_the_confirmed_value_is_the_stored_value(tmp_path, capsys, falls):
    cfg = write_config(tmp_path / "toy.toml", cost={"falls": falls}, stop={"max_iter": 1, "max_real": 1})
    db = tmp_path / "s.db"
    code, out, _ = run_cli(["learn", cfg, "--study", db, "--method", "random"], "\n60\n\n", capsys)
    assert code == 0, out
    with Study.load(db) as s:
        t = s.trials[0]
    total = 60.0 + nu(*t.params.values())
    prompt = next(line for line in out.splitlines() if "Store cost" in line)
    if falls == "clip":  # J_max (5.11) = 30 - 10 + 25
        assert t.value == pytest.approx(45.0) and t.user_attrs["clipped"] is True
        assert f"= {total:.4g}, clipped to J_max = 45?" in prompt
    else:  # a walked trial's cost is not clipped with the fall constraint: shown as stored
        assert t.value == pytest.approx(total, rel=1e-12) and t.user_attrs["clipped"] is False
        assert "clipped to" not in prompt and f"= {t.value:.4g} (above J_max = 45; not clipped" in prompt
