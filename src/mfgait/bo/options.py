"""The settings of each optimization method: one typed, validated, frozen object per method.

As BoTorch's acquisition functions and Optuna's samplers take their settings as constructor arguments,
each method of :mod:`mfgait.bo.methods` takes one of these objects; the default of every setting is in the
dataclass signature below and nowhere else. :func:`options_for` builds the object once, at the ``bo``
boundary (:func:`mfgait.bo.propose`, :func:`mfgait.bo.recommend`), from a JSON-able dict such as a
study's stored settings. An unknown or misspelt key, a setting of another method, or an invalid value is a
:class:`~mfgait.errors.ConfigError` that names the key (and the close match, for a misspelling).

- :class:`RandomOptions` (``random``, thesis Algorithm 1): ``rho``.
- :class:`ModelOptions`, shared by the GP methods and the recommendation: the cost transform, the
  Entropy Search and acquisition-optimizer sizes, and the fall constraint's thresholds
  (:mod:`mfgait.bo.safety`). :class:`ESOptions` (``es``) is exactly these.
- :class:`EIOptions` (``ei``): adds ``ei_dH``. :class:`MFESOptions` (``mfes``): adds ``source_rule`` and
  ``sources``.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields
from typing import Any

from mfgait.bo.choices import DH_METHODS, MEASURES, METHODS, SOURCE_RULES, SOURCES, TRANSFORMS, W_RULES
from mfgait.bo.fall_budget import BudgetState
from mfgait.bo.fall_spec import FallSpec
from mfgait.errors import ConfigError


def _check_int(key: str, v: Any, low: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int | float) or not float(v).is_integer() or v < low:
        raise ConfigError(f"option {key} must be an integer >= {low}, got {v!r}")
    return int(v)


def _check_prob(key: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not (0.0 < float(v) <= 1.0):
        raise ConfigError(f"option {key} must be a probability in (0, 1], got {v!r}")
    return float(v)


def _check_positive(key: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not (math.isfinite(v) and v > 0):
        raise ConfigError(f"option {key} must be a finite number > 0, got {v!r}")
    return float(v)


def _check_choice(key: str, v: Any, choices: tuple[str, ...]) -> str:
    if v not in choices:
        raise ConfigError(f"option {key} must be one of {list(choices)}, got {v!r}")
    return str(v)


def _check_bool(key: str, v: Any) -> bool:
    if not isinstance(v, bool):
        raise ConfigError(f"option {key} must be true or false, got {v!r}")
    return v


def _check_sources(key: str, v: Any) -> tuple[str, ...] | None:
    if v is None:
        return None
    if isinstance(v, str) or not isinstance(v, list | tuple) or any(s not in SOURCES for s in v):
        raise ConfigError(f"option {key} must be a list of sources from {list(SOURCES)}, got {v!r}")
    return tuple(str(s) for s in v)


def _check_fall_spec(key: str, v: Any) -> FallSpec:
    if isinstance(v, FallSpec):
        return v
    if v is not None and not isinstance(v, Mapping):
        raise ConfigError(f"option {key} must be a table of fall-model settings, got {v!r}")
    try:
        return FallSpec.from_options({"fall_model": dict(v or {})})
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"option {key}: {exc}") from exc


def _check_fall_budget(key: str, v: Any) -> float | BudgetState | None:
    if v is None or isinstance(v, BudgetState):
        return v
    if isinstance(v, Mapping) and set(v) == {"state"} and isinstance(v["state"], Mapping):
        try:
            return BudgetState.from_dict(dict(v["state"]))
        except (TypeError, ValueError, KeyError) as exc:
            raise ConfigError(f"option {key}: invalid budget state ({exc!r})") from exc
    if isinstance(v, bool) or not isinstance(v, int | float) or not (math.isfinite(v) and v > 0):
        raise ConfigError(f"option {key} must be a number > 0 (expected real falls) or {{'state': ...}}, got {v!r}")
    return float(v)


@dataclass(frozen=True)
class MethodOptions:
    """Settings every method has. ``blas_threads``: BLAS threads inside ``propose`` (small matrices:
    threads only add contention on a shared machine)."""

    blas_threads: int = 1


    def _checks(self) -> dict[str, Any]:
        return {"blas_threads": lambda k, v: _check_int(k, v, 1)}

    def __post_init__(self) -> None:
        for key, check in self._checks().items():
            object.__setattr__(self, key, check(key, getattr(self, key)))

    @classmethod
    def from_dict(cls, options: Mapping[str, Any] | None, method: str | None = None,
                  ignore: frozenset[str] = frozenset()) -> MethodOptions:
        """The options of ``options`` (missing keys take their defaults). A key that is not a field, unless
        in ``ignore``, is a :class:`ConfigError` naming it, the close match, or the method it belongs to."""
        d = dict(options or {})
        known = {f.name for f in fields(cls)}
        for key in d:
            if key in known or key in ignore:
                continue
            owners = [m for m in METHODS if key in _field_names(OPTION_CLASSES[m])]
            what = f"method {method!r}" if method else "the recommendation"
            if owners:
                raise ConfigError(f"option {key!r} is not a setting of {what} (it is one of {', '.join(owners)})")
            close = difflib.get_close_matches(str(key), sorted(known), n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ConfigError(f"unknown option {key!r} of {what}{hint} (known: {', '.join(sorted(known))})")
        return cls(**{k: v for k, v in d.items() if k in known})

    def to_dict(self) -> dict[str, Any]:
        """JSON-able: the fall model as its dict, ``sources`` as a list."""
        out = asdict(self)
        if isinstance(out.get("sources"), tuple):
            out["sources"] = list(out["sources"])
        return out


@dataclass(frozen=True)
class RandomOptions(MethodOptions):
    """Random Search (thesis Algorithm 1): ``rho``, the granularity as a fraction of each dimension's width
    (the thesis's 0.125)."""

    rho: float = 0.125


    def _checks(self) -> dict[str, Any]:
        return {**super()._checks(), "rho": _check_positive}


@dataclass(frozen=True)
class ModelOptions(MethodOptions):
    """Settings of the GP methods and the recommendation.

    Cost model: ``transform`` (``"identity"``, the thesis's GP of J, or ``"log"``, a GP of log J;
    :mod:`mfgait.bo.cost_transform`). Entropy Search (:mod:`mfgait.bo.entropy_search`): ``n_representers``
    representer points from the representer ``measure`` (``"ei"`` or ``"pi"``), ``n_w`` nodes of the
    ``w_rule`` (``"gauss-hermite"`` or ``"quantiles"``) for the fantasized observation, ``dH_method``
    (``"fixed_sites"`` or ``"taylor"``). Acquisition optimizer (:mod:`mfgait.bo.acq_opt`): ``n_candidates``
    Sobol points (shared by both sources, plus points near the representers and the best observations),
    ``n_local`` L-BFGS-B refinements of at most ``local_maxiter`` iterations each. Fall constraint
    (:mod:`mfgait.bo.safety`; only with fall data): real queries where ``P_real(fall) <= p_fall_real``,
    representers where ``<= p_safe``, the recommendation where ``<= p_fall_recommend``, and with probe data
    ``P_probe(fall) <= p_probe_fall``; ``fall_model``: the classifier's :class:`FallSpec`. ``fall_budget``
    (:mod:`mfgait.bo.fall_budget`): the study's budget of expected real falls (a number: the setting, no effect
    here) or, as the study passes it to a proposal, ``{"state": BudgetState.to_dict()}``: then the real-query
    threshold is the budget's limit, at most ``p_fall_real``.
    """

    transform: str = "identity"
    n_representers: int = 50
    n_w: int = 32
    w_rule: str = "gauss-hermite"
    measure: str = "ei"
    dH_method: str = "fixed_sites"
    n_candidates: int = 512
    n_local: int = 3
    local_maxiter: int = 15
    p_fall_real: float = 0.05
    p_safe: float = 0.5
    p_fall_recommend: float = 0.05
    p_probe_fall: float = 0.1
    fall_model: FallSpec = field(default_factory=FallSpec)
    fall_budget: float | BudgetState | None = None


    def _checks(self) -> dict[str, Any]:
        return {
            **super()._checks(),
            "transform": lambda k, v: _check_choice(k, v, TRANSFORMS),
            "n_representers": lambda k, v: _check_int(k, v, 1),
            "n_w": lambda k, v: _check_int(k, v, 1),
            "w_rule": lambda k, v: _check_choice(k, v, W_RULES),
            "measure": lambda k, v: _check_choice(k, v, MEASURES),
            "dH_method": lambda k, v: _check_choice(k, v, DH_METHODS),
            "n_candidates": lambda k, v: _check_int(k, v, 1),
            "n_local": lambda k, v: _check_int(k, v, 0),
            "local_maxiter": lambda k, v: _check_int(k, v, 1),
            "p_fall_real": _check_prob,
            "p_safe": _check_prob,
            "p_fall_recommend": _check_prob,
            "p_probe_fall": _check_prob,
            "fall_model": _check_fall_spec,
            "fall_budget": _check_fall_budget,
        }


@dataclass(frozen=True)
class ESOptions(ModelOptions):
    """Entropy Search on the real source (4.18): the settings of :class:`ModelOptions` and ``real_teach``
    (a real query where it teaches most, :meth:`mfgait.bo.methods.ModelMethod._teach`; default off, set with
    a fall budget)."""

    real_teach: bool = False

    def _checks(self) -> dict[str, Any]:
        return {**super()._checks(), "real_teach": _check_bool}


@dataclass(frozen=True)
class EIOptions(ModelOptions):
    """Expected Improvement: ``ei_dH`` (compute dH at the EI choice, for the KLD stop rule; default true)."""

    ei_dH: bool = True


    def _checks(self) -> dict[str, Any]:
        return {**super()._checks(), "ei_dH": _check_bool}


@dataclass(frozen=True)
class MFESOptions(ESOptions):
    """MF-ES (4.21): ``source_rule`` (``"threshold"``, MF-GP-UCB's fidelity threshold, or ``"dh"``, (4.21)
    alone; :class:`mfgait.bo.methods.MultiFidelityES`) and ``sources`` (None: every source with a cost; a list
    restricts the argmax over sources, e.g. ``["sim"]`` while a real trial is out)."""

    source_rule: str = "threshold"
    sources: tuple[str, ...] | None = None


    def _checks(self) -> dict[str, Any]:
        return {**super()._checks(), "source_rule": lambda k, v: _check_choice(k, v, SOURCE_RULES),
                "sources": _check_sources}


#: method name -> its options class
OPTION_CLASSES: dict[str, type[MethodOptions]] = {
    "mfes": MFESOptions, "es": ESOptions, "ei": EIOptions, "random": RandomOptions,
}


def _field_names(cls: type[MethodOptions]) -> set[str]:
    return {f.name for f in fields(cls)}


def options_for(method: str, options: Mapping[str, Any] | MethodOptions | None = None) -> MethodOptions:
    """The validated options object of ``method`` from a dict (or the object itself, checked to be that
    method's). Unknown keys, other methods' settings and invalid values raise :class:`ConfigError`."""
    if method not in OPTION_CLASSES:
        raise ConfigError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}")
    cls = OPTION_CLASSES[method]
    if isinstance(options, MethodOptions):
        if type(options) is not cls:
            raise ConfigError(f"method {method!r} takes {cls.__name__}, got {type(options).__name__}")
        return options
    return cls.from_dict(options, method)


def recommend_options(options: Mapping[str, Any] | MethodOptions | None = None) -> ModelOptions:
    """The recommendation's settings (the :class:`ModelOptions` part) of a GP method's options object or
    dict; the settings only a proposal uses (``ei_dH``, ``source_rule``, ``sources``) are accepted and
    left out."""
    if isinstance(options, ModelOptions):
        return options
    if isinstance(options, MethodOptions):
        raise ConfigError(f"the recommendation needs a GP method's options, got {type(options).__name__}")
    extra = frozenset(_field_names(EIOptions) | _field_names(MFESOptions)) - _field_names(ModelOptions)
    return ModelOptions.from_dict(options, None, ignore=extra)


def method_settings(method: str, options: Mapping[str, Any]) -> dict[str, Any]:
    """The entries of ``options`` that ``method`` takes, plus every entry that is no method's setting (so
    that :func:`options_for` refuses it by name). Another method's settings are left out: a stored study may
    hold them (``mfgait learn`` stored ``source_rule``, ``transform`` and the fall thresholds for every
    method), and they say nothing to this one."""
    own = _field_names(OPTION_CLASSES[method]) if method in OPTION_CLASSES else set()
    anyone = set().union(*(_field_names(c) for c in OPTION_CLASSES.values()))
    return {k: v for k, v in options.items() if k in own or k not in anyone}
