"""What a reader relies on in each figure of the report and of the evaluation, checked through matplotlib's
objects (not pixels) on a small synthetic study: rows that are compared share their axes, posterior panels
share one colour scale with a labelled colourbar, every fall has a marker, legends name only what is drawn,
axes are labelled, nothing overlaps. Also the trial table of ``index.html``.

The study is built in a second with a scripted proposal (no Entropy Search, no simulation): sim evaluations
where 1 of 3 and 3 of 3 runs fell, a real trial whose robot fell, a failed and an abandoned trial.
"""

from __future__ import annotations

import html
import itertools
import re

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection, PathCollection
from matplotlib.container import Container
from matplotlib.contour import ContourSet
from matplotlib.lines import Line2D
from matplotlib.text import Text
from mpl_toolkits.mplot3d import art3d

from mfgait.report import eval_figures as EF
from mfgait.report import figures as F
from mfgait.report.build import build_report
from mfgait.report.data import load_study_data
from mfgait.report.evaluation import EvalTrace, group_stats
from mfgait.report.posterior import posterior_snapshot, snapshot_iterations
from mfgait.report.series import cumulative_counts, kld_series
from mfgait.study import Study

NAMES = ["FootAngleY.P", "FootAngleY.D"]
J_MAX_SIM, J_MAX_REAL = 40.0, 45.0
SIM_FALLS = {1: 1, 4: 3}  # trial number -> runs (of 3) that fell
LOG = "/lab/logs/real-fall.log"
FAILED = "operator: the robot's battery ran low"
ABANDONED = "left over by a crash"


def _cost(x, source: str) -> float:
    c = 10 * (x[0] - 0.6) ** 2 + 8 * (x[1] - 1.2) ** 2 + 12
    return float(c - 4 if source == "sim" else c)


def _scripted(monkeypatch):
    """The study's proposal and recommendation replaced by scripted stand-ins that store KLD values."""
    import mfgait.study.study as study_mod
    from mfgait.bo import Proposal

    def fake_propose(method, bounds, costs, spec, X, delta, y, rng, options=None):
        n = len(y)
        src = "real" if n >= 6 and n % 2 == 0 else "sim"
        dh = 0.5 * 0.7**n
        return Proposal(x=rng.uniform(bounds[:, 0], bounds[:, 1]), source=src,
                        info={"acq": {"sim": dh, "real": dh / 3}, "dH": {"sim": dh, "real": dh}, "dH_selected": dh})

    def fake_recommend(bounds, spec, X, delta, y, rng, **kw):
        if not len(y):
            return {"x": list(np.mean(bounds, axis=1)), "mean": 12.0, "std": 5.0, "best_observed_x": None,
                    "best_observed_y": None, "p_fall": 0.125}
        i = int(np.argmin(y))
        return {"x": X[i].tolist(), "mean": float(y[i]), "std": 1.0, "best_observed_x": None,
                "best_observed_y": None, "p_fall": 0.125}

    monkeypatch.setattr(study_mod, "propose", fake_propose)
    monkeypatch.setattr(study_mod, "recommend", fake_recommend)


@pytest.fixture()
def study(tmp_path, monkeypatch):
    return make_study(tmp_path / "figs.db", monkeypatch)


def make_study(path, monkeypatch):
    """The small study of these checks, loaded as report data."""
    _scripted(monkeypatch)
    st = Study.create(path, {n: (0.0, 2.0) for n in NAMES}, {"sim": 1.0, "real": 3.0}, method="mfes",
                      model={"mean_sim": 12.0, "std_sim": 4.0, "std_err": 3.0}, stop={"eps_kld": 0.001, "min_iter": 4},
                      seed=2)
    n_real = 0
    while len(st.complete_trials()) < 13:
        t = st.ask()
        if t.source == "sim":
            k = SIM_FALLS.get(t.number, 0)
            runs = [J_MAX_SIM] * k + [_cost(t.x, "sim")] * (3 - k)
            value = J_MAX_SIM if k == 3 else float(np.mean(runs))
            st.tell(t, value, user_attrs={"falls": k, "run_costs": runs, "j_max": J_MAX_SIM, "clipped": k == 3})
            continue
        n_real += 1
        if n_real == 1:
            st.fail(t, FAILED)
        elif n_real == 2:  # the robot fell
            st.tell(t, J_MAX_REAL, user_attrs={"fell": True, "j_max": J_MAX_REAL, "clipped": True, "log_path": LOG})
        else:
            st.tell(t, _cost(t.x, "real"), user_attrs={"fell": False, "j_max": J_MAX_REAL,
                                                        "log_path": f"/lab/logs/trial-{t.number:04d}.log"})
    st.abandon(st.ask(), ABANDONED)
    st.close()
    return load_study_data(path)


def _real_fell(data) -> int:
    return next(t.number for t in data.trials if t.user_attrs.get("fell"))


def _fallen_numbers(data) -> set[int]:
    return {t.number for t in data.trials if t.user_attrs.get("fell") or t.user_attrs.get("falls")}


# ------------------------------------------------------------------ generic checks on Figure objects
def _shows_data(artist) -> bool:
    if isinstance(artist, Container):
        return len(artist) > 0
    if isinstance(artist, Line2D):
        return len(artist.get_xdata()) > 0
    if isinstance(artist, art3d.Line3DCollection):
        return len(artist._segments3d) > 0
    if isinstance(artist, art3d.Poly3DCollection):
        return True
    if isinstance(artist, LineCollection):
        return len(artist.get_segments()) > 0
    if isinstance(artist, PathCollection):
        return len(artist.get_offsets()) > 0
    return True


def _drawn_labels(axes) -> set[str]:
    out = set()
    for ax in axes:
        for art in ax.lines + ax.collections + ax.patches + list(ax.containers):
            lab = art.get_label()
            if lab and not lab.startswith("_") and _shows_data(art):
                out.add(lab)
    return out


def assert_legends_name_only_drawn(fig) -> None:
    """An axes' legend names only what that axes draws; a figure legend only what some axes draws."""
    checks = [(leg, _drawn_labels(fig.axes)) for leg in fig.legends]
    checks += [(ax.get_legend(), _drawn_labels([ax])) for ax in fig.axes if ax.get_legend() is not None]
    for leg, drawn in checks:
        for text in leg.get_texts():
            assert text.get_text() in drawn, f"legend entry {text.get_text()!r} names nothing drawn"


def _is_colorbar(ax) -> bool:
    return ax.get_label() == "<colorbar>"


def _has_content(ax) -> bool:
    return (ax.axison or ax.name == "3d") and any(_shows_data(a) for a in ax.lines + ax.collections)


def assert_axes_labelled(fig) -> None:
    """Every axes with data has an x and a y label (or shares that axis with an axes that has one); 3-D axes a
    z label too."""
    axes = [ax for ax in fig.axes if not _is_colorbar(ax) and _has_content(ax)]
    for ax in axes:
        for name in ("x", "y") + (("z",) if ax.name == "3d" else ()):
            label = getattr(ax, f"get_{name}label")()
            if label:
                continue
            shared = getattr(ax, f"get_shared_{name}_axes")() if name != "z" else None
            assert shared is not None and any(
                shared.joined(ax, other) and getattr(other, f"get_{name}label")() for other in axes if other is not ax
            ), f"axes {ax.get_title()!r} has no {name} label"


def assert_shared(axes, which: str = "xy") -> None:
    for a, b in itertools.combinations(axes, 2):
        for name in which:
            assert getattr(a, f"get_shared_{name}_axes")().joined(a, b), f"{a.get_title()!r} and {b.get_title()!r}"
            assert getattr(a, f"get_{name}lim")() == getattr(b, f"get_{name}lim")()


def _fall_marks(ax) -> list[tuple[float, float]]:
    """Positions of the black x markers in ``ax`` (the figures' fall marker)."""
    pts = []
    for line in ax.lines:
        if line.get_marker() == "x":
            pts += list(zip(line.get_xdata(), line.get_ydata(), strict=True))
    return pts


def _draw(fig):
    """Draw ``fig``; return the renderer and the window extent of every text as it was drawn (3-D tick
    labels are placed during the draw only, so their extents are taken right then)."""
    drawn = []
    original = Text.draw

    def recording_draw(self, renderer):
        original(self, renderer)
        if self.get_visible() and self.get_text():
            drawn.append((self, self.get_window_extent(renderer)))

    Text.draw = recording_draw
    try:
        canvas = FigureCanvasAgg(fig)
        canvas.draw()
    finally:
        Text.draw = original
    return canvas.get_renderer(), drawn


# ------------------------------------------------------------------ the study report
def test_costs_mark_every_fall_and_name_only_what_is_drawn(study):
    fig = F.draw_costs(study)
    ax = fig.axes[0]
    marked = set()
    for coll in ax.collections:
        if "fell" in coll.get_label() and len(coll.get_offsets()):
            marked |= {int(round(x)) for x in coll.get_offsets()[:, 0]}
    assert marked == _fallen_numbers(study) == set(SIM_FALLS) | {_real_fell(study)}
    texts = {t.get_text() for t in ax.texts}
    assert {"1/3", "3/3"} <= texts  # k of N runs fell, at each sim evaluation with falls
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any("robot fell" in lab for lab in labels) and any("runs fell" in lab for lab in labels)
    assert any(lab.startswith("fail") for lab in labels) and any(lab.startswith("abandoned") for lab in labels)
    assert_legends_name_only_drawn(fig)
    assert_axes_labelled(fig)


def test_costs_of_a_sim_only_study_show_no_real_entry(study):
    study.trials = [t for t in study.trials if t.source == "sim"]
    fig = F.draw_costs(study)
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert not any("real" in lab for lab in labels)
    assert_legends_name_only_drawn(fig)


def _snaps(data, count=3):
    n = len(data.complete())
    return [posterior_snapshot(data, k, resolution=9) for k in snapshot_iterations(n, count)]


def test_posterior_sequence_shares_one_scale_and_reads_cleanly(study):
    snaps = _snaps(study)
    assert (snaps[0].delta == 1).sum() == 0 < (snaps[-1].delta == 1).sum()  # the first panel has no real point
    fig = F.draw_posterior_sequence(study, snaps)
    flat = [ax for ax in fig.axes if ax.name != "3d" and not _is_colorbar(ax)]
    sets = [next(c for c in ax.collections if isinstance(c, ContourSet)) for ax in flat]
    assert len(sets) == len(snaps)
    # one colour scale across the panels: the same norm limits and levels
    assert len({(cs.norm.vmin, cs.norm.vmax) for cs in sets}) == 1
    for cs in sets[1:]:
        np.testing.assert_array_equal(cs.levels, sets[0].levels)
    # it spans the lowest median and the observed costs, and ends at the highest observed cost (a higher
    # posterior is clipped to the top colour, so the observed range fills the scale)
    lo = min(s.center.min() for s in snaps)
    obs = F.observed_range(snaps)
    assert sets[0].norm.vmin <= min(lo, obs[0]) and sets[0].norm.vmax == pytest.approx(obs[1])
    # labelled colourbars
    bars = {id(cs.colorbar): cs.colorbar for cs in sets if cs.colorbar is not None}
    assert bars
    for cb in bars.values():
        assert cb.ax.get_ylabel() or cb.ax.get_xlabel()
    assert_shared(flat)
    # nothing overlaps: colourbar (with its tick labels) against the panels, panels against each other
    r, texts = _draw(fig)
    boxes = [(ax, ax.get_tightbbox(r)) for ax in flat + [cb.ax for cb in bars.values()]]
    for (a, ba), (b, bb) in itertools.combinations(boxes, 2):
        assert not ba.overlaps(bb), f"{a.get_title() or a.get_label()!r} overlaps {b.get_title() or b.get_label()!r}"
    # no empty band under the title
    title = fig._suptitle.get_window_extent(r)
    top_of_axes = max(ax.get_tightbbox(r).y1 for ax in fig.axes)
    assert title.y0 - top_of_axes < 0.03 * fig.bbox.height
    # 3-D panels: a z label, one z range, and tick labels that do not collide
    ax3 = [ax for ax in fig.axes if ax.name == "3d"]
    assert len(ax3) == 2 * len(snaps)
    assert len({ax.get_zlim() for ax in ax3}) == 1
    assert all(ax.get_zlabel() for ax in ax3)
    for ax in ax3:
        for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
            labels = {id(tick.label1) for tick in axis.majorTicks}
            ext = [box for text, box in texts if id(text) in labels]
            assert len(ext) >= 2
            for e1, e2 in itertools.combinations(ext, 2):
                assert not e1.overlaps(e2), f"tick labels collide on {ax.get_title()!r}"
    assert_legends_name_only_drawn(fig)
    assert_axes_labelled(fig)


def test_posterior_final_is_labelled(study):
    fig = F.draw_posterior_final(study, _snaps(study, 1)[-1])
    cs = next(c for ax in fig.axes for c in ax.collections if isinstance(c, ContourSet) and c.filled)
    assert cs.colorbar is not None and cs.colorbar.ax.get_ylabel()
    std = [c for ax in fig.axes for c in ax.collections if isinstance(c, ContourSet) and not c.filled]
    assert std and std[0].labelTexts  # the std contours say their values
    legend = [t.get_text() for ax in fig.axes if ax.get_legend() for t in ax.get_legend().get_texts()]
    assert "minimum estimate (p_fall 0.12)" in legend  # the stored recommendation's fall probability
    assert_legends_name_only_drawn(fig)
    assert_axes_labelled(fig)


def test_kld_evaluations_penalty_are_labelled_and_name_only_what_is_drawn(study):
    series = kld_series(study)
    figs = [F.draw_kld(series), F.draw_evaluations(cumulative_counts(study.trials)),
            F.draw_penalty(*F.penalty_params(study), study, [1.0, 1.0])]
    for fig in figs:
        assert_legends_name_only_drawn(fig)
        assert_axes_labelled(fig)
    labels = [t.get_text() for t in figs[0].axes[0].get_legend().get_texts()]
    assert any("real query" in lab for lab in labels) and any("min_iter" in lab for lab in labels)


def test_report_renders_every_figure_and_the_trial_table(study, tmp_path):
    rep = build_report(study, tmp_path / "rep", snapshots=2, resolution=7, progress=lambda m: None)
    assert set(rep.figures) == {"penalty", "kld", "evaluations", "costs", "posterior_sequence", "posterior_final"}
    page = (tmp_path / "rep" / "index.html").read_text()
    table = page[page.index("<h2>Trials</h2>"):]
    head = re.search(r"<tr>(.*?)</tr>", table).group(1)
    for col in ("fell", "log file", "reason / notes"):
        assert f"<th>{col}</th>" in head
    rows = {int(m.group(1)): m.group(0) for m in re.finditer(r"<tr class='[^']*'><td>(\d+)</td>.*?</tr>", table)}
    assert len(rows) == len(study.trials)
    assert "<td>1/3 runs</td>" in rows[1] and "<td>3/3 runs</td>" in rows[4]
    assert "<td>yes</td>" in rows[_real_fell(study)] and LOG in rows[_real_fell(study)]
    failed = next(t for t in study.trials if t.state == "fail")
    abandoned = next(t for t in study.trials if t.state == "abandoned")
    assert html.escape(FAILED) in rows[failed.number] and "state-fail" in rows[failed.number]
    assert ABANDONED in rows[abandoned.number] and "state-abandoned" in rows[abandoned.number]
    assert "probability of a fall 0.12" in page  # the recommendation's p_fall, when the study stores one


# ------------------------------------------------------------------ the evaluation
def _trace(group, test, seed, amp, fell=False, forward=1.0, n=300):
    t = np.arange(n) * 0.02
    if fell:
        t = t[: n * 2 // 3]
    dev = amp * np.sin(2.0 * np.pi * 0.8 * t + seed) + (np.linspace(0, -0.5, len(t)) ** 3 if fell else 0.0)
    return EvalTrace(group=group, test=test, seed=seed, t=t, dev=dev, ddev=np.gradient(dev, t),
                     integral=float(np.trapezoid(np.abs(dev), t)), penalty=0.01, forward_start=forward, fell=fell,
                     fall_time=float(t[-1]) if fell else None)


def _groups(test="standard"):
    return {"default": [_trace("default", test, s, 0.05) for s in (1, 2, 3)],
            "optimized": [_trace("optimized", test, 1, 0.2), _trace("optimized", test, 2, 0.2, fell=True),
                          _trace("optimized", test, 3, 0.2)]}


def _assert_every_fall_marked(ax, traces, phase=False) -> None:
    marks = _fall_marks(ax)
    for tr in traces:
        if tr.fell:
            end = (tr.dev[-1], tr.ddev[-1]) if phase else (tr.t[-1], tr.dev[-1])
            assert any(np.allclose(m, end) for m in marks), f"no fall marker for seed {tr.seed}"
    n_fell = sum(tr.fell for tr in traces)
    assert len(marks) == n_fell
    if n_fell:  # the marker is explained
        assert any("fell" in t.get_text() for t in ax.get_legend().get_texts())


def test_eval_obstacle_rows_share_axes_and_mark_the_fall():
    traces = {"optimized": _trace("optimized", "obstacle", 7, 0.24, fell=True),
              "default": _trace("default", "obstacle", 7, 0.11)}
    fig = EF.draw_obstacle(traces, "pitch")
    time_axes = [ax for ax in fig.axes if ax.get_xlabel() == "time (s)"]
    phase_axes = [ax for ax in fig.axes if ax.get_ylabel() == "dd/dt (rad/s)"]
    assert len(time_axes) == len(phase_axes) == 2
    assert_shared(time_axes)
    assert_shared(phase_axes)
    for ax, phase in [(a, False) for a in time_axes] + [(a, True) for a in phase_axes]:
        g = "optimized" if "optimized" in ax.get_title() else "default"
        _assert_every_fall_marked(ax, [traces[g]], phase)
    assert_legends_name_only_drawn(fig)
    assert_axes_labelled(fig)


@pytest.mark.parametrize("test", ["standard", "long"])
def test_eval_deviation_rows_share_axes_and_mark_falls(test):
    groups = _groups(test)
    fig = EF.draw_deviations(groups, "pitch", "title")
    assert_shared(fig.axes)
    for ax, g in zip(fig.axes, ("default", "optimized"), strict=True):
        _assert_every_fall_marked(ax, groups[g])
    assert_legends_name_only_drawn(fig)
    assert_axes_labelled(fig)


def test_eval_phase_panels_share_axes_mark_falls_and_name_only_what_is_drawn():
    pair = {"optimized": _trace("optimized", "standard", 2, 0.2, fell=True),
            "default": _trace("default", "standard", 1, 0.05, forward=None)}  # no forward start: no "in place"
    fig = EF.draw_phase(pair, "pitch")
    assert_shared(fig.axes)
    _assert_every_fall_marked(fig.axes[0], [pair["optimized"]], phase=True)
    assert_legends_name_only_drawn(fig)
    assert_axes_labelled(fig)


def test_eval_mean_abs_marks_where_a_trial_fell():
    groups = _groups()
    fig = EF.draw_mean_abs(groups, "pitch")
    assert_shared(fig.axes, "x")
    fell = [tr for tr in groups["optimized"] if tr.fell]
    for ax in fig.axes:
        marks = _fall_marks(ax)
        assert len(marks) == len(fell) and np.isclose(marks[0][0], fell[0].t[-1])
    assert_legends_name_only_drawn(fig)
    assert_axes_labelled(fig)


def test_eval_costs_show_each_trial_and_mark_its_fall():
    groups = _groups()
    stats = {g: group_stats(v) for g, v in groups.items()}
    fig = EF.draw_costs(stats, "sagittal cost", groups)
    ax = fig.axes[0]
    marks = _fall_marks(ax)
    fell = [tr for tr in groups["optimized"] if tr.fell]
    assert len(marks) == 2 * len(fell)  # on the bar with and the bar without the penalty
    assert {round(y, 9) for _, y in marks} == {round(fell[0].cost, 9), round(fell[0].integral, 9)}
    dots = [x for line in ax.lines if line.get_marker() == "o" for x in line.get_xdata()]
    assert len(dots) == 2 * sum(not tr.fell for v in groups.values() for tr in v)
    assert_legends_name_only_drawn(fig)
    assert_axes_labelled(fig)


# ------------------------------------------------------------------ a constraint study: the optimizer's models
@pytest.fixture(scope="module")
def constraint_data(tmp_path_factory):
    """A small real MF-ES study with falls as a constraint and the log-cost GP (tests/test_model_view.py)."""
    from test_model_view import constraint_study

    path = tmp_path_factory.mktemp("cons") / "c.db"
    constraint_study(path, n=14).close()
    return load_study_data(path)


def _all_fell(data) -> dict[int, tuple[float, float]]:
    """Complete trials whose runs all fell (their cost is unknown in constraint mode): number -> position."""
    out = {}
    for t in data.complete():
        ua = t.user_attrs
        if ua.get("fell") or (ua.get("falls") and ua.get("falls") == ua.get("n_runs")):
            out[t.number] = (t.params[NAMES_C[0]], t.params[NAMES_C[1]])
    return out


NAMES_C = ["a", "b"]


def test_report_posterior_is_the_proposals_model(constraint_data):
    """Oracle tying the views to the optimizer: at the snapshot of each proposal, the report's model predicts
    at the proposed point what the proposal stored (``info["predicted"]``), and its grid is the GP of the
    proposal's stored hyperparameters (``fitted_spec``) on the history without the fallen trials."""
    from mfgait.bo import ModelSpec
    from mfgait.bo.methods import Models, Problem

    data = constraint_data
    props = [t for t in data.trials if t.origin == "proposed"][-4:]
    with Study.load(data.path) as st:
        for t in props:
            n = len(st.model_at(t.number).history)
            snap = posterior_snapshot(data, n, resolution=9)
            assert snap.number == t.number and snap.hyperparameters == "proposal"
            x = np.array([t.params[k] for k in NAMES_C])
            assert snap.view.cost(x)["mean"][0] == pytest.approx(t.info["predicted"]["real"][0], rel=1e-9, abs=1e-12)
            done = [u for u in st.complete_trials() if u.number in snap.view.history]
            X, delta, y, falls = st.model_data(done)
            assert len(y) == t.info["n_obs"]
            ref = Models(Problem(st.bounds, dict(st.sources), st.model, X, delta, y, np.random.default_rng(0),
                                 falls, ModelSpec.from_dict(t.info["fitted_spec"])), st.model_options)
            G0, G1 = np.meshgrid(snap.g0, snap.g1)
            grid = np.column_stack([G0.ravel(), G1.ravel()])
            np.testing.assert_allclose(snap.mean.ravel(), ref.cost(grid, 1.0)["mean"], rtol=1e-10)
            np.testing.assert_allclose(snap.p_fall.ravel(), ref.safety.p_fall(grid), rtol=1e-10, atol=1e-14)
            assert snap.mean.min() > 0  # the log-cost GP: no negative predicted cost
            m, v = ref.gp.predict(grid, np.ones(len(grid)))  # the lower bound: the log-normal's 2.3 % quantile
            np.testing.assert_allclose(snap.lower.ravel(), np.exp(m - 2 * np.sqrt(v)), rtol=1e-10)


def _scatter_points(ax) -> list[tuple[float, float]]:
    pts = []
    for coll in ax.collections:
        if isinstance(coll, PathCollection) and coll.get_label() in ("simulation", "real"):
            pts += [tuple(p) for p in coll.get_offsets()]
    return pts


def _safe_lines(ax) -> list[Line2D]:
    return [ln for ln in ax.lines if ln.get_linestyle() == "--" and len(ln.get_xdata())
            and ln.get_color() == F.SAFE_COLOR]


def test_constraint_figures_draw_falls_as_falls_and_the_safe_set(constraint_data):
    data = constraint_data
    fallen = _all_fell(data)
    assert fallen
    n = len(data.complete())
    snaps = [posterior_snapshot(data, k, resolution=25) for k in snapshot_iterations(n, 3)]
    fig = F.draw_posterior_sequence(data, snaps)
    flat = [ax for ax in fig.axes if ax.name != "3d" and not _is_colorbar(ax)]
    assert len(flat) == len(snaps)
    for ax, snap in zip(flat, snaps, strict=True):
        in_hist = {k: p for k, p in fallen.items() if k in snap.view.history}
        # no fallen trial is drawn as a cost point; each one has a fall marker
        pts = _scatter_points(ax)
        for p in in_hist.values():
            assert not any(np.allclose(p, q) for q in pts), f"a fallen trial at {p} is drawn as a cost point"
        marks = _fall_marks(ax)
        assert len(marks) == len(in_hist)
        for p in in_hist.values():
            assert any(np.allclose(p, m) for m in marks)
        # the safe-set boundary wherever the fall model puts one on the grid
        has_level = snap.p_fall.min() < snap.p_fall_real < snap.p_fall.max()
        lines = _safe_lines(ax)
        assert bool(lines) == has_level
        for ln in lines:  # on the boundary: P_real(fall) = p_fall_real (grid interpolation)
            pf = snap.view.p_fall(np.column_stack([ln.get_xdata(), ln.get_ydata()]))
            assert np.max(np.abs(pf - snap.p_fall_real)) < 0.02
    assert _safe_lines(flat[-1]), "the last snapshot of this study has a safe region"
    assert_legends_name_only_drawn(fig)
    assert_axes_labelled(fig)
    legend = [t.get_text() for leg in fig.legends for t in leg.get_texts()]
    assert "fell (cost unknown)" in legend and any(lab.startswith("safe-set boundary") for lab in legend)
    final = F.draw_posterior_final(data, snaps[-1])
    ax2 = next(ax for ax in final.axes if ax.name != "3d" and not _is_colorbar(ax))
    assert _safe_lines(ax2) and len(_fall_marks(ax2)) == len(fallen)
    assert not any(np.allclose(p, q) for p in fallen.values() for q in _scatter_points(ax2))
    assert_legends_name_only_drawn(final)


def test_clip_mode_figures_have_no_fall_model(study):
    snap = _snaps(study, 1)[-1]
    assert snap.p_fall is None and snap.falls is None and F.safe_boundary(snap) == []
    fig = F.draw_posterior_final(study, snap)
    assert not any(_safe_lines(ax) for ax in fig.axes if ax.name != "3d")
