"""The lists of choices of :mod:`mfgait.bo`, defined once (no imports: cheap for the config reader).

The numeric modules check their arguments against these tuples and the experiment config takes its lists
of valid values from here, so a new kernel or rule is added in one place.
"""

from __future__ import annotations

#: optimization methods of :func:`mfgait.bo.propose`
METHODS = ("mfes", "es", "ei", "random")
#: information sources, in the order ties are broken (sim before real)
SOURCES = ("sim", "real")
#: stationary kernels of :mod:`mfgait.bo.kernels` (RQ 4.15, SE 4.14, Matern-5/2)
KERNELS = ("rq", "se", "matern52")
#: how the fitted model relates the simulation to the real cost: always the shared latent of (4.20) (the thesis,
#: the default), or a fitted weight rho and the independent model chosen by held-out prediction of the real
#: observations (:mod:`mfgait.bo.sim_coupling`)
COUPLINGS = ("shared", "fitted")
#: cost transforms of :mod:`mfgait.bo.cost_transform` (the thesis's GP of J, or a GP of log J)
TRANSFORMS = ("identity", "log")
#: MF-ES source rules (:class:`mfgait.bo.methods.MultiFidelityES`)
SOURCE_RULES = ("dh", "threshold", "target")
#: representer measures of Entropy Search (:func:`mfgait.bo.entropy_search.log_measure`)
MEASURES = ("ei", "pi")
#: quadrature rules for the fantasized observation (:func:`mfgait.bo.entropy_search.normal_nodes`)
W_RULES = ("gauss-hermite", "quantiles")
#: ways to compute dH (:meth:`mfgait.bo.entropy_search.EntropySearch.dH`)
DH_METHODS = ("fixed_sites", "taylor")
#: link functions of the fall classifier (:class:`mfgait.bo.fall_model.FallGP`)
FALL_LINKS = ("probit", "logit")
#: how the models treat a fallen trial: a learned constraint (the fall classifier; the fallen trial leaves the
#: cost data) or the thesis's clipped cost J_max (5.11, 5.12) with no fall model
FALL_MODES = ("constraint", "clip")
