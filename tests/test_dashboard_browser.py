"""The dashboard in a real browser: headless Chromium (Debian's ``chromium``) driven by Playwright, against
``mfgait learn CONFIG --dashboard`` running a real study with the operator backend.

The learn process is a subprocess with its console open (a pipe nobody writes to), so the operator
backend waits for the console OR the dashboard, and every answer here comes from the page. The study's
simulation is the analytic toy runner (a fast stand-in for MuJoCo); the study file, the learn loop, the
operator backend, the answer channel and the server are the real ones.

Screenshots (in ``$MFGAIT_DASHBOARD_SHOTS`` if set, else the test's ``tmp_path/screenshots``):

``01-proposed.png``
    the page after loading: the header says "waiting for the operator"; the orange operator panel shows
    real experiment #0 with its proposed gains (editable inputs with their bounds), the predicted real
    and simulated cost, the penalty and J_max, and Approve / Skip / Abort / Video; Progress shows
    0 sim and 0 / 3 real evaluations; the model shows the prior (flat) with the pending point as a ring;
    the trial table has one running real trial.
``02-triggered.png``
    after Approve: the panel says "Trial #0 triggered" and asks for the result: a measured cost, a fall,
    a log file upload, skip or abort.
``03-told.png``
    after entering the cost 0.75 and confirming: trial #0 is complete with its stored cost (0.75 plus the
    penalty) in the table, the real count is 1 / 3, the model has its first real point (the posterior
    mean dips there), and the learner has proposed its next trial (here real experiment #1, in the panel).
``04-edit-refused.png``
    at the next real proposal, an edited gain outside its bounds: the page shows the refusal and
    nothing is sent.
``05-edited-triggered.png``
    the edited gains (within bounds) approved: the panel shows the edited gains, triggered, with the
    model's predicted real and simulated cost at the edited gains (not those of the proposal).
``06-fell.png``
    after "Robot fell": the proposed trial is abandoned ("edited by the operator"), the edited one is a new
    complete real trial that fell (cost J_max), and the study has advanced.
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from mfgait.study import Study

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]

CONFIG = """
[experiment]
name = "browser"
seed = 3

[parameters]
"FootAngleY.P" = [0.0, 4.0]
"FootAngleY.D" = [0.0, 4.0]

[sim]
trials = 2
workers = 1
runner = "mfgait.experiment.toy:toy_runner"

[real]
backend = "operator"

[sources]
sim = 1.0
real = 2.0

[cost]
s = 7.5
psi_j = 25.0
# the thesis's fall clip and fixed model: on this toy problem MF-ES then asks for a real experiment first,
# which is the operator flow this test drives (the fall gate and the fit would start with simulations)
falls = "clip"

[model]
fit = false
mu_sim = 30.0
mu_eps = -10.0
s_tot = 10.0
noise_sim = 0.3
noise_real = 1.0

[stop]
eps_kld = "none"
max_iter = 30
max_real = 3
"""


def _browser_or_skip():
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        sync_playwright = None
    missing = [what for what, ok in (("playwright (pip install 'mfgait[dashboard-test]')", sync_playwright),
                                     (f"chromium at {CHROMIUM} (apt-get install chromium)",
                                      Path(CHROMIUM).exists() or shutil.which("chromium"))) if not ok]
    if missing:
        if os.environ.get("CI"):
            pytest.fail("CI needs the browser test's tools: missing " + ", ".join(missing))
        pytest.skip("missing " + ", ".join(missing))
    return sync_playwright


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for(cond, timeout: float, what: str):
    t0 = time.time()
    while time.time() - t0 < timeout:
        v = cond()
        if v:
            return v
        time.sleep(0.1)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def trials_of(db: Path):
    with Study.load(db) as s:
        return s.trials


def test_operator_approves_and_tells_a_real_trial_in_chromium(tmp_path):
    sync_playwright = _browser_or_skip()
    shots = Path(os.environ.get("MFGAIT_DASHBOARD_SHOTS") or tmp_path / "screenshots")
    shots.mkdir(parents=True, exist_ok=True)
    cfg = tmp_path / "browser.toml"
    cfg.write_text(CONFIG)
    db = tmp_path / "browser.db"
    port = free_port()
    out = tmp_path / "learn.txt"
    env = dict(os.environ, PYTHONUNBUFFERED="1", MFGAIT_DASHBOARD_TOKEN="")
    with out.open("w") as fh:
        proc = subprocess.Popen([sys.executable, "-m", "mfgait.cli", "learn", str(cfg), "--study", str(db),
                                 "--dashboard", "--port", str(port)], stdin=subprocess.PIPE, stdout=fh,
                                stderr=subprocess.STDOUT, env=env, cwd=tmp_path)
    try:
        wait_for(lambda: "dashboard: http://127.0.0.1:" in out.read_text(), 60, "the dashboard URL")
        url = f"http://127.0.0.1:{port}/"
        with sync_playwright() as pw:
            ctx = pw.chromium.launch_persistent_context(str(tmp_path / "chromium-profile"), executable_path=CHROMIUM,
                                                        headless=True, args=ARGS,
                                                        viewport={"width": 1300, "height": 1150})
            try:
                page = ctx.new_page()
                errors: list[str] = []
                page.on("pageerror", lambda e: errors.append(str(e)))
                page.on("dialog", lambda d: d.accept())
                page.goto(url)
                _run_the_operator(page, db, shots, proc, out)
                assert not errors, errors
            finally:
                ctx.close()
        # Ctrl-C of the learn process stops the dashboard thread too: a clean exit, the port is closed
        proc.send_signal(signal.SIGINT)
        assert proc.wait(30) == 130, out.read_text()
        with pytest.raises(OSError):
            urllib.request.urlopen(url + "api/study", timeout=2)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)


def _run_the_operator(page, db: Path, shots: Path, proc, out: Path) -> None:
    # 1) the proposed real trial, progress and the trial table
    page.wait_for_selector("#op-approve", timeout=90_000)
    page.wait_for_selector("#trials tbody tr")
    page.wait_for_timeout(500)
    page.screenshot(path=shots / "01-proposed.png", full_page=True)
    assert "waiting for the operator" in page.inner_text("#study-status")
    assert "Real experiment #0" in page.inner_text("#op-title")
    cards = page.inner_text("#cards")
    assert "real evaluations\n0 / 3" in cards and "sim evaluations\n0" in cards, cards
    row = page.inner_text('#trials tr[data-number="0"]')
    assert "real" in row and "running" in row, row
    proposed = trials_of(db)[0].params
    assert page.input_value('input[data-name="FootAngleY.P"]') == repr(proposed["FootAngleY.P"])

    # 2) approve: the console backend takes the dashboard's answer and asks for the result
    page.click("#op-approve")
    page.wait_for_selector("#op-store", timeout=30_000)
    assert "Trial #0 triggered" in page.inner_text("#op-body")
    page.screenshot(path=shots / "02-triggered.png", full_page=True)
    assert "[dashboard] approve" in out.read_text()

    # 3) the measured cost, confirmed in the page's dialog: stored through the study, the study advances
    page.fill("#op-cost", "0.75")
    page.click("#op-store")
    page.wait_for_selector('#trials tr[data-number="0"].complete', timeout=30_000)
    page.wait_for_function("document.querySelectorAll('#trials tbody tr').length >= 2", timeout=60_000)
    page.wait_for_timeout(1600)
    page.screenshot(path=shots / "03-told.png", full_page=True)
    t0 = trials_of(db)[0]
    assert t0.state == "complete" and t0.user_attrs["integral"] == 0.75
    assert t0.value == pytest.approx(0.75 + t0.user_attrs["penalty"])
    assert t0.user_attrs["detail"]["by"] == "dashboard"
    assert "real evaluations\n1 / 3" in page.inner_text("#cards")
    assert t0.user_attrs["operator"]["phase"] == "done"

    # 4) the next real proposal: an edit outside the bounds is refused, one inside is approved
    page.wait_for_function("document.getElementById('op-title') && !document.getElementById('operator').hidden "
                           "&& !/#0 /.test(document.getElementById('op-title').textContent + ' ')",
                           timeout=120_000)
    page.wait_for_selector("#op-approve")
    number = wait_for(lambda: next((t.number for t in trials_of(db) if t.state == "running" and t.source == "real"),
                                   None), 30, "the second real trial")
    page.fill('input[data-name="FootAngleY.P"]', "9")
    page.click("#op-approve")
    page.wait_for_selector("#message:not([hidden])")
    assert "outside its bounds [0, 4]" in page.inner_text("#message")
    page.screenshot(path=shots / "04-edit-refused.png", full_page=True)
    assert trials_of(db)[number].user_attrs["operator"]["answers"] == []  # nothing was sent
    page.fill('input[data-name="FootAngleY.P"]', "0.5")
    page.fill('input[data-name="FootAngleY.D"]', "0.25")
    page.click("#op-approve")
    page.wait_for_selector("#op-fall", timeout=30_000)
    page.screenshot(path=shots / "05-edited-triggered.png", full_page=True)
    assert "FootAngleY.P = 0.5, FootAngleY.D = 0.25" in page.inner_text("#op-body")
    page.wait_for_function("!document.querySelector('#op-pred td').textContent.includes('…')")
    shown = page.inner_text("#op-pred td >> nth=0")  # the model's prediction at the edited gains
    with Study.load(db) as s:  # the study's own model now (mfgait.study.model_view)
        med = s.model_after(None).band(np.array([0.5, 0.25]), "real")["median"]
    # the median and central 90 % band (under the log transform the log-normal's mean lies in its tail)
    assert shown.startswith(f"{float(f'{float(med[0]):.4g}'):g} (90 % band "), (shown, med)

    # 5) report a fall: the edited gains are a new real trial, the proposed one is abandoned
    page.click("#op-fall")
    page.wait_for_selector(f'#trials tr[data-number="{number + 1}"].complete', timeout=30_000)
    page.wait_for_timeout(1600)
    page.screenshot(path=shots / "06-fell.png", full_page=True)
    ts = trials_of(db)
    assert ts[number].state == "abandoned" and "edited by the operator" in ts[number].reason
    edited = ts[number + 1]
    assert edited.params == {"FootAngleY.P": 0.5, "FootAngleY.D": 0.25} and edited.source == "real"
    assert edited.user_attrs["fell"] is True and edited.value == pytest.approx(edited.user_attrs["j_max"])
    assert edited.user_attrs["detail"]["edited_from"] == number
    assert "real evaluations\n2 / 3" in page.inner_text("#cards")
    assert proc.poll() is None, out.read_text()


def test_the_page_works_with_a_token_and_refuses_without(tmp_path):
    """``07-token.png``: a finished study served with a token (``mfgait dashboard --token``), opened with the
    printed ``?token=`` URL: the header says "stopped", the model and the trial table are drawn."""
    sync_playwright = _browser_or_skip()
    from mfgait.dashboard.server import BackgroundServer

    shots = Path(os.environ.get("MFGAIT_DASHBOARD_SHOTS") or tmp_path / "screenshots")
    shots.mkdir(parents=True, exist_ok=True)
    db = tmp_path / "done.db"
    with Study.create(db, {"FootAngleY.P": (0.0, 2.0), "FootAngleY.D": (0.0, 2.0)}, {"sim": 1.0, "real": 3.0},
                      stop={"max_iter": 6}) as s:
        for i, (p, d) in enumerate([(0.2, 0.4), (1.5, 1.0), (0.9, 1.8), (1.1, 0.3), (0.5, 0.9), (1.8, 1.7)]):
            t = s.ask({"FootAngleY.P": p, "FootAngleY.D": d}, "real" if i % 3 == 2 else "sim")
            s.tell(t, (p - 1.0) ** 2 + (d - 0.8) ** 2 + (0.1 if t.source == "real" else 0.0))
        assert s.should_stop() is not None
    server = BackgroundServer(db, "127.0.0.1", 0, "a-long-token")
    url = server.start()
    try:
        assert url.endswith("/?token=a-long-token")
        with sync_playwright() as pw:
            ctx = pw.chromium.launch_persistent_context(str(tmp_path / "profile"), executable_path=CHROMIUM,
                                                        headless=True, args=ARGS,
                                                        viewport={"width": 1300, "height": 900})
            try:
                page = ctx.new_page()
                page.goto(url)
                page.wait_for_selector("#recommendation table", timeout=30_000)
                page.wait_for_function("document.querySelectorAll('#trials tbody tr').length === 6")
                assert page.inner_text("#study-status").startswith("stopped: max_iter")
                assert page.locator("#model-plots svg").count() == 2
                page.screenshot(path=shots / "07-token.png", full_page=True)
                # without the token (no header, no cookie) the same endpoint is refused
                status = page.evaluate("fetch('api/study', {credentials: 'omit'}).then(r => r.status)")
                assert status == 401
            finally:
                ctx.close()
    finally:
        server.stop()
