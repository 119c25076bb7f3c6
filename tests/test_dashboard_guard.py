"""No other web page can drive the dashboard (mfgait.dashboard.guard), tried with the requests a browser sends:
a real uvicorn server on 127.0.0.1 and raw HTTP requests whose Host, Origin and Content-Type are set as a
cross-site page, a DNS-rebinding page and the dashboard's own page would set them. The same in a real
Chromium page on another origin: tests/test_dashboard_cross_site.py."""

from __future__ import annotations

import http.client
import json
import os
import uuid

import pytest

from mfgait.study import Study

try:
    from mfgait.dashboard.server import BackgroundServer
except ImportError as exc:  # the [dashboard] extra is optional, but CI installs it
    if os.environ.get("CI"):
        raise
    pytest.skip(f"the dashboard stack is not installed ({exc})", allow_module_level=True)


def pending_study(path):
    """2 complete trials and a pending real trial (number 2) whose operator backend waits for an answer."""
    s = Study.create(path, {"x": (0.0, 1.0), "y": (0.0, 2.0)}, {"sim": 1.0, "real": 3.0}, seed=4,
                     options={"config": {"plane": "sagittal"}})
    for p, src in (({"x": 0.1, "y": 0.2}, "sim"), ({"x": 0.3, "y": 0.4}, "real")):
        s.tell(s.ask(p, src), 1.0, user_attrs={"fell": False} if src == "real" else {"falls": 0})
    t = s.ask({"x": 0.2, "y": 1.0}, "real")
    s.channel.publish(t, "proposed", {"params": t.params, "penalty": 0.5, "j_max": 9.0,
                                       "predicted_real": [1.0, 0.5], "predicted_sim": [0.9, 0.2]})
    s.close()
    return path


@pytest.fixture
def served(tmp_path):
    """(study path, port, page token) of a dashboard served on 127.0.0.1 by uvicorn."""
    db = pending_study(tmp_path / "s.db")
    server = BackgroundServer(db, "127.0.0.1", 0)
    server.start()
    try:
        yield db, server.port, getattr(server, "page_token", "")
    finally:
        server.stop()


def request(port, method, path, *, host=None, headers=None, body=b""):
    """A raw HTTP/1.1 request to 127.0.0.1:port with exactly these headers (Host defaults to 127.0.0.1:port)."""
    c = http.client.HTTPConnection("127.0.0.1", port, timeout=30)
    try:
        c.putrequest(method, path, skip_host=True, skip_accept_encoding=True)
        c.putheader("Host", host if host is not None else f"127.0.0.1:{port}")
        for k, v in (headers or {}).items():
            c.putheader(k, v)
        c.putheader("Content-Length", str(len(body)))
        c.endheaders(body)
        r = c.getresponse()
        data = r.read()
        return r.status, (json.loads(data) if r.getheader("content-type", "").startswith("application/json")
                          else data.decode("utf-8", "replace"))
    finally:
        c.close()


def nothing_stored(db):
    with Study.load(db) as s:
        return s.channel.answers(2) == [] and not s.trial(0).user_attrs.get("notes")


def test_a_cross_site_simple_post_is_refused(served):
    """What an open page on http://evil.example sends with fetch(..., {mode: "no-cors"}) or a text/plain
    form: no preflight, so only the server can refuse it."""
    db, port, token = served
    simple = {"Origin": "http://evil.example", "Content-Type": "text/plain;charset=UTF-8"}
    for path, body in (("/api/trials/0/note", {"text": "pwned"}),
                       ("/api/operator", {"number": 2, "action": "approve"})):
        status, doc = request(port, "POST", path, headers=simple, body=json.dumps(body).encode())
        assert status == 403 and "cross-origin request refused" in doc["error"], (path, doc)
    # even with the right content type and the token (which that page cannot know), another origin is refused
    status, doc = request(port, "POST", "/api/operator", headers={**simple, "Content-Type": "application/json",
                                                                  "X-Mfgait-Token": token},
                          body=b'{"number": 2, "action": "approve"}')
    assert status == 403 and "Origin 'http://evil.example'" in doc["error"]
    status, _ = request(port, "POST", "/api/operator", headers={"Origin": "null", "Content-Type": "application/json",
                                                                "X-Mfgait-Token": token},
                        body=b'{"number": 2, "action": "approve"}')
    assert status == 403
    # a multipart form (the log upload) from another site
    boundary = uuid.uuid4().hex
    form = (f"--{boundary}\r\nContent-Disposition: form-data; name=\"number\"\r\n\r\n2\r\n--{boundary}\r\n"
            f"Content-Disposition: form-data; name=\"file\"; filename=\"a.csv\"\r\n\r\n1\r\n--{boundary}--\r\n")
    status, _ = request(port, "POST", "/api/operator/log", headers={"Origin": "http://evil.example",
                        "Content-Type": f"multipart/form-data; boundary={boundary}"}, body=form.encode())
    assert status == 403
    assert nothing_stored(db)


def test_a_same_origin_post_needs_the_page_token_and_json(served):
    db, port, token = served
    me = {"Origin": f"http://127.0.0.1:{port}"}
    body = b'{"text": "dry floor"}'
    status, doc = request(port, "POST", "/api/trials/0/note", headers={**me, "Content-Type": "application/json"},
                          body=body)
    assert status == 403 and "x-mfgait-token" in doc["error"].lower()
    status, _ = request(port, "POST", "/api/trials/0/note", body=body,
                        headers={**me, "Content-Type": "application/json", "X-Mfgait-Token": "guessed"})
    assert status == 403
    status, doc = request(port, "POST", "/api/trials/0/note", body=body,
                          headers={**me, "Content-Type": "text/plain", "X-Mfgait-Token": token})
    assert status == 415 and "application/json" in doc["error"]
    assert nothing_stored(db)
    # the page's own request: stored
    status, doc = request(port, "POST", "/api/trials/0/note", body=body,
                          headers={**me, "Content-Type": "application/json; charset=utf-8", "X-Mfgait-Token": token})
    assert status == 200 and doc["notes"][0]["text"] == "dry floor"
    # a script (no Origin) with the printed token
    status, doc = request(port, "POST", "/api/operator", body=b'{"number": 2, "action": "approve"}',
                          headers={"Content-Type": "application/json", "X-Mfgait-Token": token})
    assert status == 200, doc
    with Study.load(db) as s:
        assert [a["action"] for a in s.channel.answers(2)] == ["approve"]


def test_the_page_carries_its_token(served):
    _, port, token = served
    status, page = request(port, "GET", "/")
    assert status == 200 and f'<meta name="mfgait-token" content="{token}">' in page


@pytest.mark.parametrize("host", ["evil.example:{port}", "evil.example", "127.0.0.1.nip.io:{port}",
                                  "127.0.0.1:1", "localhost:1", "", "[::1", "a:b:c"])
def test_a_foreign_host_is_refused(served, host):
    """DNS rebinding: the attacker's name resolves to 127.0.0.1, the browser sends its name as Host."""
    db, port, token = served
    h = host.format(port=port)
    for method, path, headers, body in (("GET", "/", {}, b""), ("GET", "/api/study", {}, b""),
                                        ("POST", "/api/operator", {"Content-Type": "application/json",
                                                                   "X-Mfgait-Token": token},
                                         b'{"number": 2, "action": "approve"}')):
        status, _ = request(port, method, path, host=h, headers=headers, body=body)
        assert status in (400, 403), (h, path, status)
    assert nothing_stored(db)


@pytest.mark.parametrize("host", ["127.0.0.1:{port}", "localhost:{port}", "LOCALHOST:{port}"])
def test_loopback_names_are_served(served, host):
    _, port, _ = served
    status, doc = request(port, "GET", "/api/study", host=host.format(port=port))
    assert status == 200 and doc["n_trials"] == 3


def test_a_user_token_as_bearer_is_enough_for_scripts(tmp_path):
    db = pending_study(tmp_path / "t.db")
    server = BackgroundServer(db, "127.0.0.1", 0, "a-long-token")
    server.start()
    try:
        port = server.port
        body = b'{"number": 2, "action": "skip"}'
        status, _ = request(port, "POST", "/api/operator", body=body, headers={"Content-Type": "application/json"})
        assert status == 401  # the user token first
        status, doc = request(port, "POST", "/api/operator", body=body, headers={
            "Content-Type": "application/json", "Authorization": "Bearer a-long-token"})
        assert status == 200, doc
        # the ?token= cookie authenticates the page's reads; its POSTs still need the page token
        status, _ = request(port, "POST", "/api/operator", body=body, headers={
            "Content-Type": "application/json", "Cookie": "mfgait_token=a-long-token"})
        assert status == 403
    finally:
        server.stop()


def test_host_policy():
    from mfgait.dashboard.guard import HostPolicy, split_host

    assert split_host("[::1]:8750") == ("::1", 8750) and split_host("localhost") == ("localhost", None)
    assert split_host("a:b") is None and split_host("::1") is None and split_host("") is None
    lo = HostPolicy("127.0.0.1")
    assert all(lo.allows(h) for h in ("127.0.0.1", "localhost", "::1", "[::1]", "localhost."))
    assert not any(lo.allows(h) for h in ("evil.example", "192.168.1.20", "127.0.0.2", "localhost.evil.example"))
    ip = HostPolicy("192.168.1.20", ("robot-pc.lab",))
    assert ip.allows("192.168.1.20") and ip.allows("robot-pc.lab") and not ip.allows("10.0.0.1")
    assert not ip.allows("evil.example") and not ip.allows("192.168.1.20.evil.example")
    wild = HostPolicy("0.0.0.0")
    assert wild.allows("10.1.2.3") and wild.allows("::1") and wild.allows("localhost")
    assert not wild.allows("evil.example") and not wild.allows("0.0.0.0.evil.example")
