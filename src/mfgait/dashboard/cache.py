"""The dashboard's documents built once per change of the study, from the trials that changed, not once per
request and not from the whole file.

Every open page polls ``/api/study`` and ``/api/trials`` every 1.5 s and ``/api/model`` at every new trial;
each document depends on every trial. Between two changes of the study they do not change, so each is built
at the first request after a change and served as the same bytes until the next one, to any number of clients.

What changed is found in two steps. First, cheaply, whether anything may have been committed: SQLite's
``PRAGMA data_version`` on one study the server keeps open (:meth:`mfgait.study.Study.data_version`: it changes
on a connection whenever another connection, of this process or another, has committed since its last call),
and the size and time of the file and its WAL (which also cover a study opened read-only and immutable). Only
then are the trials read, and only those inserted or updated since the last look (the file's change counter,
:class:`mfgait.study.mirror.TrialMirror`): one or two rows per commit of the learner instead of all of them.
A document is rebuilt only when the trials or the stop reason (the only setting a study changes after its
creation) really changed: a commit that changed no trial, or a checkpoint of the WAL, rebuilds nothing. The
trial table is encoded row by row and a row is encoded again only when its trial changed.

The key of a document is taken before it is built, under the same lock, so a document is never older than a
change that a request has seen. A study file replaced by another (a new inode) is opened afresh.
"""

from __future__ import annotations

import json
import os
import threading
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

from mfgait.study import Study, Trial
from mfgait.study.mirror import TrialMirror


def encode(doc: Any) -> bytes:
    """JSON as Starlette's JSONResponse writes it (strict: no NaN)."""
    return json.dumps(doc, ensure_ascii=False, allow_nan=False, indent=None, separators=(",", ":")).encode("utf-8")


class EncodedRows:
    """A JSON array of one encoded row per trial, each row encoded once per :class:`~mfgait.study.Trial` object
    (a :class:`TrialMirror` keeps the same object for a trial that did not change)."""

    def __init__(self, row: Callable[[Trial], Any]) -> None:
        self.row = row
        self._rows: dict[int, tuple[Trial, bytes]] = {}
        #: rows encoded in all (for tests: the cost of keeping up)
        self.encoded = 0

    def __call__(self, trials: list[Trial]) -> bytes:
        out = []
        for t in trials:
            hit = self._rows.get(t.number)
            if hit is None or hit[0] is not t:
                hit = (t, encode(self.row(t)))
                self._rows[t.number] = hit
                self.encoded += 1
            out.append(hit[1])
        if len(self._rows) > len(trials):  # a replaced study with fewer trials
            keep = {t.number for t in trials}
            self._rows = {n: r for n, r in self._rows.items() if n in keep}
        return b"[" + b",".join(out) + b"]"


class DocumentCache:
    """Named documents of one study, each built by ``build(study)`` once per change of the study (see the
    module docstring); the study handed to ``build`` answers every read of the trials from the mirror. Thread-safe:
    one lock for the probe, the mirror and the builds (each build is now a few milliseconds)."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self._lock = threading.Lock()
        self._study: Study | None = None
        self._ident: tuple | None = None
        self._seen: tuple | None = None
        self._stop_reason: str | None = None
        self.mirror = TrialMirror()
        self._docs: dict[str, tuple[tuple, Any]] = {}
        #: builds per document name (for tests and the load benchmark)
        self.builds: Counter[str] = Counter()

    def _files(self) -> tuple:
        out = []
        for p in (self.path, self.path.with_name(self.path.name + "-wal")):
            try:
                st = os.stat(p)
                out.append((st.st_size, st.st_mtime_ns, st.st_ino))
            except FileNotFoundError:
                out.append(None)
        return tuple(out)

    def _probe(self) -> Study:
        st = os.stat(self.path)
        ident = (st.st_dev, st.st_ino)
        if self._study is None or ident != self._ident:
            if self._study is not None:
                self._study.close()
                self._study = None
            self._study = Study.load(self.path, any_thread=True)
            self._ident, self._seen = ident, None
        return self._study

    def _key(self) -> tuple[Study, tuple]:
        s = self._probe()
        seen = (s.data_version(), self._files())
        if seen != self._seen:  # something may have been committed: read what changed
            self.mirror.refresh(s)
            self._stop_reason = s.stop_reason
            self._seen = seen
        return s, (self._ident, self.mirror.version, self._stop_reason)

    def current(self) -> tuple:
        """A key that changes exactly when the study's trials or its stop reason changed since the last call."""
        with self._lock:
            return self._key()[1]

    def get(self, name: str, build: Callable[[Study], Any]) -> Any:
        with self._lock:
            s, key = self._key()
            hit = self._docs.get(name)
            if hit is not None and hit[0] == key:
                return hit[1]
            with s.snapshot(self.mirror):
                value = build(s)
            self.builds[name] += 1
            self._docs[name] = (key, value)
            return value

    def close(self) -> None:
        with self._lock:
            if self._study is not None:
                self._study.close()
                self._study = None
