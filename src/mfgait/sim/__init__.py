"""MuJoCo simulation of the robots (default: the igus Humanoid Open Platform): models, worlds, trial runner."""

import os
import sys

if sys.platform.startswith("linux"):  # headless rendering (EGL); must be set before mujoco is imported
    os.environ.setdefault("MUJOCO_GL", "egl")

_HOMES = {
    "CONTROL_DT": "mfgait.sim.runner",
    "DEFAULT_EXPECTED": "mfgait.sim.runner",
    "DEFAULT_GAINS": "mfgait.sim.runner",
    "SimRunner": "mfgait.sim.runner",
    "TrialResult": "mfgait.sim.runner",
    "run_trial": "mfgait.sim.runner",
    "summarize": "mfgait.sim.runner",
    "TrialConfig": "mfgait.sim.protocol",
    "PROXY_WORLD": "mfgait.sim.world",
    "SIM_WORLD": "mfgait.sim.world",
    "WORLDS": "mfgait.sim.world",
    "Obstacle": "mfgait.sim.world",
    "Push": "mfgait.sim.world",
    "WorldConfig": "mfgait.sim.world",
    "get_world": "mfgait.sim.world",
    "load_world_toml": "mfgait.sim.world",
}


def __getattr__(name: str):  # lazy, so that a light submodule (mfgait.sim.protocol) does not load MuJoCo
    if name in _HOMES:
        import importlib

        return getattr(importlib.import_module(_HOMES[name]), name)
    raise AttributeError(f"module 'mfgait.sim' has no attribute {name!r}")


__all__ = [
    "CONTROL_DT",
    "DEFAULT_EXPECTED",
    "DEFAULT_GAINS",
    "PROXY_WORLD",
    "SIM_WORLD",
    "WORLDS",
    "Obstacle",
    "Push",
    "SimRunner",
    "TrialConfig",
    "TrialResult",
    "WorldConfig",
    "get_world",
    "load_world_toml",
    "run_trial",
    "summarize",
]
