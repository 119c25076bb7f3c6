"""``[experiment]``: the study's name, the plane whose gains are learned, the seed and the method."""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mfgait.experiment.config.table import Table

#: the plane of an experiment -> the plane letter of its gains (X lateral, Y sagittal: mfgait.gait.feedback)
PLANES = {"sagittal": "Y", "lateral": "X"}
#: the methods of mfgait.bo.METHODS a config may choose (expected improvement is a benchmark baseline only)
CONFIG_METHODS = ("mfes", "random", "es")


@dataclass
class ExperimentSection:
    """[experiment]: ``name`` (None: the config file's stem), ``plane``, ``seed``, ``method``."""

    name: str | None = None
    plane: str = "sagittal"
    seed: int = 0
    method: str = "mfes"


def parse_experiment(data: Any, path: Path) -> ExperimentSection:
    d = ExperimentSection()
    ex = Table(path, "experiment", data)
    name = ex.string("name", d.name if d.name is not None else path.stem)
    if not name or not re.match(r"^[A-Za-z0-9_.-]+$", name):
        raise ex.error("name", name, "use letters, digits, '_', '-' or '.' only")
    section = ExperimentSection(name=name, plane=ex.string("plane", d.plane, tuple(PLANES)),
                                seed=ex.integer("seed", d.seed), method=ex.string("method", d.method, CONFIG_METHODS))
    ex.finish()
    return section
