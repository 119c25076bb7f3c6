"""Numerics of mfgait: kernels, multi-fidelity GP, Entropy Search, MF-ES, stopping, Random Search.

Only numpy and scipy are used here; no I/O, no simulator.

The names below are loaded on first use (PEP 562 ``__getattr__``, as ``mfgait`` itself): ``import
mfgait.bo.choices`` (the lists of choices, e.g. for the config reader) costs nothing, and ``from mfgait.bo
import propose`` imports only what ``propose`` needs.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

#: public name -> the submodule that defines it
_HOME = {
    "EntropySearch": "entropy_search",
    "sample_representers": "entropy_search",
    "FallData": "fall_model",
    "FallGP": "fall_model",
    "FallSpec": "fall_model",
    "MultiFidelityGP": "gp",
    "robust_cholesky": "gp",
    "fit_map": "hyperfit",
    "RQ": "kernels",
    "SE": "kernels",
    "Matern52": "kernels",
    "MultiFidelityKernel": "kernels",
    "KERNELS": "choices",
    "METHODS": "choices",
    "SOURCES": "choices",
    "TRANSFORMS": "choices",
    "SOURCE_RULES": "choices",
    "MEASURES": "choices",
    "W_RULES": "choices",
    "DH_METHODS": "choices",
    "FALL_LINKS": "choices",
    "MethodOptions": "options",
    "ModelOptions": "options",
    "MFESOptions": "options",
    "ESOptions": "options",
    "EIOptions": "options",
    "RandomOptions": "options",
    "options_for": "options",
    "JointMin": "pmin",
    "joint_min": "pmin",
    "pmin_monte_carlo": "pmin",
    "ModelSpec": "spec",
    "Proposal": "methods",
    "propose": "propose",
    "recommend": "propose",
    "random_search_step": "random_search",
    "StopRule": "stopping",
    "kld_filter": "stopping",
    "kld_filter_update": "stopping",
}

__all__ = [
    "DH_METHODS",
    "EIOptions",
    "ESOptions",
    "EntropySearch",
    "FALL_LINKS",
    "FallData",
    "FallGP",
    "FallSpec",
    "JointMin",
    "KERNELS",
    "MEASURES",
    "METHODS",
    "MFESOptions",
    "Matern52",
    "MethodOptions",
    "ModelOptions",
    "ModelSpec",
    "MultiFidelityGP",
    "MultiFidelityKernel",
    "Proposal",
    "RQ",
    "RandomOptions",
    "SE",
    "SOURCES",
    "SOURCE_RULES",
    "StopRule",
    "TRANSFORMS",
    "W_RULES",
    "fit_map",
    "joint_min",
    "kld_filter",
    "kld_filter_update",
    "options_for",
    "pmin_monte_carlo",
    "propose",
    "random_search_step",
    "recommend",
    "robust_cholesky",
    "sample_representers",
]

if TYPE_CHECKING:  # for type checkers and IDEs; at run time the names are loaded lazily below
    from mfgait.bo.choices import (
        DH_METHODS,
        FALL_LINKS,
        KERNELS,
        MEASURES,
        METHODS,
        SOURCE_RULES,
        SOURCES,
        TRANSFORMS,
        W_RULES,
    )
    from mfgait.bo.entropy_search import EntropySearch, sample_representers
    from mfgait.bo.fall_model import FallData, FallGP, FallSpec
    from mfgait.bo.gp import MultiFidelityGP, robust_cholesky
    from mfgait.bo.hyperfit import fit_map
    from mfgait.bo.kernels import RQ, SE, Matern52, MultiFidelityKernel
    from mfgait.bo.methods import Proposal
    from mfgait.bo.options import (
        EIOptions,
        ESOptions,
        MethodOptions,
        MFESOptions,
        ModelOptions,
        RandomOptions,
        options_for,
    )
    from mfgait.bo.pmin import JointMin, joint_min, pmin_monte_carlo
    from mfgait.bo.propose import propose, recommend
    from mfgait.bo.random_search import random_search_step
    from mfgait.bo.spec import ModelSpec
    from mfgait.bo.stopping import StopRule, kld_filter, kld_filter_update


def __getattr__(name: str) -> Any:
    home = _HOME.get(name)
    if home is None:
        raise AttributeError(f"module 'mfgait.bo' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"mfgait.bo.{home}"), name)
    globals()[name] = value  # once loaded, an ordinary module attribute
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_HOME))
