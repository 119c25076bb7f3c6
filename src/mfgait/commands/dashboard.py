"""``mfgait dashboard STUDY``: serve the live operator dashboard of a study (running, or finished)."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_server_options(p: argparse.ArgumentParser, port_help: str) -> None:
    from mfgait.dashboard.server import DEFAULT_HOST, DEFAULT_PORT, TOKEN_ENV

    p.add_argument("--port", type=int, default=DEFAULT_PORT, help=port_help + f" (default {DEFAULT_PORT}; 0: any "
                   "free port)")
    p.add_argument("--host", default=DEFAULT_HOST,
                   help=f"address to bind (default {DEFAULT_HOST}, this machine only; any other needs a token)")
    p.add_argument("--token", default=None,
                   help=f"require this token on every request (default: ${TOKEN_ENV}); open the printed URL")
    p.add_argument("--allow-host", action="append", default=[], metavar="NAME",
                   help="a further host name the page may be opened by (a DNS alias, a proxy); repeatable. "
                   "Other names are refused (DNS rebinding)")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "dashboard",
        help="serve the live dashboard of a study (progress, model, trials, operator controls)",
        description="Serve a local web page over a study database: progress and the stop rule, the model's "
        "real-cost posterior, the recommendation, the trial table, and the operator's controls for a pending "
        "real trial (answered through the study to `mfgait learn`, which may run in another process). "
        "Needs `pip install 'mfgait[dashboard]'`. Ctrl-C stops it.",
    )
    p.add_argument("study", type=Path, help="study database, e.g. runs/foot2d-mfes.db")
    add_server_options(p, "TCP port")
    from mfgait.dashboard.priority import DEFAULT

    p.add_argument("--niceness", type=int, default=DEFAULT.niceness,
                   help=f"serve at this CPU niceness, 0..19 (default {DEFAULT.niceness}, the lowest priority: a "
                   "display must not slow a learner that writes the study; 0: normal). BLAS runs one thread")
    p.set_defaults(func=run)


def require_stack() -> None:
    import importlib.util

    from mfgait.errors import ConfigError

    missing = [m for m in ("starlette", "uvicorn", "multipart") if importlib.util.find_spec(m) is None]
    if missing:
        raise ConfigError(f"the dashboard needs {', '.join(missing)}: pip install 'mfgait[dashboard]'")


def run(args: argparse.Namespace) -> int:
    from mfgait.dashboard.priority import DEFAULT, ServerPriority
    from mfgait.dashboard.server import check_port, new_page_token, resolve_token, serve, url_of
    from mfgait.study import Study

    require_stack()
    port = check_port(args.port)
    priority = ServerPriority(niceness=args.niceness, blas_threads=DEFAULT.blas_threads)
    token = resolve_token(args.host, args.token)
    Study.load(args.study).close()  # a missing, foreign or corrupt file is refused here, with its message
    page_token = new_page_token()
    nice = priority.apply()["niceness"]
    print(f"dashboard of {args.study}: {url_of(args.host, port, token)}  (nice {nice}; Ctrl-C stops)", flush=True)
    print(page_token_note(page_token, token), flush=True)
    serve(args.study, args.host, port, token, page_token, tuple(args.allow_host))
    return 0


def page_token_note(page_token: str, token: str | None) -> str:
    """The line that tells a script how to send a state-changing request (docs/dashboard.md)."""
    alt = " or 'Authorization: Bearer <--token>'" if token else ""
    return f"  POST requests (scripts) need the header 'X-Mfgait-Token: {page_token}'{alt}; the page sends it itself"
