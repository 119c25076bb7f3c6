"""Numerics of mfgait: kernels, multi-fidelity GP, Entropy Search, MF-ES, stopping, Random Search.

Only numpy and scipy are used here; no I/O, no simulator.
"""

from mfgait.bo.entropy_search import EntropySearch, sample_representers
from mfgait.bo.fall_model import FallData, FallGP, FallSpec
from mfgait.bo.gp import MultiFidelityGP, robust_cholesky
from mfgait.bo.hyperfit import fit_map
from mfgait.bo.kernels import RQ, SE, Matern52, MultiFidelityKernel
from mfgait.bo.pmin import JointMin, joint_min, pmin_monte_carlo
from mfgait.bo.propose import METHODS, SOURCES, ModelSpec, Proposal, propose, recommend
from mfgait.bo.random_search import random_search_step
from mfgait.bo.stopping import StopRule, kld_filter, kld_filter_update

__all__ = [
    "SE",
    "RQ",
    "Matern52",
    "MultiFidelityKernel",
    "MultiFidelityGP",
    "robust_cholesky",
    "fit_map",
    "FallData",
    "FallGP",
    "FallSpec",
    "EntropySearch",
    "sample_representers",
    "JointMin",
    "joint_min",
    "pmin_monte_carlo",
    "METHODS",
    "SOURCES",
    "ModelSpec",
    "Proposal",
    "propose",
    "recommend",
    "random_search_step",
    "StopRule",
    "kld_filter",
    "kld_filter_update",
]
