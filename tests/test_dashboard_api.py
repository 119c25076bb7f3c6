"""The dashboard's HTTP API (Starlette's TestClient): every endpoint, its validation errors and the token."""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys

import numpy as np
import pytest

from mfgait.errors import ConfigError
from mfgait.gait.trial_log import TrialLog
from mfgait.study import Study

try:
    from starlette.testclient import TestClient

    from mfgait.dashboard.app import STATIC, create_app
    from mfgait.dashboard.server import resolve_token
except ImportError as exc:  # the [dashboard] extra is optional, but CI installs it
    if os.environ.get("CI"):
        raise
    pytest.skip(f"the dashboard stack is not installed ({exc}): pip install 'mfgait[dashboard-test]'",
                allow_module_level=True)


BASE = "http://127.0.0.1:8750"


def _app(*args, **kw):
    """The app, its model requests waiting for the model however long it takes on a loaded machine."""
    return create_app(*args, model_wait=600.0, **kw)


def _client(app, page_token: bool = True):
    """Starlette's TestClient as the dashboard's own page talks to it: its address as Host, and the page token
    that state-changing requests carry (mfgait.dashboard.guard)."""
    return TestClient(app, base_url=BASE, headers={"X-Mfgait-Token": app.page_token} if page_token else {})


def bowl(p):
    return float((p["x"] - 0.3) ** 2 + (p["y"] - 0.5) ** 2)


@pytest.fixture
def db(tmp_path):
    """A study with 3 sim and 2 real complete trials, one failed, and a pending real trial whose backend waits."""
    path = tmp_path / "s.db"
    s = Study.create(path, {"x": (0.0, 1.0), "y": (0.0, 2.0)}, {"sim": 1.0, "real": 3.0}, seed=4,
                     options={"config": {"plane": "sagittal", "fixed_gains": {"ArmAngleY.P": 1.0}}})
    pts = [({"x": 0.1, "y": 0.2}, "sim"), ({"x": 0.9, "y": 1.5}, "sim"), ({"x": 0.4, "y": 0.6}, "sim"),
           ({"x": 0.3, "y": 0.4}, "real"), ({"x": 0.7, "y": 1.9}, "real")]
    for i, (p, src) in enumerate(pts):
        t = s.ask(p, src)
        attrs = {"seconds": 1.0 + i}
        attrs.update({"fell": i == 4, "log_path": "/logs/t4.csv"} if src == "real" else {"falls": 0})
        s.tell(t, bowl(p) + (0.1 if src == "real" else 0.0), user_attrs=attrs)
    s.fail(s.ask({"x": 0.5, "y": 0.5}, "sim"), "simulation: crashed")
    t = s.ask({"x": 0.2, "y": 1.0}, "real")
    s.channel.publish(t, "proposed", {"params": t.params, "penalty": 0.5, "j_max": 9.0,
                                       "predicted_real": [1.0, 0.5], "predicted_sim": [0.9, 0.2]})
    s.close()
    return path


@pytest.fixture
def client(db):
    with _client(_app(db)) as c:
        yield c


def test_study_state(client, db):
    st = client.get("/api/study").json()
    assert st["name"] == "s" and st["method"] == "mfes"
    assert st["params"] == [{"name": "x", "low": 0.0, "high": 1.0}, {"name": "y", "low": 0.0, "high": 2.0}]
    assert st["counts"]["sim"] == {"waiting": 0, "running": 0, "complete": 3, "fail": 1, "abandoned": 0, "excluded": 0}
    assert st["counts"]["real"] == {"waiting": 0, "running": 1, "complete": 2, "fail": 0, "abandoned": 0, "excluded": 0}
    assert st["cost_used"] == 3 * 1.0 + 2 * 3.0 and st["n_complete"] == 5 and st["n_real"] == 2
    assert st["timing"]["sim"]["mean"] == pytest.approx((1 + 2 + 3) / 3) and st["timing"]["real"]["last"] == 5.0
    assert st["budget"] == {"max_cost": None, "max_real": None, "max_iter": None}
    (pend,) = st["pending"]
    assert pend["number"] == 6 and pend["operator"]["phase"] == "proposed"
    assert pend["operator"]["request"]["predicted_real"] == [1.0, 0.5]


def test_trials_table(client):
    rows = client.get("/api/trials").json()
    assert [r["number"] for r in rows] == list(range(7))
    assert [r["state"] for r in rows] == ["complete"] * 5 + ["fail", "running"]
    assert rows[4]["fell"] is True and rows[3]["fell"] is False and rows[0]["fell"] is False
    assert rows[4]["log_path"] == "/logs/t4.csv" and rows[5]["reason"] == "simulation: crashed"
    assert rows[3]["value"] == pytest.approx(bowl({"x": 0.3, "y": 0.4}) + 0.1)
    assert rows[6]["fell"] is None and rows[6]["value"] is None


def test_model_is_the_studys_gp(client, db):
    m = client.get("/api/model").json()
    assert m["kind"] == "grid" and len(m["x"]) == 41 and np.array(m["mean"]).shape == (41, 41)
    from mfgait.bo.propose import fitted_gp

    with Study.load(db) as s:
        X, d, y = s.history()
        gp = fitted_gp(s.model, s.bounds, X, d, y)  # no proposal yet: the study's MAP fit on its history
        rec = s.recommend()
    i, j = 7, 30  # mean[i][j] is at (x[j], y[i])
    mu, var = gp.predict(np.array([[m["x"][j], m["y"][i]]]), np.array([1]))
    assert m["mean"][i][j] == pytest.approx(float(mu[0]), rel=1e-9)
    assert m["std"][i][j] == pytest.approx(math.sqrt(float(var[0])), rel=1e-9)
    assert m["recommendation"]["x"] == pytest.approx(rec["x"])
    assert sorted(p["source"] for p in m["points"]) == ["real", "real", "sim", "sim", "sim"]
    pr = client.post("/api/predict", json={"params": {"x": 0.5, "y": 1.0}}).json()
    mu, var = gp.predict(np.array([[0.5, 1.0]]), np.array([1]))
    assert pr["real"] == pytest.approx([float(mu[0]), math.sqrt(float(var[0]))])
    assert m["p_fall"] is None and m["safe_boundary"] == [] and pr["p_fall"] is None  # clip mode: no fall model
    assert client.post("/api/predict", json={"params": {"x": 2.0, "y": 1.0}}).status_code == 400


def test_model_of_a_constraint_study_is_the_optimizers(tmp_path):
    """In constraint mode the page's model is the one the last proposal used: its predicted cost at the proposed
    point, P_real(fall) on the grid and the safe-set boundary at p_fall_real; fallen trials have no cost."""
    from test_model_view import constraint_study

    path = tmp_path / "c.db"
    st = constraint_study(path, n=10)
    last = st.ask()  # a proposal from all complete trials, still running: the page shows its model
    st.close()
    with _client(_app(path)) as c:
        m = c.get("/api/model").json()
        pr = c.post("/api/predict", json={"params": last.params}).json()
    assert m["kind"] == "grid" and m["hyperparameters"] == "proposal" and m["transform"] == "log"
    assert pr["real"][0] == pytest.approx(last.info["predicted"]["real"][0], rel=1e-9)
    assert pr["sim"][0] == pytest.approx(last.info["predicted"]["sim"][0], rel=1e-9)
    assert pr["p_fall"] == pytest.approx(last.info["p_fall"], rel=1e-9)
    pf = np.array(m["p_fall"])
    assert pf.shape == (41, 41) and m["p_fall_real"] == 0.05 and np.all((pf >= 0) & (pf <= 1))
    assert np.array(m["mean"]).min() > 0
    assert m["safe_boundary"]  # this study has a safe region inside the box
    with Study.load(path) as s:
        view = s.model_at(last.number)
        for line in m["safe_boundary"]:
            assert np.max(np.abs(view.p_fall(np.array(line)) - 0.05)) < 0.02
        fallen = {t.number for t in s.complete_trials() if t.x.sum() > 1.4}
    assert fallen and {p["number"] for p in m["points"] if not p["cost_known"]} == fallen
    assert all(p["fell"] for p in m["points"] if p["number"] in fallen)


def test_model_slices_for_three_parameters(tmp_path):
    path = tmp_path / "d3.db"
    with Study.create(path, {"a": (0, 1), "b": (0, 1), "c": (0, 1)}, {"real": 1.0}, method="es") as s:
        for p in ({"a": 0.2, "b": 0.3, "c": 0.4}, {"a": 0.8, "b": 0.1, "c": 0.9}):
            s.tell(s.ask(p), sum(p.values()))
    with _client(_app(path)) as c:
        m = c.get("/api/model").json()
    assert m["kind"] == "slices" and [sl["name"] for sl in m["slices"]] == ["a", "b", "c"]
    assert all(len(sl["mean"]) == 81 and sl["sim_mean"] is None for sl in m["slices"])
    assert m["center"] == pytest.approx(m["recommendation"]["x"])


def test_operator_answers_are_validated_by_the_study(client, db):
    post = lambda body: client.post("/api/operator", json=body)  # noqa: E731
    r = post({"number": 6, "action": "approve", "params": {"x": 1.5, "y": 1.0}})
    assert r.status_code == 400 and "'x' = 1.5 is outside its bounds [0.0, 1.0]" in r.json()["error"]
    assert post({"number": 6, "action": "cost", "cost": 1.0}).status_code == 400  # not triggered yet
    assert post({"number": 6, "action": "dance"}).status_code == 400
    assert post({"number": 3, "action": "approve"}).status_code == 400  # not pending
    assert post({"number": 99, "action": "approve"}).status_code == 404
    assert post({"number": "6", "action": "approve"}).status_code == 400
    assert client.post("/api/operator", content=b"{nope", headers={"content-type": "application/json"}
                       ).status_code == 400
    with Study.load(db) as s:
        assert s.trial(6).user_attrs["operator"]["answers"] == []  # nothing refused was stored
    ok = post({"number": 6, "action": "approve", "params": {"x": 0.5, "y": 1.5}})
    assert ok.status_code == 200 and ok.json()["stored"]["params"] == {"x": 0.5, "y": 1.5}
    with Study.load(db) as s:
        s.channel.publish(6, "triggered", {"params": {"x": 0.5, "y": 1.5}})
    assert post({"number": 6, "action": "cost", "cost": -2}).status_code == 400
    assert client.post("/api/operator", content=b'{"number": 6, "action": "cost", "cost": NaN}',
                       headers={"content-type": "application/json"}).status_code == 400
    assert post({"number": 6, "action": "cost", "cost": 2.5}).status_code == 200
    with Study.load(db) as s:
        assert [a["action"] for a in s.channel.answers(6)] == ["approve", "cost"]


def test_log_upload_is_costed_like_the_console(client, db, tmp_path):
    with Study.load(db) as s:
        s.channel.publish(6, "triggered", {})
    from mfgait.robot.logcost import cost_of_log_file

    n = 400
    tt = 0.01 * np.arange(1, n + 1)
    zeros = np.zeros(n)
    log = tmp_path / "trial.csv"
    TrialLog(t=tt, fused_pitch=0.08 * np.sin(3 * tt), fused_roll=zeros, exp_pitch=zeros, exp_roll=zeros,
             e=np.zeros((n, 6))).save_csv(log)
    expected, _ = cost_of_log_file(log, "sagittal")  # what the console's default coster gives
    assert expected > 0
    bad = tmp_path / "bad.csv"
    bad.write_text("t,fused_pitch\n0.01,abc\n")
    r = client.post("/api/operator/log", data={"number": "6"}, files={"file": ("bad.csv", bad.read_bytes())})
    assert r.status_code == 400 and "cannot use this log" in r.json()["error"]
    logs = db.with_name("s-dashboard") / "logs"
    assert list(logs.iterdir()) == []  # the refused upload is not kept
    # a form without a file is not multipart: refused by its content type
    assert client.post("/api/operator/log", data={"number": "6"}).status_code == 415
    r = client.post("/api/operator/log", data={"number": "6"}, files={"other": ("a.txt", b"1")})
    assert r.status_code == 400 and "needs a 'file'" in r.json()["error"]  # multipart, but no file
    assert client.post("/api/operator/log", data={"number": "x"}, files={"file": ("a.csv", b"1")}).status_code == 400
    r = client.post("/api/operator/log", data={"number": "6"}, files={"file": ("my log.csv", log.read_bytes())})
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["log"]["integral"] == pytest.approx(expected, rel=1e-9) and body["log"]["fell"] is False
    saved = logs / os.path.basename(body["path"])
    assert saved.read_bytes() == log.read_bytes() and " " not in saved.name
    with Study.load(db) as s:
        assert s.channel.answers(6)[-1] == {**s.channel.answers(6)[-1], "action": "log", "path": str(saved)}
    # a path on the learn machine, as typed at the console, is checked the same way
    assert client.post("/api/operator", json={"number": 6, "action": "log", "path": str(bad)}).status_code == 400
    r = client.post("/api/operator", json={"number": 6, "action": "log", "path": str(log)})
    assert r.status_code == 200 and r.json()["log"]["integral"] == pytest.approx(expected, rel=1e-9)


def test_notes(client, db):
    r = client.post("/api/trials/3/note", json={"text": "dry floor"})
    assert r.status_code == 200 and r.json()["notes"][0]["text"] == "dry floor"
    assert client.post("/api/trials/3/note", json={"text": ""}).status_code == 400
    assert client.post("/api/trials/3/note", json={}).status_code == 400
    assert client.post("/api/trials/42/note", json={"text": "x"}).status_code == 404
    assert client.post("/api/trials/abc/note", json={"text": "x"}).status_code == 404
    with Study.load(db) as s:
        t = s.trial(3)
        assert t.state == "complete" and t.value == pytest.approx(bowl({"x": 0.3, "y": 0.4}) + 0.1)


def test_video_requests_are_checked(client):
    assert client.post("/api/video", json={"number": 42}).status_code == 404
    assert client.post("/api/video", json={"number": 6, "params": {"x": 3, "y": 0}}).status_code == 400
    assert client.get("/files/sim-0123456789abcdef.gif").status_code == 404
    assert client.get("/files/..%2Fs.db").status_code == 404


def test_video_needs_gains(client):
    r = client.post("/api/video", json={"number": 3})
    assert r.status_code == 400 and "unknown gain name 'x'" in r.json()["error"]


@pytest.mark.slow
def test_video_of_the_simulated_trial_is_rendered_once_and_cached(tmp_path):
    from PIL import Image

    db = tmp_path / "g.db"
    with Study.create(db, {"FootAngleY.P": (0.0, 2.0), "FootAngleY.D": (0.0, 2.0)}, {"real": 1.0}, method="es",
                      options={"config": {"fixed_gains": {"ArmAngleY.P": 1.0}, "sim": {"world": {}},
                                          "cost": {"walk_in_place": 1.0, "walk_forward": 2.0}}}) as s:
        s.ask({"FootAngleY.P": 0.5, "FootAngleY.D": 1.0})
    with _client(_app(db)) as client:
        _render(client, db, Image)


def _render(client, db, Image):
    assert client.post("/api/video", json={"number": 0, "start": False}).json()["state"] == "none"
    r = client.post("/api/video", json={"number": 0}).json()
    assert r["state"] in ("rendering", "ready")
    for _ in range(240):
        r = client.post("/api/video", json={"number": 0}).json()
        if r["state"] != "rendering":
            break
        import time

        time.sleep(0.5)
    assert r["state"] == "ready", r.get("error")
    gif = client.get("/" + r["url"])
    assert gif.status_code == 200 and gif.headers["content-type"] == "image/gif"
    path = db.with_name("g-dashboard") / r["file"]
    with Image.open(path) as im:
        assert im.n_frames > 40  # 0.5 + 1 + 2 s at 15 fps
    assert client.post("/api/video", json={"number": 0}).json()["state"] == "ready"  # cached


def test_page_and_assets_are_local(client):
    page = client.get("/")
    assert page.status_code == 200 and "text/html" in page.headers["content-type"]
    for name in ("app.js", "style.css"):
        assert client.get(f"/static/{name}").status_code == 200
    for f in STATIC.iterdir():  # no CDN: the only URL in the assets is the SVG namespace
        urls = set(re.findall(r"https?://[^\s\"')]+", f.read_text()))
        assert urls <= {"http://www.w3.org/2000/svg"}, (f.name, urls)
    assert client.get("/static/nothing.js").status_code == 404


def test_missing_study_is_503(tmp_path):
    with _client(_app(tmp_path / "later.db")) as c:
        r = c.get("/api/study")
    assert r.status_code == 503 and "does not exist yet" in r.json()["error"]


def test_token_is_required_when_set(db):
    with _client(_app(db, token="s3cret-token")) as c:
        for path in ("/", "/api/study", "/api/trials", "/static/app.js"):
            assert c.get(path).status_code == 401, path
        assert c.post("/api/operator", json={"number": 6, "action": "abort"}).status_code == 401
        assert c.get("/api/study", headers={"Authorization": "Bearer wrong-token"}).status_code == 401
        assert c.get("/api/study", headers={"Authorization": "Bearer s3cret-token"}).status_code == 200
        assert c.get("/api/trials?token=s3cret-token").status_code == 200
    with _client(_app(db, token="s3cret-token")) as c:  # the printed URL, then the page's own assets
        first = c.get("/?token=s3cret-token")
        assert first.status_code == 200 and "HttpOnly" in first.headers["set-cookie"]
        assert c.get("/static/app.js").status_code == 200 and c.get("/api/study").status_code == 200
        c.cookies.clear()
        assert c.get("/static/app.js").status_code == 401
        c.cookies.set("mfgait_token", "wrong-token")
        assert c.get("/api/study").status_code == 401
    with Study.load(db) as s:
        assert s.channel.answers(6) == []


def test_non_loopback_bind_needs_a_token(monkeypatch, db):
    monkeypatch.delenv("MFGAIT_DASHBOARD_TOKEN", raising=False)
    assert resolve_token("127.0.0.1", None) is None and resolve_token("::1", None) is None
    assert resolve_token("localhost", None) is None
    for host in ("0.0.0.0", "192.168.1.20", "::"):
        with pytest.raises(ConfigError, match="needs a token"):
            resolve_token(host, None)
    assert resolve_token("0.0.0.0", "long-enough") == "long-enough"
    with pytest.raises(ConfigError, match="at least 8"):
        resolve_token("0.0.0.0", "short")
    monkeypatch.setenv("MFGAIT_DASHBOARD_TOKEN", "from-the-env")
    assert resolve_token("0.0.0.0", None) == "from-the-env"
    env = {k: v for k, v in os.environ.items() if k != "MFGAIT_DASHBOARD_TOKEN"}
    r = subprocess.run([sys.executable, "-m", "mfgait.cli", "dashboard", str(db), "--host", "0.0.0.0"],
                       capture_output=True, text=True, env=env, timeout=60)
    assert r.returncode == 2 and "needs a token" in r.stderr
    r = subprocess.run([sys.executable, "-m", "mfgait.cli", "dashboard", str(db.with_name("none.db"))],
                       capture_output=True, text=True, env=env, timeout=60)
    assert r.returncode == 2 and "no such study file" in r.stderr


def test_json_is_plain(client):
    for path in ("/api/study", "/api/trials", "/api/model"):
        json.loads(client.get(path).text, parse_constant=_reject_constant)  # strict JSON (no NaN tokens)


def _reject_constant(token: str):
    raise AssertionError(f"non-standard JSON token {token}")
