"""The keys of a stored trial's ``info`` dict, named once: the proposal's (:mod:`mfgait.bo.info_keys`,
re-exported here) and the ones the study adds when it stores a proposal."""

from __future__ import annotations

from mfgait.bo.info_keys import *  # noqa: F403 - the proposal's keys are part of the stored dict
from mfgait.bo.info_keys import __all__ as _BO_KEYS

#: how the trial came about: "proposed", "user", "enqueued"
ORIGIN = "origin"
#: the proposal's random stream, [seed, number]
RNG_KEY = "rng_key"
#: the number of complete trials with a known cost the proposal saw
N_HISTORY = "n_history"
#: the stop rule's KLD of this proposal, raw (its dH_selected) and filtered (5.15)
KLD_RAW = "kld_raw"
KLD_FILTERED = "kld_filtered"
#: the recommendation from the same history (``mfgait.bo.recommend``), or why there is none
RECOMMENDATION = "recommendation"
RECOMMENDATION_ERROR = "recommendation_error"
#: wall-clock seconds of the proposal and of the recommendation
SECONDS_PROPOSE = "seconds_propose"
SECONDS_RECOMMEND = "seconds_recommend"
#: the sources an asynchronous ask restricted the method to
ONLY_SOURCES = "only_sources"
#: the declined real trials the proposal's history holds and what it made of them (mfgait.study.declined)
DECLINED = "declined"

__all__ = [*_BO_KEYS, "ORIGIN", "RNG_KEY", "N_HISTORY", "KLD_RAW", "KLD_FILTERED", "RECOMMENDATION",
           "RECOMMENDATION_ERROR", "SECONDS_PROPOSE", "SECONDS_RECOMMEND", "ONLY_SOURCES",
           "DECLINED"]
