"""ask() builds its models once: the stored recommendation reuses the proposal's cost GP and fall classifier
(the speed budget of ask) and is the same as a recommendation built from scratch; the shared-work
shortcuts inside the kernels give the values of the plain formulas."""

from __future__ import annotations

import numpy as np
import pytest

import mfgait.bo.methods as methods_mod
from mfgait.bo import ModelSpec, propose, recommend
from mfgait.bo.entropy_search import incumbent_value
from mfgait.bo.fantasy import kriging_believer
from mfgait.bo.kernels import RQ, SE, MultiFidelityKernel
from mfgait.jsonsafe import to_jsonable as jsonable
from mfgait.study import Study

NAMES = ("p", "d")
FAST = {"n_representers": 20, "n_candidates": 128, "n_local": 2, "n_w": 16}
FIXED = ModelSpec(lengthscales=[0.3, 0.3], std_sim=1.0, std_err=0.5, noise_sim=0.05, noise_real=0.1,
                  mean_sim=-0.5, fit=False)


def _outcome(x: np.ndarray, source: str) -> tuple[float, dict]:
    """A positive cost and a fall region p > 0.75 (real: a fall; sim: 2 or 3 of 3 runs fall)."""
    cost = float(np.exp(np.sin(3 * x[0]) + (x[1] - 0.4) ** 2 + (0.2 if source == "sim" else 0.0)))
    if source == "real":
        return cost, {"fell": bool(x[0] > 0.75)}
    return cost, {"falls": (3 if x[1] > 0.5 else 2) if x[0] > 0.75 else 0, "n_runs": 3}


def _study(tmp_path, model: ModelSpec, n: int = 24, seed: int = 3, method: str = "mfes") -> Study:
    st = Study.create(tmp_path / f"s{seed}.db", {k: (0.0, 1.0) for k in NAMES}, {"sim": 1.0, "real": 3.0},
                      method=method, model=model, seed=seed,
                      options={"falls": "constraint", "transform": "log", **FAST})
    X = np.random.default_rng(seed).random((n, 2))
    for i, x in enumerate(X):
        src = "real" if i % 3 == 0 else "sim"
        v, attrs = _outcome(x, src)
        st.add_trial(dict(zip(NAMES, x.tolist(), strict=True)), src, v, user_attrs=attrs)
    return st


def _tell(st: Study, t) -> None:
    v, attrs = _outcome(np.asarray(t.x), t.source)
    st.tell(t, v, user_attrs=attrs)


def _count_fall_fits(monkeypatch) -> list[int]:
    calls = [0]
    real = methods_mod.fit_fall_model

    def counting(*a, **k):
        calls[0] += 1
        return real(*a, **k)

    monkeypatch.setattr(methods_mod, "fit_fall_model", counting)
    return calls


def _assert_same(a, b, path="") -> None:
    """Equal structure; floats equal to 1e-10 (relative, at least absolute 1e-10)."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and set(a) == set(b), (path, sorted(set(a) ^ set(b)))
        for k in a:
            _assert_same(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, list | tuple):
        assert isinstance(b, list | tuple) and len(a) == len(b), path
        for i, (u, v) in enumerate(zip(a, b, strict=True)):
            _assert_same(u, v, f"{path}[{i}]")
    elif isinstance(a, float) and not isinstance(a, bool):
        assert b == pytest.approx(a, rel=1e-10, abs=1e-10), (path, a, b)
    else:
        assert a == b, (path, a, b)


@pytest.mark.parametrize("model", [ModelSpec(), FIXED], ids=["fitted", "fixed"])
def test_ask_fits_the_fall_model_once_and_stores_the_from_scratch_records(tmp_path, monkeypatch, model) -> None:
    st = _study(tmp_path, model)
    calls = _count_fall_fits(monkeypatch)
    for _ in range(3):
        X, delta, y, falls = st.model_data()
        assert falls is not None and falls.k.sum() > 0 and len(y) < len(falls)  # fallen trials left the cost data
        spec = st.model_for_fit()
        number = len(st.trials)
        before = calls[0]
        t = st.ask()
        assert calls[0] - before == 1, "ask() fitted the fall classifier more than once"
        # the proposal, recomputed independently from the same history, spec and rng
        ref = propose("mfes", st.bounds, dict(st.sources), spec, X, delta, y, np.random.default_rng([3, number]),
                      st.method_options, falls=falls)
        assert t.source == ref.source
        np.testing.assert_allclose(t.x, ref.x, rtol=0, atol=1e-10)
        info = {k2: v for k2, v in jsonable(ref.info).items() if k2 not in ("timing", "seconds")}
        stored = {k2: t.info[k2] for k2 in info}
        _assert_same(info, stored)
        # the stored recommendation against one whose cost GP and fall classifier are built from scratch
        fitted = t.info.get("fitted_spec")
        scratch = recommend(st.bounds, st.model, X, delta, y, np.random.default_rng([3, number, 1]), falls=falls,
                            options=st.method_options, gp_spec=ModelSpec.from_dict(fitted) if fitted else None)
        _assert_same(jsonable(scratch), t.info["recommendation"])
        assert t.info["recommendation"]["p_fall"] is not None
        _tell(st, t)
    st.close()


def test_recommendation_with_pending_trials_uses_the_complete_data_only(tmp_path, monkeypatch) -> None:
    """With fantasized pending points the proposal's cost GP holds them; the recommendation must not."""
    st = _study(tmp_path, FIXED, seed=5)
    first = st.ask()  # pending from here on
    X, delta, y, falls = st.model_data()
    number = len(st.trials)
    calls = _count_fall_fits(monkeypatch)
    t = st.ask(new=True, fantasize_pending=True)
    assert calls[0] == 1
    assert [f["number"] for f in t.info["fantasized"]] == [first.number]
    scratch = recommend(st.bounds, st.model, X, delta, y, np.random.default_rng([5, number, 1]), falls=falls,
                        options=st.method_options)
    _assert_same(jsonable(scratch), t.info["recommendation"])
    st.close()


@pytest.mark.parametrize("method", ["es", "ei"])
def test_real_only_methods_reuse_their_models_too(tmp_path, monkeypatch, method) -> None:
    st = _study(tmp_path, FIXED, seed=4, method=method)
    X, delta, y, falls = st.model_data()
    number = len(st.trials)
    calls = _count_fall_fits(monkeypatch)
    t = st.ask()
    assert calls[0] == 1 and t.source == "real"
    scratch = recommend(st.bounds, st.model, X, delta, y, np.random.default_rng([4, number, 1]), falls=falls,
                        options=st.method_options)
    _assert_same(jsonable(scratch), t.info["recommendation"])
    st.close()


def test_recommend_refuses_models_of_another_history(tmp_path) -> None:
    st = _study(tmp_path, FIXED, seed=7)
    X, delta, y, falls = st.model_data()
    p = propose("mfes", st.bounds, dict(st.sources), FIXED, X, delta, y, np.random.default_rng(0), st.method_options,
                falls=falls)
    assert p.models is not None
    same = recommend(st.bounds, FIXED, X, delta, y, np.random.default_rng(1), falls=falls, options=st.method_options,
                     models=p.models)
    assert same == recommend(st.bounds, FIXED, X, delta, y, np.random.default_rng(1), falls=falls,
                             options=st.method_options)
    with pytest.raises(ValueError, match="another history"):
        recommend(st.bounds, FIXED, X[1:], delta[1:], y[1:], np.random.default_rng(1), falls=falls,
                  options=st.method_options, models=p.models)
    with pytest.raises(ValueError, match="another history"):
        recommend(st.bounds, FIXED, X, delta, y, np.random.default_rng(1), falls=None, options=st.method_options,
                  models=p.models)
    st.close()


@pytest.mark.parametrize("kind", ["se", "rq"])
@pytest.mark.parametrize("shape", [(7, 5), (300, 40)])  # small blocks (exact differences) and BLAS blocks
def test_mf_kernel_equals_its_two_parts_exactly(kind, shape) -> None:
    rng = np.random.default_rng(11)
    ls = np.array([0.3, 0.7, 0.5])
    make = (lambda s: SE(ls, s)) if kind == "se" else (lambda s: RQ(ls, s, 0.4))
    ks, ke = make(1.3), make(0.6)
    k = MultiFidelityKernel(ks, ke)
    A, B = rng.random((shape[0], 3)), rng.random((shape[1], 3))
    da, db = (rng.random(shape[0]) < 0.4).astype(float), (rng.random(shape[1]) < 0.6).astype(float)
    plain = ks(A, B) + np.outer(da, db) * ke(A, B)  # (4.20) term by term
    assert np.array_equal(k(A, da, B, db), plain)
    assert np.array_equal(k(A, da, A, da), ks(A, A) + np.outer(da, da) * ke(A, A))
    # the BLAS distance, in place, against its expression
    a, b = A / ls, B / ls
    r2 = np.maximum((a * a).sum(1)[:, None] + (b * b).sum(1)[None, :] - 2.0 * a @ b.T, 0.0)
    if shape[0] * shape[1] > 2000:
        assert np.array_equal(ks.sqdist(A, B), r2)


def test_cached_incumbent_and_kriging_believer_shortcut_give_the_plain_values() -> None:
    rng = np.random.default_rng(2)
    X, delta = rng.random((30, 2)), (np.arange(30) % 2).astype(int)
    z = np.sin(3 * X[:, 0]) + X[:, 1]
    bounds = np.array([[0.0, 1.0]] * 2)
    gp = FIXED.build_gp(bounds).fit(X, delta, z)
    m, _ = gp.predict(X[delta == 1], np.ones(15))
    assert incumbent_value(gp) == float(np.min(m)) == incumbent_value(gp)
    Xp, dp = rng.random((2, 2)), np.array([1, 0])
    with_gp = kriging_believer(FIXED, bounds, X, delta, z, Xp, dp, gp=gp)
    plain = kriging_believer(FIXED, bounds, X, delta, z, Xp, dp)
    for u, v in zip(with_gp, plain, strict=True):
        assert np.array_equal(u, v)
