"""What the study's model believes, for the page: the real-cost posterior (mean and std in cost units)
and, with a fall model, P_real(fall) on a grid for 2-D studies, 1-D slices through the recommendation
otherwise, and the points observed per source.

The models are the optimizer's own: :meth:`mfgait.study.Study.model_after` (``None``: after all complete
trials), i.e. :class:`mfgait.bo.methods.Models` with the hyperparameters of the proposal made from this
history (else the newest stored fit, as :meth:`Study.recommend` uses), the study's cost transform and, in
``constraint`` mode, without the trials whose runs all fell (their cost is unknown) and with the fall
classifier. The recommendation is the one the proposal made from this history stored (``info
["recommendation"]``), else ``Study.recommend()``. Both are computed once per history (the cache key is the
number of complete trials and the last one's number), since a page polls every second or two.

A dashboard that serves a running learner (``mfgait learn --dashboard``) first waits a while for the
learner's proposal from a new history (:class:`ModelCache` ``learner_grace``): that proposal's stored fits
and recommendation make the view one conditioning of each model, where computing them again (the fall
model's error-latent fit and the recommendation's search: about 12 s at 1000 trials) would take the CPU the
learner needs for that same proposal.
"""

from __future__ import annotations

import contextlib
import os
import threading
import time
from typing import Any

import numpy as np

from mfgait.bo.cost_transform import BAND_LEVEL, band_of_moments
from mfgait.jsonsafe import to_jsonable
from mfgait.study import Study, info_keys
from mfgait.study.mirror import TrialMirror
from mfgait.study.model_view import ModelView, proposal_now

GRID = 41  # points per axis of the 2-D posterior (41 x 41 = 1681 predictions: a few ms)
SLICE = 81  # points of a 1-D slice


def model_view(study: Study) -> tuple[dict[str, Any], ModelView | None]:
    """The ``GET /api/model`` document (``kind`` is ``grid`` (2-D), ``slices`` (other d) or ``none``) and the
    study's :class:`~mfgait.study.model_view.ModelView` (``None`` without a model).

    ``grid``: ``mean``, ``std`` (cost units), ``median`` and ``upper`` (the median and the upper end of the
    central 90 % band, what the page colours: under the log transform mean and std lie far in the tail),
    ``observed_range`` (the lowest and highest known real cost, else of all) and ``p_fall`` (P_real(fall);
    None without a fall model) with
    ``p_fall_real``, the safe-set threshold of real experiments. Each point says whether its cost entered
    the cost model (``cost_known``: false for a trial whose runs all fell, in ``constraint`` mode)."""
    names = study.param_names
    bounds = study.bounds
    done = study.complete_trials()
    points = [{"number": t.number, "source": t.source, "x": [t.params[n] for n in names], "value": t.value,
               "fell": bool(t.user_attrs.get("fell") or t.user_attrs.get("falls")), "cost_known": True}
              for t in done]
    out: dict[str, Any] = {"names": names, "bounds": bounds.tolist(), "points": points, "n_history": len(done)}
    if study.method == "random":
        out.update(kind="none", reason="Random Search has no model")
        out["recommendation"] = study.recommend()
        return to_jsonable(out), None
    try:
        view = study.model_after(None)
        rec = _stored_recommendation(study, view)
        if rec is None:
            rec = study.recommend()
    except (ValueError, np.linalg.LinAlgError) as exc:
        out.update(kind="none", reason=f"the model cannot be built: {exc}")
        return to_jsonable(out), None
    unknown = set(view.fallen)
    for p in points:
        p["cost_known"] = p["number"] not in unknown
    known = [p["value"] for p in points if p["source"] == "real" and p["cost_known"] and p["value"] is not None]
    known = known or [p["value"] for p in points if p["cost_known"] and p["value"] is not None]
    rec_band = None
    if rec and rec.get("mean") is not None:
        rec_band = band_of_moments(view.transform, rec["mean"], rec.get("std") or 0.0)
    budget = study.fall_budget(done)
    out.update(recommendation=rec, recommendation_band=rec_band, transform=view.transform,
               hyperparameters=view.hyperparameters, p_fall_real=view.p_fall_real,
               observed_range=[float(min(known)), float(max(known))] if known else None,
               band_level=BAND_LEVEL, fall_budget=None if budget is None else budget.to_dict())
    d = len(names)
    if d == 2:
        gx = np.linspace(bounds[0, 0], bounds[0, 1], GRID)
        gy = np.linspace(bounds[1, 0], bounds[1, 1], GRID)
        XX, YY = np.meshgrid(gx, gy)  # row i: y = gy[i]
        P = np.column_stack([XX.ravel(), YY.ravel()])
        c = view.cost(P, "real")
        b = view.band(P, "real")
        pf = view.p_fall(P)
        out.update(kind="grid", x=gx.tolist(), y=gy.tolist(), mean=c["mean"].reshape(GRID, GRID).tolist(),
                   std=c["std"].reshape(GRID, GRID).tolist(), median=b["median"].reshape(GRID, GRID).tolist(),
                   upper=b["upper"].reshape(GRID, GRID).tolist(),
                   p_fall=None if pf is None else np.asarray(pf).reshape(GRID, GRID).tolist(),
                   safe_boundary=[] if pf is None else _level_lines(gx, gy, np.asarray(pf).reshape(GRID, GRID),
                                                                   float(view.p_fall_real)))
    else:
        center = np.asarray(rec["x"] if rec and rec.get("x") is not None else bounds.mean(axis=1), dtype=float)
        slices = []
        for i, n in enumerate(names):
            g = np.linspace(bounds[i, 0], bounds[i, 1], SLICE)
            P = np.repeat(center[None, :], SLICE, axis=0)
            P[:, i] = g
            c = view.cost(P, "real")
            cs = view.cost(P, "sim") if "sim" in study.sources else None
            pf = view.p_fall(P)
            b = view.band(P, "real")
            slices.append({"name": n, "x": g.tolist(), "mean": c["mean"].tolist(), "std": c["std"].tolist(),
                           "median": b["median"].tolist(), "lower": b["lower"].tolist(), "upper": b["upper"].tolist(),
                           "sim_mean": None if cs is None else cs["mean"].tolist(),
                           "p_fall": None if pf is None else np.asarray(pf).tolist()})
        out.update(kind="slices", center=center.tolist(), slices=slices)
    return to_jsonable(out), view


def _stored_recommendation(study: Study, view: ModelView) -> dict | None:
    """The recommendation the proposal behind ``view`` stored from this history, if it stored one."""
    if view.hyperparameters != "proposal" or view.number is None:
        return None
    rec = study.trial(view.number).info.get(info_keys.RECOMMENDATION)
    return rec if isinstance(rec, dict) else None


def _level_lines(gx: np.ndarray, gy: np.ndarray, Z: np.ndarray, level: float) -> list[list[list[float]]]:
    """The polylines ``[[x, y], ...]`` of ``Z = level`` on the grid (``Z[i, j]`` at ``(gx[j], gy[i])``), by
    contourpy (matplotlib's contouring)."""
    import contourpy

    XX, YY = np.meshgrid(gx, gy)
    gen = contourpy.contour_generator(XX, YY, Z, line_type=contourpy.LineType.Separate)
    return [np.asarray(seg, dtype=float).tolist() for seg in gen.lines(level) if len(seg) >= 2]


def history_key(study: Study) -> tuple:
    """What the model view depends on: the study file and its complete trials (their number and the last one)."""
    done = study.complete_trials()
    return str(study.path), len(done), done[-1].number if done else -1


#: after a model-view build of t seconds the next one starts no sooner than DUTY * t later: the views take at most
#: a quarter of a core on average, however fast the study grows (a learner proposing every second would
#: otherwise keep a core busy with views that are out of date when they are done)
DUTY = 3.0


class ModelCache:
    """``model_view`` computed once per history of a study file, off the request path (thread-safe).

    On a large study the view takes long (the fall classifier, the grids, the recommendation's search when no
    proposal stored one: seconds for 1000 trials), and it is needed again at every new complete trial. So one
    build at a time runs in a background thread at the lowest CPU priority (``nice`` 19 for that thread,
    Linux), for the newest history when it starts, and the next one starts no sooner than :data:`DUTY` times
    the last one's duration after it. A request waits for its history's view at most ``wait`` seconds: then
    it gets the newest view there is, marked ``updating`` (or, before the first one, ``kind`` ``none`` with
    the reason), and the page asks again at its next poll. ``learner_grace``: see the module docstring."""

    def __init__(self, wait: float = 5.0, learner_grace: float = 0.0) -> None:
        self.wait = float(wait)
        self.learner_grace = float(learner_grace)
        self._lock = threading.Lock()
        self._key: tuple | None = None
        self._value: tuple[dict, ModelView | None] | None = None
        self._building = False
        self._next_start = 0.0
        self._done = threading.Condition(self._lock)
        #: the trials as of the last build, brought up to date from the changed rows only (one build at a time)
        self._mirror = TrialMirror()

    def _build(self, open_study: Any) -> None:
        with contextlib.suppress(OSError, AttributeError):
            os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), 19)
        pause = self._next_start - time.monotonic()
        if pause > 0:
            time.sleep(pause)
        took, key = 0.0, None
        try:
            if self.learner_grace > 0:
                self._await_proposal(open_study)
            with open_study() as s:
                self._mirror.refresh(s)  # the trials changed since the last build only
                with s.snapshot(self._mirror):  # every read of the trials for the whole view from the mirror
                    key = history_key(s)
                    t0 = time.monotonic()
                    value = model_view(s)
                    took = time.monotonic() - t0
        except Exception as exc:  # noqa: BLE001 - shown to the page as the reason
            value = (to_jsonable({"kind": "none", "reason": f"the model cannot be built: {exc}"}), None)
        with self._done:
            self._key, self._value, self._building = key, value, False
            self._next_start = time.monotonic() + DUTY * took
            self._done.notify_all()

    def _await_proposal(self, open_study: Any, poll: float = 0.25) -> None:
        """Wait at most ``learner_grace`` seconds until the learner has stored its proposal from the study's
        present history (whichever it is by then): reading the trials is cheap, computing their fits is not."""
        deadline = time.monotonic() + self.learner_grace
        with open_study() as s:
            seen = None
            while time.monotonic() < deadline:
                version = s.data_version()  # a PRAGMA: the changed trials are read only after a commit
                if version != seen:
                    seen = version
                    self._mirror.refresh(s)
                    if proposal_now(self._mirror.trials) is not None:
                        return
                time.sleep(poll)

    def get_for(self, key: tuple, open_study: Any) -> tuple[dict[str, Any], ModelView | None]:
        """(document, view) for the history ``key`` (:func:`history_key`); ``open_study()`` opens the study for
        a build. The newest view there is, marked ``updating``, while a build runs."""
        with self._done:
            if self._key != key and not self._building:
                self._building = True
                threading.Thread(target=self._build, args=(open_study,), name="mfgait-model-view",
                                 daemon=True).start()
            if self._key != key:
                self._done.wait_for(lambda: self._key == key, timeout=self.wait)
            if self._key == key:
                return self._value
            n = key[1]
            if self._value is None:
                return ({"kind": "none", "updating": True, "n_history": None,
                         "reason": f"the model of {n} complete trials is being computed"}, None)
            doc, view = self._value
            return {**doc, "updating": True, "updating_to": n}, view


def predict(view: ModelView, study: Study, params: dict[str, float]) -> dict[str, Any]:
    """The posterior (mean, std, cost units) of the real and the simulated cost at ``params`` (already
    validated), and ``p_fall`` (P_real(fall), None without a fall model)."""
    x = np.array([[params[n] for n in study.param_names]], dtype=float)
    out: dict[str, Any] = {}
    for src in ("real", "sim"):
        if src in study.sources:
            c = view.cost(x, src)
            out[src] = [float(c["mean"][0]), float(c["std"][0])]
            out[f"{src}_band"] = band_of_moments(view.transform, out[src][0], out[src][1])
    pf = view.p_fall(x)
    out["p_fall"] = None if pf is None else float(pf[0])
    return out
