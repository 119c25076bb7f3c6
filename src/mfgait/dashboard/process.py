"""The dashboard of ``mfgait learn --dashboard`` as its own low-priority process.

The learner starts ``python -m mfgait.dashboard.process`` (:class:`DashboardProcess`). The child lowers its
priority (nice 19) and its BLAS threads to one (:mod:`mfgait.dashboard.priority`) and serves the study with
:class:`mfgait.dashboard.server.BackgroundServer`, the same app as ``mfgait dashboard STUDY``: it reads and
writes the study only through the SQLite file, and the operator channel and the presence file
``STUDY.db-dashboard.PID`` work across processes. Once it listens it writes one JSON line
``{"url": ..., "page_token": ...}`` to its standard output (``{"error": ...}`` if it cannot), then serves
until its standard input ends or it gets SIGTERM/SIGINT. The learner holds the other end of that pipe:
however the learner ends (normal exit, Ctrl-C, abort, error, even SIGKILL) the pipe closes and the child
stops, so no dashboard outlives its learner. Request handling and the model-view builds then compete with
the proposals neither for the learner's GIL nor, at nice 19, for its CPU.
"""

from __future__ import annotations

import argparse
import json
import os
import selectors
import signal
import subprocess
import sys
import time
from pathlib import Path

from mfgait.dashboard.priority import DEFAULT as PRIORITY
from mfgait.errors import ConfigError

NICENESS = PRIORITY.niceness
#: how long the child's model view of a new history first waits for the learner's proposal from it (seconds):
#: well above a proposal's time on a 1000-trial study (about 6 s on a 2-core machine)
LEARNER_GRACE = 60.0


class DashboardProcess:
    """Start the child (``start()`` waits until it serves and returns its URL); ``stop()`` ends it."""

    def __init__(self, study_path: Path, host: str, port: int, token: str | None,
                 allow_hosts: tuple[str, ...] = ()) -> None:
        self.study_path, self.host, self.port, self.token = Path(study_path), host, port, token
        self.allow_hosts = tuple(allow_hosts)
        self.proc: subprocess.Popen | None = None
        self.page_token = ""
        self._key: int | None = None

    def start(self, timeout: float = 60.0) -> str:
        from mfgait import interrupts

        cmd = [sys.executable, "-m", "mfgait.dashboard.process", str(self.study_path), "--host", self.host,
               "--port", str(self.port), "--learner-grace", str(LEARNER_GRACE), "--niceness", str(NICENESS)]
        for h in self.allow_hosts:
            cmd += ["--allow-host", h]
        env = dict(os.environ, **PRIORITY.env())  # one BLAS thread from the start
        if self.token:
            env["MFGAIT_DASHBOARD_TOKEN"] = self.token  # not on the command line, where `ps` shows it
        # its own session: a Ctrl-C in the terminal reaches the learner only, which stops the child itself
        self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env,
                                     start_new_session=True)
        self._key = interrupts.register(self._kill)
        line = self._read_line(timeout)
        rec = json.loads(line) if line.startswith("{") else {}
        if "url" not in rec:
            self.stop()
            raise ConfigError(rec.get("error") or f"the dashboard of {self.study_path} could not start on "
                              f"{self.host}:{self.port} (its process ended with status {self.proc.returncode})")
        self.page_token = str(rec["page_token"])
        return str(rec["url"])

    def _read_line(self, timeout: float) -> str:
        assert self.proc is not None and self.proc.stdout is not None
        sel = selectors.DefaultSelector()
        sel.register(self.proc.stdout, selectors.EVENT_READ)
        buf = b""
        t0 = time.monotonic()
        try:
            while b"\n" not in buf:
                left = timeout - (time.monotonic() - t0)
                if left <= 0:
                    self.stop()
                    raise ConfigError(f"the dashboard did not start within {timeout:g} s")
                if not sel.select(min(left, 0.5)):
                    continue
                chunk = os.read(self.proc.stdout.fileno(), 4096)
                if not chunk:
                    return ""
                buf += chunk
        finally:
            sel.close()
        return buf.split(b"\n", 1)[0].decode()

    def _kill(self) -> None:  # an emergency stop: fast, no waiting
        if self.proc is not None and self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGKILL)
            except OSError:
                pass

    def stop(self, timeout: float = 10.0) -> None:
        from mfgait import interrupts

        if self._key is not None:
            interrupts.unregister(self._key)
            self._key = None
        proc = self.proc
        if proc is None:
            return
        if proc.poll() is None:
            try:
                proc.stdin.close()  # the child's signal to stop (and SIGTERM in case it does not read)
            except OSError:
                pass
            try:
                proc.send_signal(signal.SIGTERM)
            except OSError:
                pass
            try:
                proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self._kill()
                proc.wait(5)
        for f in (proc.stdout, proc.stderr, proc.stdin):
            if f is not None:
                try:
                    f.close()
                except OSError:
                    pass


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m mfgait.dashboard.process")
    p.add_argument("study", type=Path)
    p.add_argument("--host", required=True)
    p.add_argument("--port", type=int, required=True)
    p.add_argument("--allow-host", action="append", default=[])
    p.add_argument("--learner-grace", type=float, default=0.0)
    p.add_argument("--niceness", type=int, default=NICENESS)
    args = p.parse_args(argv)
    from mfgait.dashboard.priority import ServerPriority

    ServerPriority(niceness=args.niceness, blas_threads=PRIORITY.blas_threads).apply()
    stopping = {"now": False}

    def on_signal(signum: int, frame: object) -> None:
        stopping["now"] = True

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    from mfgait.dashboard.server import BackgroundServer, resolve_token

    try:
        token = resolve_token(args.host, None)
        server = BackgroundServer(args.study, args.host, args.port, token, tuple(args.allow_host),
                                  learner_grace=args.learner_grace)
        url = server.start()
    except ConfigError as e:
        sys.stdout.write(json.dumps({"error": str(e)}) + "\n")
        sys.stdout.flush()
        return 2
    try:
        sys.stdout.write(json.dumps({"url": url, "page_token": server.page_token}) + "\n")
        sys.stdout.flush()
        sel = selectors.DefaultSelector()
        sel.register(sys.stdin, selectors.EVENT_READ)
        while not stopping["now"] and server.thread.is_alive():
            if sel.select(0.5) and not os.read(sys.stdin.fileno(), 4096):
                break  # the learner closed the pipe or is gone
    finally:
        server.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
