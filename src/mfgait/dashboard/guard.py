"""What keeps other web pages from driving the dashboard: the ``Host`` and ``Origin`` checks, the page token
and the content type of state-changing requests (a pure ASGI middleware around the app).

A web page on another site that the operator has open in the same browser can send "simple" requests to
``http://127.0.0.1:8750`` without a CORS preflight: a form POST, or ``fetch`` with ``Content-Type:
text/plain``. It cannot read the answers (the same-origin policy), but a POST to ``/api/operator`` would
approve or tell a pending real trial. A DNS-rebinding page (a name of the attacker's that is made to resolve
to 127.0.0.1) can even read them, since the browser then takes it for the same origin. So every request
passes these checks, in this order (see ``docs/dashboard.md``):

1. ``Host`` (every request): the name must be one the server answers to (:class:`HostPolicy`) and the port the
   one it listens on; a rebinding page's ``Host`` is the attacker's name, so it is refused (403).
2. ``Origin`` (every request that carries one; browsers send it on every POST and on cross-origin fetches):
   it must be this server, ``http://`` + the request's own ``Host``; ``null`` and other sites are refused (403).
3. A state-changing request (every method but GET, HEAD and OPTIONS) needs the page token, sent as the header
   ``X-Mfgait-Token`` (a header no cross-site simple request can carry, and a value only a page served by this
   server knows: it is embedded in that page) or, when the server has a user token (``--token``), that token
   as ``Authorization: Bearer`` (a header a browser never adds by itself). Missing or wrong: 403.
4. Its body must be JSON (``Content-Type: application/json``), except the log upload
   ``POST /api/operator/log``, which is ``multipart/form-data`` (a type a cross-site form can send, so it
   relies on checks 2 and 3). Otherwise 415.

A user token (``--token``, required for a non-loopback bind) is checked before, on every request, by
``mfgait.dashboard.app.TokenMiddleware``; the page token is there for every bind, loopback included.
"""

from __future__ import annotations

import hmac
import ipaddress
import json
import socket
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})
TOKEN_HEADER = "x-mfgait-token"
MULTIPART_PATHS = frozenset({"/api/operator/log"})
LOOPBACK_NAMES = ("localhost", "127.0.0.1", "::1")


def _ip(host: str) -> ipaddress.IPv4Address | ipaddress.IPv6Address | None:
    try:
        return ipaddress.ip_address(host.strip("[]"))
    except ValueError:
        return None


def _machine_names() -> set[str]:
    names = set()
    for get in (socket.gethostname, socket.getfqdn):
        try:
            n = get().strip().lower()
        except OSError:
            continue
        if n:
            names.update({n, f"{n.split('.')[0]}.local"})
    return names


@dataclass(frozen=True)
class HostPolicy:
    """The host names the dashboard answers to, from the address it is bound to.

    - a loopback bind (127.0.0.1, ::1, localhost): the loopback names ``localhost``, ``127.0.0.1``, ``::1``;
    - another address (e.g. ``192.168.1.20``): that address and this machine's names (``gethostname``,
      ``getfqdn`` and ``NAME.local``);
    - a wildcard bind (``0.0.0.0``, ``::``: every interface): any IP address literal (a rebinding page's
      ``Host`` is always a name, never an address), the loopback names and this machine's names.

    ``extra``: further names (``--allow-host``, e.g. a DNS alias of the robot PC or a reverse proxy's name).
    """

    bind: str
    extra: tuple[str, ...] = ()
    names: frozenset[str] = field(init=False)
    any_ip: bool = field(init=False)

    def __post_init__(self) -> None:
        bind = self.bind.strip("[]").lower()
        ip = _ip(bind)
        loopback = bind == "localhost" or (ip is not None and ip.is_loopback)
        wildcard = ip is not None and ip.is_unspecified
        names = {n.strip("[]").lower() for n in self.extra if n}
        if loopback or wildcard:
            names.update(LOOPBACK_NAMES)
        if not loopback:
            names.update(_machine_names())
        if not wildcard:
            names.add(bind)
        object.__setattr__(self, "names", frozenset(names))
        object.__setattr__(self, "any_ip", wildcard)

    def allows(self, host: str) -> bool:
        h = host.strip("[]").lower().rstrip(".")
        if h in self.names:
            return True
        ip = _ip(h)
        return self.any_ip and ip is not None


def split_host(value: str) -> tuple[str, int | None] | None:
    """``("name", port)`` of a ``Host`` header (``[::1]:8750``, ``localhost``, ...), None if it is malformed."""
    v = value.strip()
    if not v:
        return None
    if v.startswith("["):
        end = v.find("]")
        if end < 0:
            return None
        host, rest = v[1:end], v[end + 1:]
        if rest and not rest.startswith(":"):
            return None
        port_text = rest[1:] if rest else None
    elif v.count(":") == 1:
        host, port_text = v.split(":")
    elif ":" in v:  # a bare IPv6 address is not a valid Host
        return None
    else:
        host, port_text = v, None
    if port_text is None:
        return host, None
    if not port_text.isdigit():
        return None
    return host, int(port_text)


def _media_type(value: str) -> str:
    return value.split(";", 1)[0].strip().lower()


class RequestGuard:
    """Pure ASGI middleware: the checks of the module docstring; a refused request gets a JSON error."""

    def __init__(self, app: Any, policy: HostPolicy, page_token: str, user_token: str | None = None) -> None:
        self.app = app
        self.policy = policy
        self.page_token = page_token
        self._page = page_token.encode()
        self._user = user_token.encode() if user_token else None

    @staticmethod
    def _header(scope: dict, name: bytes) -> str | None:
        for k, v in scope.get("headers", []):
            if k == name:
                return v.decode("latin-1")
        return None

    def check(self, scope: dict) -> tuple[int, str] | None:
        """(status, message) of the first check the request fails, or None."""
        host_header = self._header(scope, b"host")
        parsed = split_host(host_header or "")
        if parsed is None:
            return 400, f"a request needs a valid Host header (got {host_header!r})"
        name, port = parsed
        server = scope.get("server")
        served_port = int(server[1]) if server and server[1] is not None else None
        if not self.policy.allows(name):
            return 403, (f"Host {host_header!r} is not a name this dashboard answers to (DNS rebinding?); "
                         "open it by its address, or add the name with --allow-host")
        if served_port is not None and (port if port is not None else 80) != served_port:
            return 403, f"Host {host_header!r} names another port than the dashboard's ({served_port})"
        origin = self._header(scope, b"origin")
        if origin is not None and origin.lower().rstrip("/") != f"http://{host_header}".lower():
            return 403, (f"cross-origin request refused: Origin {origin!r} is not this dashboard "
                         f"(http://{host_header})")
        if scope.get("method", "GET").upper() in SAFE_METHODS:
            return None
        given = (self._header(scope, TOKEN_HEADER.encode()) or "").encode("latin-1")
        ok = bool(given) and hmac.compare_digest(given, self._page)
        if not ok and self._user is not None:
            auth = self._header(scope, b"authorization") or ""
            ok = auth.lower().startswith("bearer ") and hmac.compare_digest(auth[7:].strip().encode("latin-1"),
                                                                            self._user)
        if not ok:
            return 403, (f"a state-changing request needs the page's token in the {TOKEN_HEADER} header "
                         "(the dashboard's page sends it; scripts: the token printed when the dashboard starts)")
        ctype = _media_type(self._header(scope, b"content-type") or "")
        want = "multipart/form-data" if scope.get("path") in MULTIPART_PATHS else "application/json"
        if ctype != want:
            return 415, f"this endpoint takes Content-Type: {want}, not {ctype or 'none'!r}"
        return None

    async def __call__(self, scope: dict, receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        refused = self.check(scope)
        if refused is None:
            await self.app(scope, receive, send)
            return
        status, message = refused
        body = json.dumps({"error": message}).encode()
        await send({"type": "http.response.start", "status": status,
                    "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode()),
                                (b"cache-control", b"no-store")]})
        await send({"type": "http.response.body", "body": body})


def guard(app: Any, bind: str, page_token: str, user_token: str | None = None,
          allow_hosts: Iterable[str] = ()) -> RequestGuard:
    """``app`` behind a :class:`RequestGuard` for a server bound to ``bind``."""
    return RequestGuard(app, HostPolicy(bind, tuple(allow_hosts)), page_token, user_token)
