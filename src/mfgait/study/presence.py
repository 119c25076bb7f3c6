"""Which dashboards serve a study now: one small file per dashboard process next to the study.

``mfgait dashboard STUDY`` and ``mfgait learn --dashboard`` write ``NAME.db-dashboard.PID`` (JSON: pid, host
name, URL) while they serve and remove it when they stop. The operator console of ``mfgait learn`` asks
:func:`attached` whether a dashboard can still answer before it waits for one after its own input ended; a
file whose process is gone (a killed dashboard) does not count. Read-only studies get no file (nothing is
written next to them; nobody can answer through their dashboard either).
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
from collections.abc import Iterator
from pathlib import Path


def _files(study_path: Path) -> list[Path]:
    p = Path(study_path)
    return sorted(p.parent.glob(p.name + "-dashboard.*"))


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process: it exists
        return True
    return True


def attached(study_path: Path) -> list[dict]:
    """The dashboards serving ``study_path`` now (their records); files of dead processes are ignored."""
    host = socket.gethostname()
    out = []
    for f in _files(study_path):
        try:
            rec = json.loads(f.read_text())
            pid = int(rec["pid"])
        except (OSError, ValueError, KeyError, TypeError):
            continue
        if rec.get("host") != host or _alive(pid):  # another machine's dashboard on a shared folder: trusted
            out.append(rec)
    return out


@contextlib.contextmanager
def serving(study_path: Path, url: str | None = None) -> Iterator[Path | None]:
    """While the block runs, this process is a dashboard of ``study_path`` (its presence file exists)."""
    p = Path(study_path)
    f = p.with_name(f"{p.name}-dashboard.{os.getpid()}")
    try:
        p.parent.mkdir(parents=True, exist_ok=True)  # `mfgait learn --dashboard` serves before it creates the study
        f.write_text(json.dumps({"pid": os.getpid(), "host": socket.gethostname(), "url": url}))
    except OSError:  # a read-only folder: no operator can be waiting on this study
        f = None
    try:
        yield f
    finally:
        if f is not None:
            with contextlib.suppress(OSError):
                f.unlink()
