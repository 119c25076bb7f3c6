"""The checks of a new study's settings (``Study.create``): parameters and bounds, sources and their costs,
the GP hyperparameters, the method's options. Each refusal is a :class:`~mfgait.study.trial.StudyInputError`
naming the setting and the value, raised before the study file is made.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from typing import Any

import numpy as np

from mfgait.bo import SOURCES, ModelSpec
from mfgait.bo.kernels import KERNELS, make_kernel
from mfgait.bo.options import MethodOptions, ModelOptions, method_settings, options_for, recommend_options
from mfgait.bo.spec import AUTO_KERNEL
from mfgait.study.trial import StudyInputError

#: what a study keeps in its ``options`` that is not a setting of its method: the experiment config, the
#: penalty, the fall mode, a real evaluation's setup (``mfgait.report.eval_real``) and the protocol whose
#: disturbance classes the cost model takes as an input (``mfgait.study.history.offsets_protocol``)
STUDY_KEYS = ("config", "penalty", "falls", "evaluation", "disturbance_class")


def method_entries(method: str, options: Mapping[str, Any]) -> dict[str, Any]:
    """The method settings among a study's options: without ``STUDY_KEYS`` and other methods' settings
    (:func:`mfgait.bo.options.method_settings`)."""
    return method_settings(method, {k: v for k, v in options.items() if k not in STUDY_KEYS})


def method_options(method: str, options: Mapping[str, Any], **extra: Any) -> MethodOptions:
    """The method's validated options object from a study's options (``extra``: call-time settings such as
    ``sources``); an unknown key or a bad value is a :class:`StudyInputError` naming it."""
    try:
        return options_for(method, {**method_entries(method, options), **extra})
    except ValueError as exc:
        raise StudyInputError(f"study options: {exc}") from exc


def model_options(method: str, options: Mapping[str, Any]) -> ModelOptions:
    """The cost and fall models' settings: the method's for a GP method; for Random Search, which has no
    model of its own, the model settings stored with it (for the report's and the dashboard's views)."""
    opts = method_options(method, options)
    if isinstance(opts, ModelOptions):
        return opts
    names = set(ModelOptions.__dataclass_fields__)
    return recommend_options({k: v for k, v in options.items() if k in names})


def validate_params(params: Any) -> list[tuple[str, float, float]]:
    if isinstance(params, Mapping):
        items = list(params.items())
    else:
        try:
            items = [(p[0], (p[1], p[2])) if len(p) == 3 else (p[0], p[1]) for p in params]
        except (TypeError, IndexError) as exc:
            raise StudyInputError(f"study params must be a mapping name -> (low, high), got {params!r}") from exc
    if not items:
        raise StudyInputError("study params: at least one parameter is needed")
    out: list[tuple[str, float, float]] = []
    seen: set[str] = set()
    for name, rng in items:
        if not isinstance(name, str) or not name:
            raise StudyInputError(f"study params: parameter names must be non-empty strings, got {name!r}")
        if name in seen:
            raise StudyInputError(f"study params: duplicate parameter name {name!r}")
        seen.add(name)
        try:
            low, high = (float(v) for v in rng)
        except (TypeError, ValueError) as exc:
            raise StudyInputError(f"study params: {name!r} needs (low, high), got {rng!r}") from exc
        if not (math.isfinite(low) and math.isfinite(high) and low < high):
            raise StudyInputError(f"study params: {name!r} needs finite low < high, got ({low}, {high})")
        if not math.isfinite(high - low):
            raise StudyInputError(f"study params: {name!r}: the width of ({low}, {high}) overflows a float")
        out.append((name, low, high))
    return out


def validate_model(spec: ModelSpec, d: int) -> None:
    """Refuse hyperparameters no GP can use (else every ``ask`` fails later with a bare ValueError)."""
    try:
        make_kernel(str(spec.resolved_kernel()), np.ones(d), 1.0, 0.25)
    except (ValueError, AttributeError) as exc:
        raise StudyInputError(f"study model: kernel {spec.kernel!r} is unknown; choose one of "
                              f"{', '.join((*KERNELS, AUTO_KERNEL))}") from exc

    def number(field: str, v: Any, positive: bool) -> None:
        ok = not isinstance(v, bool) and isinstance(v, numbers.Real) and math.isfinite(float(v))
        if not ok or (float(v) <= 0 if positive else float(v) < 0):
            need = "> 0" if positive else ">= 0"
            raise StudyInputError(f"study model: {field} must be a finite number {need}, got {v!r}")

    if spec.lengthscales is not None:
        ls = spec.lengthscales if isinstance(spec.lengthscales, list | tuple) else [spec.lengthscales]
        for i, v in enumerate(ls):
            number(f"lengthscales[{i}]", v, True)
    number("alpha", spec.alpha, True)
    for field in ("std_sim", "std_err", "noise_sim", "noise_real"):
        number(field, getattr(spec, field), False)
    for field in ("mean_sim", "mean_err"):
        v = getattr(spec, field)
        if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(float(v)):
            raise StudyInputError(f"study model: {field} must be a finite number, got {v!r}")
    if not isinstance(spec.fit, bool):
        raise StudyInputError(f"study model: fit must be true or false, got {spec.fit!r}")


def validate_sources(sources: Any) -> dict[str, float]:
    if not isinstance(sources, Mapping) or not sources:
        raise StudyInputError(f"study sources must be a mapping source -> cost, e.g. {{'sim': 1, 'real': 3}}, "
                              f"got {sources!r}")
    out: dict[str, float] = {}
    for src in SOURCES:  # canonical order
        if src not in sources:
            continue
        cost = sources[src]
        if isinstance(cost, bool) or not isinstance(cost, numbers.Real) or not (
            math.isfinite(float(cost)) and float(cost) > 0
        ):
            raise StudyInputError(f"study sources: cost of {src!r} must be a finite number > 0, got {cost!r}")
        out[src] = float(cost)
    unknown = [s for s in sources if s not in SOURCES]
    if unknown:
        raise StudyInputError(f"study sources: unknown source {unknown[0]!r}; sources are {', '.join(SOURCES)}")
    if "real" not in out:
        raise StudyInputError("study sources: the 'real' source (the target) is required")
    return out
