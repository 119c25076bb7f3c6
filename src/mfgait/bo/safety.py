"""Falls as a learned constraint: the safe set of Entropy Search and the rule for real queries.

Construction. A fallen evaluation has an *unknown* cost, not a large one. We follow GPCR (Marco, Baumann,
Khadiv, Hennig, Righetti & Trimpe, "Robot learning with crash constraints", IEEE RA-L 2021): discrete
failure events are modelled by a GP classifier, and the continuous cost is observed (and modelled by the
cost GP) only on success. GPCR couples both in one latent with a hand-set penalty; here they are two
models with the same multi-fidelity structure (:mod:`mfgait.bo.fall_model` and the cost GP), as in
Gelbart, Snoek & Adams ("Bayesian optimization with unknown constraints", UAI 2014), who also keep the
constraint in a separate classifier and optimize over the points whose probability of feasibility
exceeds a threshold. PESC (Hernandez-Lobato et al., ICML 2015) would instead fold the constraint into
the entropy of the *constrained* minimizer via a joint EP over the objective and the constraint at every
representer; we do not, because (i) our p_min EP and its dH are validated against Monte Carlo and would
need a new joint approximation, (ii) a robot that must not fall needs a hard rule for real queries anyway
(PESC trades information against risk, it does not forbid a risky query), and (iii) the classifier's
information about the constraint is gathered for free by the simulation, which may explore the fall
boundary. So:

- p_min is the distribution of the minimizer of the real cost over the representers z with
  ``P_real(fall | z) <= p_safe`` (drawn from the EI measure as before; unsafe ones are dropped, more
  are drawn so that ``n_representers`` remain). ``p_safe`` (default 0.5: "more likely to walk than to
  fall") keeps unexplored points (P = 0.5 under the classifier's prior) in the search, so the simulation
  is sent to explore them, and drops the points known to fall;
- a *real* query is only allowed where ``P_real(fall) <= p_fall_real`` (default 0.05); simulations may
  go anywhere. When no candidate is safe enough, a method with a simulation source queries the
  simulation; a real-only method falls back to its least risky candidate and says so in ``info``;
- the recommendation is the minimizer of the real posterior mean over ``P_real(fall) <= p_fall_recommend``.

Robustness probes (``[sim] probes``): simulated runs under a disturbance, whose falls say which gains are
fragile although they walk in the learning protocol. They get a classifier of their own (the same
:class:`FallGP`, on the probe outcomes, all simulation) rather than entering the fall counts: folded into
the counts, a probe that always falls reads as a fall rate of 1 / (N + 1), too close to the fall-free
points' rate for a smooth classifier to separate (measured: on foot2d that version recommended gains 2.4%
better than the default, docs/RESULTS.md). Like Gelbart, Snoek & Adams's several constraints, each is a
separate classifier and a point must satisfy all: real queries and the recommendation also need
``P_probe(fall) <= p_probe_fall`` (default 0.1, below the classifier's prior fall probability 0.16, so
robustness has to be earned by probes that walked nearby), representers ``P_probe(fall) <= p_safe``.

:class:`NoSafety` is the same interface without a fall model (the thesis's behaviour, bit for bit).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from mfgait.bo.entropy_search import sample_representers
from mfgait.bo.fall_model import FallGP
from mfgait.bo.gp import MultiFidelityGP
from mfgait.bo.options import ModelOptions

_DEFAULT = ModelOptions()  # the thresholds' defaults live in the options' signature


class NoSafety:
    """No fall model: every point is allowed and p_fall is unknown (None)."""

    active = False
    p_fall_real = None

    def p_fall(self, P: np.ndarray) -> np.ndarray | None:
        return None

    def real_allowed(self, P: np.ndarray) -> np.ndarray:
        return np.ones(np.atleast_2d(P).shape[0], dtype=bool)

    def recommend_allowed(self, P: np.ndarray) -> np.ndarray:
        return self.real_allowed(P)

    def search_allowed(self, P: np.ndarray) -> np.ndarray:
        """Points more likely to walk than to fall (representers, fallbacks)."""
        return self.real_allowed(P)

    def representers(self, gp: MultiFidelityGP, bounds: np.ndarray, n: int, rng: np.random.Generator,
                     measure: str) -> tuple[np.ndarray, np.ndarray, dict]:
        zb, lmb = sample_representers(gp, bounds, n, rng, measure=measure)
        return zb, lmb, {}

    def describe(self, x: np.ndarray) -> dict:
        return {"p_fall": None}


class Safety(NoSafety):
    """The fall constraint of a fitted :class:`FallGP` (thresholds in the module docstring)."""

    active = True

    def __init__(self, fall_gp: FallGP, p_fall_real: float = _DEFAULT.p_fall_real, p_safe: float = _DEFAULT.p_safe,
                 p_fall_recommend: float = _DEFAULT.p_fall_recommend, probe_gp: FallGP | None = None,
                 p_probe_fall: float = _DEFAULT.p_probe_fall) -> None:
        for name, v in (("p_fall_real", p_fall_real), ("p_safe", p_safe), ("p_fall_recommend", p_fall_recommend),
                        ("p_probe_fall", p_probe_fall)):
            if not (np.isfinite(v) and 0.0 < v <= 1.0):
                raise ValueError(f"{name} must be in (0, 1], got {v!r}")
        self.fall_gp = fall_gp
        self.probe_gp = probe_gp
        self.p_fall_real = float(p_fall_real)
        self.p_safe = float(p_safe)
        self.p_fall_recommend = float(p_fall_recommend)
        self.p_probe_fall = float(p_probe_fall)
        # a per-point risk limit for real queries (the fall budget's rho(x), mfgait.bo.fall_budget) replacing
        # the scalar p_fall_real; set by the method once it knows what each trial would teach
        self.limit: Callable[[np.ndarray], np.ndarray] | None = None

    def p_fall(self, P: np.ndarray) -> np.ndarray:
        """Predicted real fall probability at each row of P."""
        return self.fall_gp.p_fall(np.atleast_2d(P), 1.0)

    def p_probe(self, P: np.ndarray) -> np.ndarray | None:
        """Predicted fall probability of a robustness probe (a disturbed simulation) at each row of P, or None
        without probe data."""
        return None if self.probe_gp is None else self.probe_gp.p_fall(np.atleast_2d(P), 0.0)

    def _robust(self, P: np.ndarray, threshold: float) -> np.ndarray:
        pp = self.p_probe(P)
        return np.ones(np.atleast_2d(P).shape[0], dtype=bool) if pp is None else pp <= threshold

    def real_limit(self, P: np.ndarray) -> np.ndarray:
        """The largest P_real(fall) a real query may have at each row of P: ``p_fall_real``, or the fall
        budget's per-point limit when set."""
        P = np.atleast_2d(P)
        return np.full(P.shape[0], self.p_fall_real) if self.limit is None else self.limit(P)

    def real_allowed(self, P: np.ndarray) -> np.ndarray:
        return (self.p_fall(P) <= self.real_limit(P)) & self._robust(P, self.p_probe_fall)

    def recommend_allowed(self, P: np.ndarray) -> np.ndarray:
        return (self.p_fall(P) <= self.p_fall_recommend) & self._robust(P, self.p_probe_fall)

    def search_allowed(self, P: np.ndarray) -> np.ndarray:
        return (self.p_fall(P) <= self.p_safe) & self._robust(P, self.p_safe)

    def representers(self, gp: MultiFidelityGP, bounds: np.ndarray, n: int, rng: np.random.Generator,
                     measure: str) -> tuple[np.ndarray, np.ndarray, dict]:
        """``n`` representers from the EI measure with ``P_real(fall) <= p_safe``: a first draw of 1.25 n, then
        up to 3 more draws of n while fewer than n are safe.

        If fewer than 2 safe ones are found, the ``n`` least risky of the draws are kept (noted in info)."""
        Z, L = [], []
        found = 0
        for i in range(4):
            zb, lmb = sample_representers(gp, bounds, n + (n + 3) // 4 if i == 0 else n, rng, measure=measure)
            Z.append(zb)
            L.append(lmb)
            found += int(np.sum(self.search_allowed(zb)))
            if found >= n:
                break
        Z, L = np.vstack(Z), np.concatenate(L)
        p = self.p_fall(Z)
        safe = self.search_allowed(Z)
        info = {"representers_drawn": int(Z.shape[0]), "representers_safe": int(safe.sum()), "p_safe": self.p_safe}
        if safe.sum() >= 2:
            idx = np.flatnonzero(safe)[:n]
        else:
            idx = np.argsort(p, kind="stable")[:n]
            info["representers_note"] = (f"fewer than 2 representers with P_real(fall) <= {self.p_safe:g}: "
                                         "the least risky ones are used")
        return Z[idx], L[idx], info

    def describe(self, x: np.ndarray) -> dict:
        P = np.asarray(x, dtype=float)[None]
        out = {"p_fall": float(self.p_fall(P)[0])}
        pp = self.p_probe(P)
        if pp is not None:
            out["p_probe_fall"] = float(pp[0])
        return out
