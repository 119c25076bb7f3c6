"""The check of a user-given point (``Study.ask(params=...)``, ``enqueue``, ``add_trial``): a known source, every
parameter named once, a finite number within its bounds. A bad point is a :class:`StudyInputError` naming the
study file, the parameter and the value; nothing is stored."""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, Sequence
from typing import Any

from mfgait.study.trial import StudyInputError


def checked_point(where: str, params: Any, source: Any, sources: Sequence[str],
                  bounds: Sequence[tuple[str, float, float]]) -> tuple[dict[str, float], str]:
    """``(params as floats, source)`` for a study at ``where`` with these ``sources`` and ``(name, low, high)``
    parameter ``bounds``, or StudyInputError."""
    if not isinstance(source, str) or source not in sources:
        raise StudyInputError(f"{where}: unknown source {source!r}; this study's sources are {', '.join(sources)}")
    if not isinstance(params, Mapping):
        raise StudyInputError(f"{where}: params must be a mapping name -> value, got {params!r}")
    names = [n for n, _, _ in bounds]
    unknown = [k for k in params if k not in names]
    if unknown:
        raise StudyInputError(f"{where}: unknown parameter {unknown[0]!r}; parameters are {', '.join(names)}")
    missing = [n for n in names if n not in params]
    if missing:
        raise StudyInputError(f"{where}: parameter {missing[0]!r} is missing")
    out: dict[str, float] = {}
    for n, lo, hi in bounds:
        v = params[n]
        if isinstance(v, bool) or not isinstance(v, numbers.Real):
            raise StudyInputError(f"{where}: parameter {n!r} must be a number, got {v!r}")
        fv = float(v)
        if not math.isfinite(fv) or not lo <= fv <= hi:
            raise StudyInputError(f"{where}: parameter {n!r} = {fv!r} is outside its bounds [{lo}, {hi}]")
        out[n] = fv
    return out, source
