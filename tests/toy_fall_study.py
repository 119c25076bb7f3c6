"""Helper for the fall-model tests: a toy study (toy runner; the simulation falls beyond |x| = 3.2, the proxy
robot beyond 3.0) learned through ``mfgait.experiment.learn.learn`` with the given ``[safety]`` options."""

from __future__ import annotations

import io
from pathlib import Path

from mfgait.experiment.config import parse_config
from mfgait.experiment.learn import learn


def learn_toy_fall_study(tmp_path: Path, *, max_real: int, safety: dict, out: io.StringIO | None = None,
                         method: str = "mfes", real_fall_norm: float = 3.0):
    """Learn the toy fall study into ``tmp_path / "toy.db"`` (30 iterations at most, ``max_real`` real trials)
    and return learn's summary; its progress lines go to ``out``; ``method``: the learner's (default MF-ES);
    ``real_fall_norm``: the proxy robot falls beyond this gain norm."""
    data = {
        "experiment": {"name": "toy", "plane": "sagittal", "seed": 1},
        "parameters": {"FootAngleY.P": [0.0, 4.0], "FootAngleY.D": [0.0, 4.0]},
        "sim": {"trials": 3, "workers": 1, "runner": "mfgait.experiment.toy:toy_runner",
                "world": {"fall_norm": 3.2}},
        "real": {"backend": "proxy", "world": {"fall_norm": real_fall_norm}},
        "sources": {"sim": 1.0, "real": 3.0},
        "cost": {"s": 7.5, "gamma": 6.0, "lambda": 0.75, "psi_j": 25.0},
        "model": {"mu_sim": 30.0, "mu_eps": -10.0, "s_tot": 10.0, "kappa": 0.6},
        "stop": {"eps_kld": "none", "max_iter": 30, "max_real": max_real},
        "safety": safety,
    }
    return learn(parse_config(data, tmp_path / "toy.toml"), tmp_path / "toy.db", method,
                 out=io.StringIO() if out is None else out)
