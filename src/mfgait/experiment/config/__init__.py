"""Experiment configuration files (TOML), loaded and validated.

A config names the gains to learn and their bounds, the two sources (simulation and the real robot
or its proxy), the cost (thesis Sec. 5.1), the GP hyperparameters (Sec. 5.2) and the stop rule
(Sec. 5.3). See ``docs/config.md`` for every key. Every problem found raises
:class:`mfgait.errors.ConfigError` with the file, the key and the offending value.

One module per section, each holding the section's dataclass (its defaults are the parser's) and its parser:
:mod:`~.experiment`, :mod:`~.parameters` (and ``[fixed_gains]``), :mod:`~.sim`, :mod:`~.real`,
:mod:`~.sources`, :mod:`~.cost`, :mod:`~.model`, :mod:`~.stop`, :mod:`~.safety`, :mod:`~.calibration`
(``[calibrate]`` and the calibration file), :mod:`~.protocol` (disturbances drawn per trial).
:mod:`~.table` reads one TOML table, :mod:`~.overrides` applies
``--set``, :mod:`~.worlds` and :mod:`~.robots` hand worlds and robots to :mod:`mfgait.sim.checks`;
:mod:`~.document` puts the sections together.

Calibration (``mfgait calibrate``) writes a second file next to the config,
``<config>.calibration.toml``, holding a ``[model]`` table and ``[cost] default_cost`` (the measured real
cost of the default gains, which scales the penalty's s and psi_J); :func:`load_config` merges it over the
config's own values unless told not to.
"""

from mfgait.experiment.config.calibration import CALIBRATION_KEYS, CalibrateConfig, calibration_path_for
from mfgait.experiment.config.cost import (
    FALL_MODES,
    PSI_J_RATIO,
    S_RATIO,
    THESIS_DEFAULT_COST,
    CostConfig,
    scale_penalty,
)
from mfgait.experiment.config.document import SECTIONS, ExperimentConfig, load_config, parse_config
from mfgait.experiment.config.experiment import CONFIG_METHODS, PLANES, ExperimentSection
from mfgait.experiment.config.model import KERNELS, MODEL_PRIORS, TRANSFORMS, ModelConfig
from mfgait.experiment.config.overrides import apply_overrides
from mfgait.experiment.config.parameters import Parameter
from mfgait.experiment.config.protocol import ProtocolConfig
from mfgait.experiment.config.real import BACKENDS, RealConfig
from mfgait.experiment.config.robots import check_world_robots, set_robot
from mfgait.experiment.config.safety import SafetyConfig
from mfgait.experiment.config.sim import AVERAGES, DEFAULT_PROBE, EXECUTORS, SimConfig
from mfgait.experiment.config.sources import SOURCE_RULES, SourcesConfig
from mfgait.experiment.config.stop import KLD_FILTERS, StopConfig

__all__ = [
    "AVERAGES", "BACKENDS", "CALIBRATION_KEYS", "CONFIG_METHODS", "DEFAULT_PROBE", "EXECUTORS", "FALL_MODES", "KERNELS",
    "KLD_FILTERS", "MODEL_PRIORS", "PLANES", "PSI_J_RATIO", "SECTIONS", "SOURCE_RULES", "S_RATIO",
    "THESIS_DEFAULT_COST", "TRANSFORMS",
    "CalibrateConfig", "CostConfig", "ExperimentConfig", "ExperimentSection", "ModelConfig", "Parameter",
    "ProtocolConfig",
    "RealConfig", "SafetyConfig", "SimConfig", "SourcesConfig", "StopConfig",
    "apply_overrides", "calibration_path_for", "check_world_robots", "load_config", "parse_config",
    "scale_penalty", "set_robot",
]
