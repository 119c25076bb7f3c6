"""SQLite storage of a study: schema, opening, validation, transactions.

One file per study, standard-library ``sqlite3``, WAL journal, one writer at a time (every write is a
``BEGIN IMMEDIATE`` transaction, so a second writer waits instead of interleaving). After every commit the
write-ahead log is checkpointed into the ``.db`` file (``PRAGMA wal_checkpoint(PASSIVE)``), so the ``.db`` file
alone holds every committed trial even while a process has it open or was killed: WAL is kept because it
lets a report read the study while ``learn`` writes it, and the checkpoint costs one extra write of the few
changed pages per trial, nothing next to a trial's seconds. (PASSIVE never waits for readers: while another
process holds a read snapshot, part of the log may stay in ``-wal`` until the next commit or close.)

A study that cannot be written (the file or its folder is read-only, e.g. an archived study) is opened
read-only (``mode=ro``; ``immutable=1`` when even the ``-shm`` file cannot be made), without switching it to
WAL; reading and reporting work, and any write raises a :class:`~mfgait.errors.StorageError` saying why.

The ``meta`` table identifies the file as an mfgait study (``app = mfgait-study``) and holds the schema version, so a
foreign SQLite file, a corrupt file or a file that is not SQLite at all is refused with a
:class:`~mfgait.errors.StorageError` naming the path, and nothing is written to it.

Tables
------
``meta(key, value)``
    ``app``, ``schema_version``, ``name``, ``method``, ``params`` (JSON list of [name, low, high]),
    ``sources`` (JSON {source: cost}), ``model`` (ModelSpec dict), ``stop`` (StopRule dict), ``seed``,
    ``options`` (JSON), ``created``, ``stop_reason`` (JSON string or null), ``study_id`` (JSON string, a
    random id made at creation; a :class:`~mfgait.study.trial.Trial` carries it so that a study refuses
    another study's trial; absent in files made before it existed).
``trials``
    one row per trial; ``number`` is 0, 1, 2, ... in creation order and doubles as the counter ``k``
    of the proposal's random stream ``default_rng([seed, k])``. ``fitted_spec`` repeats the proposal's
    ``info["fitted_spec"]`` (the MAP-fitted hyperparameters, JSON) so that the newest fit is one indexed
    query (:meth:`StudyStore.latest_fitted_spec`); NULL for a trial without one. ``changed`` is the file's
    change counter: the triggers ``trials_changed_insert`` and ``trials_changed_update`` set it, in the same
    transaction, to one more than the largest ``changed`` of any trial whenever a row is inserted or any other
    column of it updated (by mfgait or by any other writer), so the rows changed since a reader's last look are
    ``changed > last`` (indexed; :meth:`StudyStore.changes_since`) and a reader that keeps the trials in
    memory (:class:`mfgait.study.mirror.TrialMirror`, the dashboard) reads only those. Trials are never deleted.

Schema versions: 2 added the trial state ``excluded``, 3 the column ``fitted_spec``, 4 the column ``changed``
and its triggers. An older file is upgraded in one transaction when it is opened for writing (a version-1 file
also gets a ``study_id``; ``fitted_spec`` is filled from each trial's stored ``info``, ``changed`` with
``number + 1``); a read-only one is read as it is (without ``changed``, a reader reads all trials).

:class:`StudyStore` holds the named operations on the trials and the meta table (every write one
:func:`write_transaction`); :class:`mfgait.study.Study` uses those and holds no SQL.
"""

from __future__ import annotations

import contextlib
import json
import os
import sqlite3
import urllib.parse
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from mfgait.errors import StorageError, TrialStateError
from mfgait.study import info_keys
from mfgait.study.trial import StudyInputError, Trial, TrialState, now_iso

APP_ID = "mfgait-study"
SCHEMA_VERSION = 4
READABLE_VERSIONS = ("1", "2", "3", "4")
SQLITE_MAGIC = b"SQLite format 3\x00"

_SCHEMA = """
CREATE TABLE meta (
    key   TEXT PRIMARY KEY,
    value TEXT NOT NULL
);
CREATE TABLE trials (
    number      INTEGER PRIMARY KEY,
    state       TEXT NOT NULL CHECK (state IN ('waiting', 'running', 'complete', 'fail', 'abandoned', 'excluded')),
    source      TEXT NOT NULL,
    params      TEXT NOT NULL,
    origin      TEXT NOT NULL,
    value       REAL,
    created     TEXT NOT NULL,
    started     TEXT,
    finished    TEXT,
    info        TEXT NOT NULL DEFAULT '{}',
    user_attrs  TEXT NOT NULL DEFAULT '{}',
    raw         TEXT,
    reason      TEXT,
    fitted_spec TEXT,
    changed     INTEGER NOT NULL DEFAULT 0
);
CREATE INDEX trials_state ON trials (state);
CREATE INDEX trials_fitted ON trials (number) WHERE fitted_spec IS NOT NULL;
CREATE INDEX trials_changed ON trials (changed);
"""
#: the columns whose update moves a trial's ``changed`` (every column but ``changed`` itself, so the trigger's own
#: update does not fire it again)
_DATA_COLUMNS = ("state, source, params, origin, value, created, started, finished, info, user_attrs, raw, reason, "
                 "fitted_spec")
_NEXT_CHANGE = ("UPDATE trials SET changed = (SELECT COALESCE(MAX(changed), 0) + 1 FROM trials) "
                "WHERE number = NEW.number")
#: the change counter's triggers (separate statements: a trigger's body holds a ';')
_TRIGGERS = (
    f"CREATE TRIGGER IF NOT EXISTS trials_changed_insert AFTER INSERT ON trials BEGIN {_NEXT_CHANGE}; END",
    f"CREATE TRIGGER IF NOT EXISTS trials_changed_update AFTER UPDATE OF {_DATA_COLUMNS} ON trials "
    f"BEGIN {_NEXT_CHANGE}; END",
)
#: the columns of a version-1 or version-2 ``trials`` table (version 3 added ``fitted_spec``)
_V2_COLUMNS = "number, state, source, params, origin, value, created, started, finished, info, user_attrs, raw, reason"


def dumps(obj: object) -> str:
    """JSON text for storage (keys kept in order; NaN/inf written as JSON's NaN/Infinity tokens)."""
    return json.dumps(obj, allow_nan=True)


class StudyConnection(sqlite3.Connection):
    """An SQLite connection that knows whether (and why) it is read-only."""

    read_only: str | None = None  # why the study cannot be written, or None


def _connect(path: Path, uri_query: str | None = None, any_thread: bool = False) -> StudyConnection:
    same = not any_thread
    if uri_query is None:
        conn = sqlite3.connect(str(path), timeout=30.0, isolation_level=None, factory=StudyConnection,
                               check_same_thread=same)
    else:
        target = "file:" + urllib.parse.quote(str(path.resolve())) + "?" + uri_query
        conn = sqlite3.connect(target, timeout=30.0, isolation_level=None, factory=StudyConnection, uri=True,
                               check_same_thread=same)
    conn.row_factory = sqlite3.Row  # autocommit (isolation_level None); writes use explicit BEGIN
    return conn


def not_writable_reason(path: Path) -> str | None:
    """Why the study at ``path`` cannot be written (file or folder read-only for this user), or None."""
    if not os.access(path, os.W_OK):
        return "the study file is read-only"
    if not os.access(path.parent, os.W_OK):
        return f"the folder {path.parent} is read-only (SQLite needs it for the -wal/-shm files)"
    return None


def _open_read_only(path: Path, why: str, any_thread: bool = False) -> StudyConnection:
    """Open without writing anything: ``mode=ro``, else (no -shm can be made) ``immutable=1``."""
    conn = _connect(path, "mode=ro", any_thread)
    try:
        conn.execute("SELECT COUNT(*) FROM sqlite_master").fetchone()
    except sqlite3.OperationalError:
        conn.close()
        conn = _connect(path, "mode=ro&immutable=1", any_thread)
    conn.read_only = why
    return conn


def _migrate(conn: sqlite3.Connection, version: str) -> None:
    """Upgrade a version-1, -2 or -3 file to the current schema in one transaction: version 1 gets the ``trials``
    table rebuilt with the ``excluded`` state and a ``study_id``; 1 and 2 get the ``fitted_spec`` column, filled
    from each trial's ``info`` (a row whose ``info`` is damaged is left NULL: reading it reports the damage);
    all get the ``changed`` column (``number + 1``) and its triggers."""
    if version == str(SCHEMA_VERSION):
        return
    conn.execute("BEGIN IMMEDIATE")
    try:
        if version == "1":
            conn.execute("ALTER TABLE trials RENAME TO trials_v1")
            conn.execute("DROP INDEX IF EXISTS trials_state")
            for stmt in _SCHEMA.split(";"):
                if "CREATE TABLE trials" in stmt or "CREATE INDEX" in stmt:
                    conn.execute(stmt)
            conn.execute(f"INSERT INTO trials ({_V2_COLUMNS}) SELECT {_V2_COLUMNS} FROM trials_v1")
            conn.execute("DROP TABLE trials_v1")
            conn.execute("INSERT OR IGNORE INTO meta (key, value) VALUES ('study_id', ?)",
                         (dumps(uuid.uuid4().hex),))
        else:
            if version == "2":
                conn.execute("ALTER TABLE trials ADD COLUMN fitted_spec TEXT")
                conn.execute("CREATE INDEX trials_fitted ON trials (number) WHERE fitted_spec IS NOT NULL")
            conn.execute("ALTER TABLE trials ADD COLUMN changed INTEGER NOT NULL DEFAULT 0")
            conn.execute("CREATE INDEX trials_changed ON trials (changed)")
        if version in ("1", "2"):
            for number, info in conn.execute("SELECT number, info FROM trials").fetchall():
                spec = _fitted_spec_of(info)
                if spec is not None:
                    conn.execute("UPDATE trials SET fitted_spec = ? WHERE number = ?", (spec, number))
        conn.execute("UPDATE trials SET changed = number + 1")
        for trigger in _TRIGGERS:  # after the filling above, which is not a change of any trial
            conn.execute(trigger)
        conn.execute("UPDATE meta SET value = ? WHERE key = 'schema_version'", (str(SCHEMA_VERSION),))
        conn.execute("COMMIT")
    except BaseException:
        with contextlib.suppress(sqlite3.Error):
            conn.execute("ROLLBACK")
        raise


def _fitted_spec_of(info_text: str | None) -> str | None:
    """The ``fitted_spec`` column of a trial with this stored ``info``: its ``fitted_spec`` dict as JSON, or None."""
    try:
        info = json.loads(info_text) if info_text is not None else None
    except ValueError:
        return None
    spec = info.get(info_keys.FITTED_SPEC) if isinstance(info, dict) else None
    return dumps(spec) if isinstance(spec, dict) else None


def create_database(path: Path, meta: dict[str, object]) -> sqlite3.Connection:
    """Create a new study file at ``path`` (which must not exist) with ``meta`` and return its connection."""
    if path.exists():
        raise StorageError(f"{path}: a file already exists there; use Study.load to open an existing study")
    if not path.parent.is_dir():
        raise StorageError(f"{path}: the folder {path.parent} does not exist")
    tmp = path.with_name(path.name + ".creating")
    with contextlib.suppress(FileNotFoundError):
        tmp.unlink()
    try:
        conn = _connect(tmp)
        conn.executescript(_SCHEMA)
        for trigger in _TRIGGERS:
            conn.execute(trigger)
        conn.execute("BEGIN IMMEDIATE")
        rows = {"app": APP_ID, "schema_version": str(SCHEMA_VERSION), **{k: dumps(v) for k, v in meta.items()}}
        conn.executemany("INSERT INTO meta (key, value) VALUES (?, ?)", list(rows.items()))
        conn.execute("COMMIT")
        conn.close()
    except sqlite3.Error as exc:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise StorageError(f"{path}: cannot create the study database: {exc}") from exc
    # the study appears under its name only once complete (a crash leaves no half-made study)
    os.replace(tmp, path)
    return open_database(path)


def open_database(path: Path, any_thread: bool = False) -> StudyConnection:
    """Open an existing study file, check that it is one, switch it to WAL and return the connection.

    A study that cannot be written (:func:`not_writable_reason`) is opened read-only instead. ``any_thread``:
    the connection may be used from any thread (``check_same_thread=False``; the caller serializes its use)."""
    if not path.exists():
        raise StorageError(f"{path}: no such study file")
    if not path.is_file():
        raise StorageError(f"{path}: not a file")
    if path.stat().st_size == 0:  # SQLite would take an empty file for an empty database
        raise StorageError(f"{path}: not an mfgait study (not an SQLite database file)")
    # The file is not opened outside SQLite while this process may hold a connection to it: closing any
    # other descriptor on the file drops all of the process's POSIX locks on it (SQLite, "How To Corrupt",
    # 2.2), and another process could then reset the WAL under that connection. The header is read only
    # once SQLite has refused the file.
    why = not_writable_reason(path)
    try:
        conn = _connect(path, None, any_thread) if why is None else _open_read_only(path, why, any_thread)
    except sqlite3.Error as exc:
        if _header(path) != SQLITE_MAGIC:
            raise StorageError(f"{path}: not an mfgait study (not an SQLite database file)") from None
        raise StorageError(f"{path}: cannot open the study database ({exc})") from exc
    try:
        try:
            tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        except sqlite3.DatabaseError:
            if _header(path) != SQLITE_MAGIC:
                raise StorageError(f"{path}: not an mfgait study (not an SQLite database file)") from None
            raise
        if "meta" not in tables or "trials" not in tables:
            raise StorageError(f"{path}: not an mfgait study (an SQLite file without mfgait's meta/trials tables)")
        meta = {r["key"]: r["value"] for r in conn.execute("SELECT key, value FROM meta")}
        if meta.get("app") != APP_ID:
            raise StorageError(f"{path}: not an mfgait study (meta.app = {meta.get('app')!r}, expected {APP_ID!r})")
        version = meta.get("schema_version")
        if version not in READABLE_VERSIONS:
            raise StorageError(
                f"{path}: study schema version {version!r} is not supported by this mfgait "
                f"(supports {', '.join(READABLE_VERSIONS)})"
            )
        check = conn.execute("PRAGMA quick_check").fetchone()[0]
        if check != "ok":
            raise StorageError(f"{path}: the study database is corrupt ({check})")
        if why is None:
            conn.execute("PRAGMA journal_mode = WAL")
            conn.execute("PRAGMA synchronous = FULL")
            _migrate(conn, str(version))
    except sqlite3.Error as exc:
        conn.close()
        raise StorageError(f"{path}: the study database is corrupt or unreadable ({exc})") from exc
    except StorageError:
        conn.close()
        raise
    return conn


def _header(path: Path) -> bytes:
    try:
        with open(path, "rb") as fh:
            return fh.read(len(SQLITE_MAGIC))
    except OSError as exc:
        raise StorageError(f"{path}: cannot read the study file: {exc}") from exc


def read_meta(conn: sqlite3.Connection, path: Path) -> dict[str, object]:
    """All meta values, JSON-decoded (``app`` and ``schema_version`` are left as text)."""
    out: dict[str, object] = {}
    for row in conn.execute("SELECT key, value FROM meta"):
        key, value = row["key"], row["value"]
        if key in ("app", "schema_version"):
            out[key] = value
            continue
        try:
            out[key] = json.loads(value)
        except json.JSONDecodeError as exc:
            raise StorageError(f"{path}: meta field {key!r} is not valid JSON ({exc})") from exc
    return out


@contextlib.contextmanager
def write_transaction(conn: sqlite3.Connection, path: Path) -> Iterator[sqlite3.Connection]:
    """``BEGIN IMMEDIATE`` ... ``COMMIT`` (rolled back on any error, so a failed write changes nothing), then a
    checkpoint of the write-ahead log into the ``.db`` file (see the module docstring)."""
    why = getattr(conn, "read_only", None)
    if why:
        raise StorageError(f"{path}: cannot write to this study: {why} (it was opened for reading only; copy it "
                           "to a writable folder to go on with it)")
    try:
        conn.execute("BEGIN IMMEDIATE")
    except sqlite3.Error as exc:
        raise StorageError(f"{path}: cannot start a write transaction ({exc})") from exc
    try:
        yield conn
    except sqlite3.Error as exc:
        with contextlib.suppress(sqlite3.Error):
            conn.execute("ROLLBACK")
        raise StorageError(f"{path}: cannot write to the study database ({exc}); nothing was changed") from exc
    except BaseException:
        with contextlib.suppress(sqlite3.Error):
            conn.execute("ROLLBACK")
        raise
    try:
        conn.execute("COMMIT")
    except sqlite3.Error as exc:
        with contextlib.suppress(sqlite3.Error):
            conn.execute("ROLLBACK")
        raise StorageError(f"{path}: cannot commit ({exc})") from exc
    with contextlib.suppress(sqlite3.Error):  # the commit stands; a busy checkpoint is retried after the next one
        conn.execute("PRAGMA wal_checkpoint(PASSIVE)").fetchone()


def encode(obj: Any, what: str, path: Path) -> str:
    """:func:`dumps` of a value given to the study; a value JSON cannot hold is a StudyInputError naming ``what``."""
    try:
        return dumps(obj)
    except (TypeError, ValueError) as exc:
        raise StudyInputError(f"{path}: {what} must be JSON-serializable ({exc})") from exc


class StudyStore:
    """The named operations on one open study file: reads, and writes that are each one transaction
    (:func:`write_transaction`: committed, and the log checkpointed, before the call returns).

    Values arrive already validated and, where they are JSON columns given by the user (``user_attrs``,
    ``raw``), already encoded (:func:`encode`), so that a refused value is refused before anything is written.
    """

    def __init__(self, conn: StudyConnection, path: Path) -> None:
        self.conn = conn
        self._snapshot: list[Trial] | None = None  # set by snapshot()
        self.path = path
        columns = {r["name"] for r in conn.execute("PRAGMA table_info(trials)")}
        #: a read-only file older than schema 3 has no ``fitted_spec`` column (it is not upgraded)
        self._fitted_column = "fitted_spec" in columns
        #: a read-only file older than schema 4 has no change counter (:meth:`changes_since` answers None)
        self._changed_column = "changed" in columns

    @property
    def read_only(self) -> str | None:
        """Why this study cannot be written (it was opened read-only), or None."""
        return getattr(self.conn, "read_only", None)

    def close(self) -> None:
        self.conn.close()

    def data_version(self) -> int:
        """``PRAGMA data_version``: changes when another connection has committed since the last call."""
        return int(self.conn.execute("PRAGMA data_version").fetchone()[0])

    # ------------------------------------------------------------------ meta
    def meta(self) -> dict[str, object]:
        return read_meta(self.conn, self.path)

    def stop_reason(self) -> str | None:
        row = self.conn.execute("SELECT value FROM meta WHERE key = 'stop_reason'").fetchone()
        try:
            return None if row is None else json.loads(row["value"])
        except ValueError as exc:
            raise StorageError(f"{self.path}: meta field 'stop_reason' is not valid JSON ({exc})") from exc

    def record_stop_reason(self, reason: str) -> None:
        with write_transaction(self.conn, self.path) as c:
            c.execute("UPDATE meta SET value = ? WHERE key = 'stop_reason'", (dumps(reason),))

    # ------------------------------------------------------------------ reading trials
    @contextlib.contextmanager
    def snapshot(self, study_id: str | None, trials: list[Trial] | None = None) -> Iterator[None]:
        """Within the block :meth:`trials` answers from one read of all trials (the trials are frozen), or from
        ``trials`` (all of this study's trials, by number, as a :class:`~mfgait.study.mirror.TrialMirror` holds
        them), for a reader that asks for them several times and wants one consistent view (the dashboard's
        documents). For reading only: a write inside the block would not be seen by it."""
        self._snapshot = None
        self._snapshot = self.trials(study_id) if trials is None else list(trials)
        try:
            yield
        finally:
            self._snapshot = None

    def trials(self, study_id: str | None, states: tuple[str, ...] | None = None, number: int | None = None
               ) -> list[Trial]:
        """The trials (all, those in ``states``, or trial ``number``), by number; a damaged row is a StorageError."""
        snap = self._snapshot
        if snap is not None:
            return [t for t in snap if (states is None or t.state in states) and (number is None or t.number == number)]
        where, args = [], []
        if states is not None:
            where.append(f"state IN ({', '.join('?' * len(states))})")
            args.extend(states)
        if number is not None:
            where.append("number = ?")
            args.append(int(number))
        sql = "SELECT * FROM trials " + ("WHERE " + " AND ".join(where) if where else "") + " ORDER BY number"
        try:
            return [Trial.from_row(r, study_id) for r in self.conn.execute(sql, args)]
        except StorageError as exc:
            raise StorageError(f"{self.path}: {exc}; the study file was damaged (edited by hand?)") from None

    def changes_since(self, study_id: str | None, last: int) -> tuple[list[Trial], int, int] | None:
        """The trials whose ``changed`` is above ``last`` (inserted or updated since the reader saw change
        ``last``; -1: all), the newest change number and the number of trials, from one read transaction; None
        for a file without the change counter (a read-only file older than schema 4)."""
        if not self._changed_column:
            return None
        sql = "SELECT * FROM trials WHERE changed > ? ORDER BY number"
        try:
            if self.conn.in_transaction:  # inside a caller's transaction: its view is already one read
                return self._changes(sql, study_id, last)
            self.conn.execute("BEGIN")  # deferred: a read transaction, so the rows, maximum and count agree
            try:
                return self._changes(sql, study_id, last)
            finally:
                self.conn.execute("COMMIT")
        except StorageError as exc:
            raise StorageError(f"{self.path}: {exc}; the study file was damaged (edited by hand?)") from None

    def _changes(self, sql: str, study_id: str | None, last: int) -> tuple[list[Trial], int, int]:
        rows = [Trial.from_row(r, study_id) for r in self.conn.execute(sql, (int(last),))]
        newest, n = self.conn.execute("SELECT (SELECT COALESCE(MAX(changed), 0) FROM trials), "
                                      "(SELECT COUNT(*) FROM trials)").fetchone()
        return rows, int(newest), int(n)

    def count(self) -> int:
        return int(self.conn.execute("SELECT COUNT(*) FROM trials").fetchone()[0])

    def next_number(self) -> int:
        """The number the next trial gets (0, 1, 2, ... in creation order)."""
        row = self.conn.execute("SELECT MAX(number) FROM trials").fetchone()
        return 0 if row[0] is None else int(row[0]) + 1

    def has_waiting(self) -> bool:
        return self.conn.execute("SELECT 1 FROM trials WHERE state = ? LIMIT 1",
                                 (TrialState.WAITING,)).fetchone() is not None

    def latest_fitted_spec(self) -> dict | None:
        """The ``fitted_spec`` of the newest trial that has one (any state), or None."""
        if self._fitted_column:
            row = self.conn.execute("SELECT fitted_spec FROM trials WHERE fitted_spec IS NOT NULL "
                                    "ORDER BY number DESC LIMIT 1").fetchone()
            return None if row is None else json.loads(row[0])
        for (info,) in self.conn.execute("SELECT info FROM trials ORDER BY number DESC"):  # read-only old file
            spec = _fitted_spec_of(info)
            if spec is not None:
                return json.loads(spec)
        return None

    # ------------------------------------------------------------------ writing trials
    def _insert(self, c: sqlite3.Connection, number: int, state: str, source: str, params: dict, origin: str,
                info: dict) -> None:
        now = now_iso()
        spec = info.get(info_keys.FITTED_SPEC)
        c.execute(
            "INSERT INTO trials (number, state, source, params, origin, created, started, info, fitted_spec) "
            "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
            (number, state, source, dumps(params), origin, now, now if state == TrialState.RUNNING else None,
             dumps(info), dumps(spec) if isinstance(spec, dict) else None),
        )

    def add_trial(self, state: str, source: str, params: dict, origin: str, info: dict,
                  number: int | None = None) -> int:
        """Insert a new trial (state waiting or running) and return its number: the next one, or ``number``,
        which must still be the next one when the write lock is held (else another process wrote meanwhile)."""
        with write_transaction(self.conn, self.path) as c:
            nxt = self.next_number()
            if number is not None and nxt != number:
                raise StorageError(f"{self.path}: another process wrote to the study during ask(); one writer only")
            self._insert(c, nxt, state, source, params, origin, info)
        return nxt

    def add_complete_trial(self, source: str, params: dict, origin: str, info: dict, value: float,
                           user_attrs: str) -> int:
        """Insert an already evaluated trial as complete (one transaction) and return its number."""
        with write_transaction(self.conn, self.path) as c:
            number = self.next_number()
            self._insert(c, number, TrialState.RUNNING, source, params, origin, info)
            c.execute("UPDATE trials SET state = ?, value = ?, finished = ?, user_attrs = ? WHERE number = ?",
                      (TrialState.COMPLETE, float(value), now_iso(), user_attrs, number))
        return number

    def claim_waiting(self) -> int | None:
        """Move the oldest waiting trial to running in one write transaction and return its number (None if
        there is none). The select and the update run under the same write lock and the update must change
        exactly one row, so two processes never claim the same enqueued trial."""
        if not self.has_waiting():
            return None
        with write_transaction(self.conn, self.path) as c:
            row = c.execute("SELECT number FROM trials WHERE state = ? ORDER BY number LIMIT 1",
                            (TrialState.WAITING,)).fetchone()
            if row is None:
                return None
            cur = c.execute("UPDATE trials SET state = ?, started = ? WHERE number = ? AND state = ?",
                            (TrialState.RUNNING, now_iso(), row[0], TrialState.WAITING))
            if cur.rowcount != 1:
                raise StorageError(f"{self.path}: trial {row[0]} was claimed by another writer")
        return int(row[0])

    def finish_trial(self, number: int, state: str, value: float | None, reason: str | None,
                     user_attrs: str | None, raw: str | None) -> None:
        """Close an open (waiting or running) trial as ``state``; ``user_attrs``/``raw`` (JSON text) replace the
        stored ones unless None. Another writer having finished it first is a TrialStateError."""
        with write_transaction(self.conn, self.path) as c:
            cur = c.execute(
                "UPDATE trials SET state = ?, value = ?, reason = ?, finished = ?, "
                "started = COALESCE(started, ?), user_attrs = COALESCE(?, user_attrs), raw = COALESCE(?, raw) "
                "WHERE number = ? AND state IN (?, ?)",
                (state, value, reason, now_iso(), now_iso(), user_attrs, raw, number, *TrialState.OPEN),
            )
            if cur.rowcount != 1:
                raise TrialStateError(f"{self.path}: trial {number} was finished by another writer")

    def exclude_trial(self, number: int, reason: str, user_attrs: str) -> None:
        """Move a complete trial to ``excluded`` with its reason and new user_attrs (JSON text)."""
        with write_transaction(self.conn, self.path) as c:
            cur = c.execute("UPDATE trials SET state = ?, reason = ?, user_attrs = ? WHERE number = ? AND state = ?",
                            (TrialState.EXCLUDED, reason, user_attrs, number, TrialState.COMPLETE))
            if cur.rowcount != 1:
                raise TrialStateError(f"{self.path}: trial {number} was changed by another writer")

    def update_user_attrs(self, number: int, update: Callable[[str, str, dict], str]) -> None:
        """Read-modify-write of a trial's user_attrs inside one write transaction (no lost update between
        processes): ``update(state, source, user_attrs)`` returns the new user_attrs as JSON text, or raises
        (then nothing is written)."""
        with write_transaction(self.conn, self.path) as c:
            row = c.execute("SELECT state, source, user_attrs FROM trials WHERE number = ?", (number,)).fetchone()
            text = update(row["state"], row["source"], json.loads(row["user_attrs"]))
            c.execute("UPDATE trials SET user_attrs = ? WHERE number = ?", (text, number))
