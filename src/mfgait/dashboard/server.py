"""Serving the dashboard with uvicorn: in the foreground (``mfgait dashboard``) or in a background thread
(:class:`BackgroundServer`, which the child process of ``mfgait learn --dashboard`` runs:
:mod:`mfgait.dashboard.process`), stopped cleanly when learning ends.

The default bind is 127.0.0.1 (this machine only). Any other address needs a token (``--token`` or the
environment variable ``MFGAIT_DASHBOARD_TOKEN``): the robot network is shared, and the page can approve
real trials. On every bind, requests pass :mod:`mfgait.dashboard.guard` (Host, Origin, the page token that
state-changing requests carry, JSON bodies), so that no other web page can drive it.
"""

from __future__ import annotations

import contextlib
import ipaddress
import os
import secrets
import threading
import time
from pathlib import Path
from typing import Any

from mfgait.errors import ConfigError

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8750
TOKEN_ENV = "MFGAIT_DASHBOARD_TOKEN"


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def resolve_token(host: str, token: str | None) -> str | None:
    """The token to require: ``token``, else $MFGAIT_DASHBOARD_TOKEN; a non-loopback ``host`` without one is a
    ConfigError."""
    tok = token if token else (os.environ.get(TOKEN_ENV) or None)
    if tok is not None and (len(tok) < 8 or any(c.isspace() for c in tok)):
        raise ConfigError("--token: use at least 8 characters without spaces")
    if tok is None and not is_loopback(host):
        raise ConfigError(f"--host {host}: binding to an address other than loopback needs a token "
                          f"(--token T or the environment variable {TOKEN_ENV})")
    return tok


def check_port(port: int) -> int:
    if not 0 <= int(port) <= 65535:
        raise ConfigError(f"--port {port}: must be in 0..65535 (0: any free port)")
    return int(port)


def new_page_token() -> str:
    """A fresh page token (:mod:`mfgait.dashboard.guard`): what every state-changing request must carry."""
    return secrets.token_urlsafe(24)


def _config(study_path: Path, host: str, port: int, token: str | None, page_token: str | None = None,
            allow_hosts: tuple[str, ...] = (), learner_grace: float = 0.0) -> Any:
    import uvicorn

    from mfgait.dashboard.app import create_app

    app = create_app(study_path, token, host=host, page_token=page_token or new_page_token(),
                     allow_hosts=tuple(allow_hosts), learner_grace=learner_grace)
    return uvicorn.Config(app, host=host, port=port, log_level="warning", access_log=False, lifespan="on")


def url_of(host: str, port: int, token: str | None) -> str:
    h = f"[{host}]" if ":" in host else host
    return f"http://{h}:{port}/" + (f"?token={token}" if token else "")


def serve(study_path: Path, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, token: str | None = None,
          page_token: str | None = None, allow_hosts: tuple[str, ...] = ()) -> None:
    """Serve in the foreground until Ctrl-C (the study's presence file says a dashboard can answer meanwhile)."""
    import uvicorn

    from mfgait.study.presence import serving

    with serving(study_path, url_of(host, port, token)):
        uvicorn.Server(_config(study_path, host, port, token, page_token, allow_hosts)).run()


class BackgroundServer:
    """uvicorn in a daemon thread; ``start()`` waits until it listens and returns the URL, ``stop()`` ends it."""

    def __init__(self, study_path: Path, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT,
                 token: str | None = None, allow_hosts: tuple[str, ...] = (), learner_grace: float = 0.0) -> None:
        import uvicorn

        self.host, self.token = host, token
        self.page_token = new_page_token()
        self.server = uvicorn.Server(_config(study_path, host, port, token, self.page_token, allow_hosts,
                                             learner_grace))
        self.thread = threading.Thread(target=self.server.run, name="mfgait-dashboard", daemon=True)
        self.port = port
        self.study_path = Path(study_path)
        self._presence = contextlib.ExitStack()

    def start(self, timeout: float = 20.0) -> str:
        self.thread.start()
        t0 = time.monotonic()
        while not self.server.started:
            if not self.thread.is_alive():
                raise ConfigError(f"the dashboard could not listen on {self.host}:{self.port} (port in use?)")
            if time.monotonic() - t0 > timeout:
                raise ConfigError(f"the dashboard did not start within {timeout:g} s")
            time.sleep(0.02)
        for s in self.server.servers:
            for sock in s.sockets:
                self.port = int(sock.getsockname()[1])
                break
        from mfgait.study.presence import serving

        url = url_of(self.host, self.port, self.token)
        self._presence.enter_context(serving(self.study_path, url))
        return url

    def stop(self, timeout: float = 10.0) -> None:
        self._presence.close()
        self.server.should_exit = True
        if self.thread.is_alive():
            self.thread.join(timeout)
