"""The dashboard's documents built once per version of the study file, not once per request.

Every open page polls ``/api/study`` and ``/api/trials`` every 1.5 s and ``/api/model`` at every new trial;
each document is built from the whole study (every trial read and JSON-decoded, the model and the
recommendation computed). Between two writes to the study they do not change, so each is built at the first
request after a write and served as the same bytes until the next one, to any number of clients.

A write is noticed through SQLite itself (:meth:`mfgait.study.Study.data_version`, ``PRAGMA data_version``:
it changes on a connection whenever another connection, of this process or another, has committed since its
last call): the server keeps one study open only to ask it (from any thread, under a lock). The cache key is
that value with the size and modification time of the file and its WAL (which also cover a study opened
read-only and immutable, whose data_version cannot move). A document is built after its key is taken, so a
write during the build only makes the next request build it again: a document is never older than a write
that a request has seen.
"""

from __future__ import annotations

import json
import os
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

from mfgait.study import Study


def encode(doc: Any) -> bytes:
    """JSON as Starlette's JSONResponse writes it (strict: no NaN)."""
    return json.dumps(doc, ensure_ascii=False, allow_nan=False, indent=None, separators=(",", ":")).encode("utf-8")


class StudyVersion:
    """The version of a study file as this process sees it (see the module docstring); thread-safe."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self._lock = threading.Lock()
        self._probe: Study | None = None

    def _files(self) -> tuple:
        out = []
        for p in (self.path, self.path.with_name(self.path.name + "-wal")):
            try:
                st = os.stat(p)
                out.append((st.st_size, st.st_mtime_ns, st.st_ino))
            except FileNotFoundError:
                out.append(None)
        return tuple(out)

    def current(self) -> tuple:
        """A key that changes whenever the study file may have changed since the last call."""
        with self._lock:
            if self._probe is None:  # opened first: the first connection to the file makes its WAL
                self._probe = Study.load(self.path, any_thread=True)
            return self._probe.data_version(), self._files()

    def close(self) -> None:
        with self._lock:
            if self._probe is not None:
                self._probe.close()
                self._probe = None


class DocumentCache:
    """Named documents of one study, each built by ``build(study)`` once per :class:`StudyVersion` key. Builds of
    one name run one at a time (the other requests wait for that build instead of repeating it)."""

    def __init__(self, version: StudyVersion, open_study: Callable[[], Any]) -> None:
        self.version = version
        self._open = open_study
        self._locks: dict[str, threading.Lock] = {}
        self._guard = threading.Lock()
        self._docs: dict[str, tuple[tuple, Any]] = {}

    def get(self, name: str, build: Callable[[Study], Any]) -> Any:
        with self._guard:
            lock = self._locks.setdefault(name, threading.Lock())
        with lock:
            key = self.version.current()
            hit = self._docs.get(name)
            if hit is not None and hit[0] == key:
                return hit[1]
            with self._open() as s, s.snapshot():  # one read of the trials per build
                value = build(s)
            self._docs[name] = (key, value)
            return value
