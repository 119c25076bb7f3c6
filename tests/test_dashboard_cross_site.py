"""Another web page cannot drive the dashboard, in a real browser: headless Chromium (Debian's ``chromium``,
driven by Playwright, as tests/test_dashboard_browser.py) opens a page served by a second small HTTP server
on another origin (``http://evil.example:PORT``, mapped to 127.0.0.1 by Chromium's host resolver rules) that
POSTs to the dashboard as such a page can: ``fetch`` in ``no-cors`` mode with ``text/plain`` (no preflight),
a ``text/plain`` form, a CORS ``fetch`` with JSON, and a multipart form to the log upload. Then a
DNS-rebinding page (``http://rebind.example:DASHBOARD_PORT``, the attacker's name resolving to 127.0.0.1)
opens the dashboard's own URL. Nothing may reach the study. The dashboard's own page, opened normally,
still approves the pending real trial.
"""

from __future__ import annotations

import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import pytest

from mfgait.study import Study
from test_dashboard_browser import ARGS, CHROMIUM, _browser_or_skip
from test_dashboard_guard import pending_study

EVIL_PAGE = """<!doctype html><html><body><h1>a page on another site</h1>
<iframe name="sink" style="display:none"></iframe>
<form id="f" method="POST" enctype="text/plain" target="sink" action="{dash}/api/trials/0/note">
<input name='{{"text": "pwned by form", "x": "' value='"}}'></form>
<form id="up" method="POST" enctype="multipart/form-data" target="sink" action="{dash}/api/operator/log">
<input name="number" value="2"><input type="file" name="file"></form>
<script>
window.results = {{}};
async function attempt(name, url, opts) {{
  try {{ const r = await fetch(url, opts); window.results[name] = "sent (" + r.type + " " + r.status + ")"; }}
  catch (e) {{ window.results[name] = "error: " + e; }}
}}
(async () => {{
  const approve = JSON.stringify({{number: 2, action: "approve"}});
  await attempt("no-cors operator", "{dash}/api/operator",
                {{method: "POST", mode: "no-cors", headers: {{"Content-Type": "text/plain"}}, body: approve}});
  await attempt("no-cors note", "{dash}/api/trials/0/note",
                {{method: "POST", mode: "no-cors", headers: {{"Content-Type": "text/plain"}},
                 body: JSON.stringify({{text: "pwned by fetch"}})}});
  await attempt("cors json", "{dash}/api/operator",
                {{method: "POST", headers: {{"Content-Type": "application/json"}}, body: approve}});
  document.getElementById("f").submit();
  await new Promise(r => setTimeout(r, 800));
  document.getElementById("up").submit();
  await new Promise(r => setTimeout(r, 800));
  window.results.done = true;
}})();
</script></body></html>"""


class _Evil(BaseHTTPRequestHandler):
    page = b""

    def do_GET(self):  # noqa: N802 - http.server's name
        self.send_response(200)
        self.send_header("Content-Type", "text/html")
        self.send_header("Content-Length", str(len(self.page)))
        self.end_headers()
        self.wfile.write(self.page)

    def log_message(self, *args):
        pass


@pytest.fixture
def dashboard(tmp_path):
    from mfgait.dashboard.server import BackgroundServer

    db = pending_study(tmp_path / "s.db")
    server = BackgroundServer(db, "127.0.0.1", 0)
    server.start()
    try:
        yield db, server.port
    finally:
        server.stop()


@pytest.fixture
def evil_server(dashboard):
    _, port = dashboard
    handler = type("EvilHandler", (_Evil,), {"page": EVIL_PAGE.format(dash=f"http://127.0.0.1:{port}").encode()})
    httpd = ThreadingHTTPServer(("127.0.0.1", 0), handler)
    th = threading.Thread(target=httpd.serve_forever, daemon=True)
    th.start()
    try:
        yield httpd.server_address[1]
    finally:
        httpd.shutdown()
        httpd.server_close()


def _untouched(db: Path) -> None:
    with Study.load(db) as s:
        assert s.channel.answers(2) == [], s.channel.answers(2)
        assert s.trial(0).user_attrs.get("notes") in (None, []), s.trial(0).user_attrs.get("notes")
        assert s.trial(2).state == "running"


def test_a_page_on_another_site_cannot_drive_the_dashboard(tmp_path, dashboard, evil_server):
    sync_playwright = _browser_or_skip()
    db, port = dashboard
    rules = "--host-resolver-rules=MAP evil.example 127.0.0.1, MAP rebind.example 127.0.0.1"
    with sync_playwright() as pw:
        ctx = pw.chromium.launch_persistent_context(str(tmp_path / "profile"), executable_path=CHROMIUM,
                                                    headless=True, args=[*ARGS, rules])
        try:
            page = ctx.new_page()
            page.goto(f"http://evil.example:{evil_server}/")
            page.wait_for_function("window.results && window.results.done === true", timeout=30_000)
            results = page.evaluate("window.results")
            # the simple requests were sent by the browser (an opaque answer): only the server can refuse them
            assert results["no-cors operator"].startswith("sent (opaque"), results
            assert results["no-cors note"].startswith("sent (opaque"), results
            assert results["cors json"].startswith("error"), results  # its preflight gets no CORS answer
            _untouched(db)

            # DNS rebinding: the attacker's name now resolves to the dashboard; its page reads and posts as
            # "same origin", but the Host is the attacker's name
            r = page.goto(f"http://rebind.example:{port}/")
            assert r.status == 403 and "not a name this dashboard answers to" in page.inner_text("body")
            status = page.evaluate("""fetch('/api/operator', {method: 'POST', headers: {'Content-Type':
                'application/json'}, body: JSON.stringify({number: 2, action: 'approve'})}).then(r => r.status)""")
            assert status == 403
            assert page.evaluate("fetch('/api/study').then(r => r.status)") == 403
            _untouched(db)

            # the dashboard's own page, opened by its address, approves the pending real trial
            errors: list[str] = []
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.goto(f"http://127.0.0.1:{port}/")
            page.wait_for_selector("#op-approve", timeout=30_000)
            assert "Real experiment #2" in page.inner_text("#op-title")
            page.click("#op-approve")
            for _ in range(100):
                with Study.load(db) as s:
                    answers = s.channel.answers(2)
                if answers:
                    break
                page.wait_for_timeout(100)
            assert [a["action"] for a in answers] == ["approve"] and answers[0]["by"] == "dashboard", answers
            # and a note from the page (the same origin, the page's token)
            page.evaluate("""fetch('api/trials/0/note', {method: 'POST', headers: {'Content-Type':
                'application/json', 'X-Mfgait-Token': document.querySelector('meta[name=mfgait-token]').content},
                body: JSON.stringify({text: 'from the page'})}).then(r => r.status)""")
            with Study.load(db) as s:
                assert [n["text"] for n in s.trial(0).user_attrs["notes"]] == ["from the page"]
            assert not errors, errors
        finally:
            ctx.close()
