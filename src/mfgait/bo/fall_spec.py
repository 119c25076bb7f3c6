"""``FallSpec``: the hyperparameters of the fall classifier (:class:`mfgait.bo.fall_model.FallGP`).

A plain dataclass in a module of its own (no numpy, no scipy), so that the methods' options
(:mod:`mfgait.bo.options`) and through them the config reader can take their defaults without loading the
classifier's numerics. The reasons for the values are in :mod:`mfgait.bo.fall_model`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields


@dataclass
class FallSpec:
    """Hyperparameters of :class:`FallGP` (reasons in the module docstring). ``lengthscales=None``: the
    caller's (the cost model's) lengthscales. ``fit=True``: :func:`mfgait.bo.fall_fitting.fit_fall_model` fits the ARD
    lengthscales by type-II MAP around the caller's (:mod:`mfgait.bo.fall_fit`); the means and stds stay.
    ``lengthscales_err=None``: the error latent has the sim latent's lengthscales. ``fit_err=True``:
    :func:`mfgait.bo.fall_fitting.fit_fall_model` fits the error latent's amplitude ``std_err`` and its
    lengthscales by type-II MAP on the real outcomes (:mod:`mfgait.bo.fall_error_fit`), around ``std_err``
    and the sim latent's lengthscales."""

    mean_sim: float = -1.5
    mean_err: float = 0.0
    std_sim: float = 1.0
    std_err: float = 0.5
    kernel: str = "se"
    alpha: float = 0.25
    link: str = "probit"
    lengthscales: list[float] | None = None
    fit: bool = False
    lengthscales_err: list[float] | None = None
    fit_err: bool = False

    @classmethod
    def from_options(cls, options: dict | None) -> FallSpec:
        """From ``options["fall_model"]`` (a dict of these fields), unknown keys refused."""
        d = dict((options or {}).get("fall_model") or {})
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"unknown fall_model option(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}")
        for key in ("fit", "fit_err"):
            if not isinstance(d.get(key, False), bool):
                raise ValueError(f"fall_model option {key} must be true or false, got {d[key]!r}")
        return cls(**d)

    def to_dict(self) -> dict:
        return asdict(self)
