"""The log of one walking trial (simulated or real) and its CSV / npz files.

A :class:`TrialLog` holds per-sample arrays (time in seconds, strictly increasing; gait phase; measured and
expected fused pitch and roll; optionally the feedback vector ``e``, commanded and measured joint angles
and the trunk position) and per-trial facts (start of the forward phase, fall flag and time, free-form
``meta``).

CSV layout written by :meth:`TrialLog.save_csv` (read back by :meth:`TrialLog.load_csv`, and accepted by the
real-robot reader :func:`mfgait.cost.logfile.read_log`)::

    # mfgait trial log v1
    # forward_start: 3.0          (header values are JSON)
    # fell: false
    # fall_time: null
    # meta: {"world": "sim", "seed": 3}
    t,phase,fused_pitch,fused_roll,exp_pitch,exp_roll,e_P_pitch,...,q_cmd_0,...,q_meas_0,...,trunk_x,trunk_y,trunk_z
    0.01,0.075,...

:func:`read_csv_table` is the validating low-level reader shared with the real-log format; its errors are
:class:`~mfgait.errors.LogFormatError` naming the file, line, column and value.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mfgait.errors import LogFormatError

__all__ = ["TrialLog", "CsvTable", "read_csv_table", "E_COLUMNS", "N_JOINTS"]

E_COLUMNS: tuple[str, ...] = ("e_P_pitch", "e_P_roll", "e_I_pitch", "e_I_roll", "e_D_pitch", "e_D_roll")
N_JOINTS = 20
_BASE = ("t", "phase", "fused_pitch", "fused_roll", "exp_pitch", "exp_roll")
_MAGIC = "mfgait trial log v1"


def _as_1d(name: str, v, n: int | None) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    if a.ndim != 1:
        raise LogFormatError(f"TrialLog.{name} must be 1-D, got shape {a.shape}")
    if n is not None and a.size != n:
        raise LogFormatError(f"TrialLog.{name} has {a.size} samples, t has {n}")
    return a


def _as_2d(name: str, v, n: int, width: int | None) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    if a.ndim != 2 or a.shape[0] != n or (width is not None and a.shape[1] != width):
        want = f"({n}, {width})" if width is not None else f"({n}, k)"
        raise LogFormatError(f"TrialLog.{name} must have shape {want}, got {a.shape}")
    return a


@dataclass(kw_only=True)
class TrialLog:
    """Per-sample arrays and per-trial facts of one trial (angles in rad, time in s, positions in m)."""

    t: np.ndarray
    fused_pitch: np.ndarray
    fused_roll: np.ndarray
    exp_pitch: np.ndarray
    exp_roll: np.ndarray
    phase: np.ndarray | None = None
    e: np.ndarray | None = None  # (n, 6) in E_COLUMNS order: P_pitch, P_roll, I_pitch, I_roll, D_pitch, D_roll
    q_cmd: np.ndarray | None = None  # (n, 20) commanded joint angles
    q_meas: np.ndarray | None = None  # (n, 20) measured joint angles
    trunk_pos: np.ndarray | None = None  # (n, 3) trunk position in the world
    forward_start: float | None = None  # time at which the forward walking phase starts
    fell: bool = False
    fall_time: float | None = None
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.t = _as_1d("t", self.t, None)
        n = self.t.size
        if n == 0:
            raise LogFormatError("TrialLog has no samples")
        for name in ("fused_pitch", "fused_roll", "exp_pitch", "exp_roll"):
            setattr(self, name, _as_1d(name, getattr(self, name), n))
        if self.phase is not None:
            self.phase = _as_1d("phase", self.phase, n)
        if self.e is not None:
            self.e = _as_2d("e", self.e, n, 6)
        for name in ("q_cmd", "q_meas"):
            if getattr(self, name) is not None:
                setattr(self, name, _as_2d(name, getattr(self, name), n, None))
        if self.trunk_pos is not None:
            self.trunk_pos = _as_2d("trunk_pos", self.trunk_pos, n, 3)
        for name in ("t", "fused_pitch", "fused_roll", "exp_pitch", "exp_roll"):
            a = getattr(self, name)
            bad = np.flatnonzero(~np.isfinite(a))
            if bad.size:
                raise LogFormatError(f"TrialLog.{name}[{bad[0]}] is not finite: {float(a[bad[0]])!r}")
        if n > 1:
            dt = np.diff(self.t)
            bad = np.flatnonzero(dt <= 0)
            if bad.size:
                k = int(bad[0]) + 1
                raise LogFormatError(
                    f"TrialLog.t must be strictly increasing: t[{k}] = {float(self.t[k])!r} "
                    f"after t[{k - 1}] = {float(self.t[k - 1])!r}"
                )
        self.fell = bool(self.fell)
        self.forward_start = None if self.forward_start is None else float(self.forward_start)
        self.fall_time = None if self.fall_time is None else float(self.fall_time)
        self.meta = dict(self.meta)

    # ---------------------------------------------------------------------------------------------- views
    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.t.size)

    @property
    def duration(self) -> float:
        """Time from the first to the last sample."""
        return float(self.t[-1] - self.t[0])

    @property
    def dev_pitch(self) -> np.ndarray:
        """Measured minus expected fused pitch."""
        return self.fused_pitch - self.exp_pitch

    @property
    def dev_roll(self) -> np.ndarray:
        """Measured minus expected fused roll."""
        return self.fused_roll - self.exp_roll

    # ---------------------------------------------------------------------------------------------- CSV
    def columns(self) -> dict[str, np.ndarray]:
        """All per-sample data as named 1-D columns (the CSV layout)."""
        cols: dict[str, np.ndarray] = {"t": self.t}
        if self.phase is not None:
            cols["phase"] = self.phase
        for name in ("fused_pitch", "fused_roll", "exp_pitch", "exp_roll"):
            cols[name] = getattr(self, name)
        if self.e is not None:
            for k, name in enumerate(E_COLUMNS):
                cols[name] = self.e[:, k]
        for prefix in ("q_cmd", "q_meas"):
            a = getattr(self, prefix)
            if a is not None:
                for k in range(a.shape[1]):
                    cols[f"{prefix}_{k}"] = a[:, k]
        if self.trunk_pos is not None:
            for k, ax in enumerate("xyz"):
                cols[f"trunk_{ax}"] = self.trunk_pos[:, k]
        return cols

    def header(self) -> dict[str, object]:
        """Per-trial facts written as ``# key: json`` header lines."""
        return {
            "forward_start": self.forward_start,
            "fell": self.fell,
            "fall_time": self.fall_time,
            "meta": self.meta,
        }

    def save_csv(self, path: str | Path) -> Path:
        """Write the log as CSV (see the module docstring); returns the path."""
        path = Path(path)
        cols = self.columns()
        names = list(cols)
        data = np.column_stack([cols[k] for k in names])
        with open(path, "w", newline="") as fh:
            fh.write(f"# {_MAGIC}\n")
            for k, v in self.header().items():
                fh.write(f"# {k}: {json.dumps(v, default=_json_default)}\n")
            fh.write(",".join(names) + "\n")
            for row in data:
                fh.write(",".join(repr(float(v)) for v in row) + "\n")
        return path

    @classmethod
    def load_csv(cls, path: str | Path) -> TrialLog:
        """Read a CSV written by :meth:`save_csv` (strict: the required columns must be present)."""
        table = read_csv_table(path)
        return cls.from_columns(table.header, table.columns, source=str(path))

    @classmethod
    def from_columns(cls, header: dict[str, object], cols: dict[str, np.ndarray], source: str = "log") -> TrialLog:
        """Build from named columns (the CSV layout) and header facts."""
        for name in ("t", "fused_pitch", "fused_roll", "exp_pitch", "exp_roll"):
            if name not in cols:
                raise LogFormatError(f"{source}: missing column {name!r} (have: {', '.join(cols)})")

        def stack(prefix: str) -> np.ndarray | None:
            ks = []
            while f"{prefix}_{len(ks)}" in cols:
                ks.append(f"{prefix}_{len(ks)}")
            return np.column_stack([cols[k] for k in ks]) if ks else None

        e = None
        if any(c in cols for c in E_COLUMNS):
            missing = [c for c in E_COLUMNS if c not in cols]
            if missing:
                raise LogFormatError(f"{source}: missing column {missing[0]!r} (the e columns come as a set of 6)")
            e = np.column_stack([cols[c] for c in E_COLUMNS])
        trunk = None
        if any(f"trunk_{a}" in cols for a in "xyz"):
            missing = [f"trunk_{a}" for a in "xyz" if f"trunk_{a}" not in cols]
            if missing:
                raise LogFormatError(f"{source}: missing column {missing[0]!r}")
            trunk = np.column_stack([cols[f"trunk_{a}"] for a in "xyz"])
        meta = header.get("meta", {})
        if not isinstance(meta, dict):
            raise LogFormatError(f"{source}: header 'meta' must be a JSON object, got {meta!r}")
        try:
            return cls(
                t=cols["t"],
                phase=cols.get("phase"),
                fused_pitch=cols["fused_pitch"],
                fused_roll=cols["fused_roll"],
                exp_pitch=cols["exp_pitch"],
                exp_roll=cols["exp_roll"],
                e=e,
                q_cmd=stack("q_cmd"),
                q_meas=stack("q_meas"),
                trunk_pos=trunk,
                forward_start=_opt_float(header.get("forward_start"), "forward_start", source),
                fell=_as_bool(header.get("fell", False), "fell", source),
                fall_time=_opt_float(header.get("fall_time"), "fall_time", source),
                meta=meta,
            )
        except LogFormatError as exc:
            raise LogFormatError(f"{source}: {exc}") from None

    # ---------------------------------------------------------------------------------------------- npz
    def save_npz(self, path: str | Path) -> Path:
        """Write the log as a compressed ``.npz`` (header facts as a JSON string)."""
        path = Path(path)
        arrays = {k: v for k, v in self.columns().items()}
        arrays["__header__"] = np.array(json.dumps(self.header(), default=_json_default))
        with open(path, "wb") as fh:
            np.savez_compressed(fh, **arrays)
        return path

    @classmethod
    def load_npz(cls, path: str | Path) -> TrialLog:
        """Read a file written by :meth:`save_npz`."""
        try:
            with np.load(path, allow_pickle=False) as z:
                header = json.loads(str(z["__header__"]))
                cols = {k: np.asarray(z[k], dtype=float) for k in z.files if k != "__header__"}
        except (OSError, KeyError, ValueError) as exc:
            raise LogFormatError(f"{path}: not a readable trial-log npz file ({exc})") from None
        return cls.from_columns(header, cols, source=str(path))


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON-serializable: {type(o).__name__}")


def _opt_float(v, name: str, source: str) -> float | None:
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise LogFormatError(f"{source}: header {name!r} must be a finite number or null, got {v!r}")
    return float(v)


def _as_bool(v, name: str, source: str) -> bool:
    if isinstance(v, bool):
        return v
    raise LogFormatError(f"{source}: header {name!r} must be true or false, got {v!r}")


@dataclass
class CsvTable:
    """A parsed CSV log: header facts, numeric columns, column names in file order, and the file line
    number (1-based) of the first data row, so that row ``k`` is on line ``first_line + k``."""

    path: Path
    header: dict[str, object]
    columns: dict[str, np.ndarray]
    names: list[str]
    first_line: int

    def line_of(self, row: int) -> int:
        """File line number of data row ``row`` (0-based)."""
        return self.first_line + int(row)


def read_csv_table(path: str | Path) -> CsvTable:
    """Read a CSV with ``# key: value`` header lines, one column-name row and numeric rows.

    Header values are parsed as JSON when
    possible, else kept as stripped strings. Raises LogFormatError (naming the file, line and column) for an
    unreadable or empty file, duplicate or empty column names, no data rows, a row with the wrong number of
    fields (``truncated file`` when it is the last line and the file does not end in a newline), a value that
    is not a number, and NaN or infinite values.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise LogFormatError(f"{path}: cannot read log file: {exc}") from None
    if not text.strip():
        raise LogFormatError(f"{path}: empty file")
    lines = text.splitlines()
    ends_with_newline = text.endswith("\n") or text.endswith("\r")
    header: dict[str, object] = {}
    k = 0
    while k < len(lines) and (lines[k].startswith("#") or not lines[k].strip()):
        body = lines[k][1:].strip() if lines[k].startswith("#") else ""
        if ":" in body:
            key, _, val = body.partition(":")
            val = val.strip()
            try:
                header[key.strip()] = json.loads(val)
            except json.JSONDecodeError:
                header[key.strip()] = val
        k += 1
    if k >= len(lines):
        raise LogFormatError(f"{path}: empty file (no column header row)")
    names = [c.strip() for c in next(csv.reader([lines[k]]))]
    header_line = k + 1
    if any(not c for c in names):
        raise LogFormatError(f"{path}: line {header_line}: empty column name in header row {lines[k]!r}")
    seen = set()
    for c in names:
        if c in seen:
            raise LogFormatError(f"{path}: line {header_line}: duplicate column {c!r}")
        seen.add(c)
    m = len(names)
    rows: list[list[float]] = []
    data_lines = lines[k + 1 :]
    # drop trailing blank lines
    while data_lines and not data_lines[-1].strip():
        data_lines.pop()
    for j, line in enumerate(data_lines):
        lineno = header_line + 1 + j
        if not line.strip():
            raise LogFormatError(f"{path}: line {lineno}: blank line inside the data")
        fields_ = line.split(",")
        if len(fields_) != m:
            last = j == len(data_lines) - 1
            if last and not ends_with_newline and len(fields_) < m:
                raise LogFormatError(
                    f"{path}: truncated file: last line {lineno} has {len(fields_)} of {m} fields and no newline"
                )
            raise LogFormatError(f"{path}: line {lineno}: has {len(fields_)} fields, expected {m} ({', '.join(names)})")
        row = []
        for c, s in enumerate(fields_):
            s = s.strip()
            try:
                v = float(s)
            except ValueError:
                if j == len(data_lines) - 1 and not ends_with_newline:
                    raise LogFormatError(
                        f"{path}: truncated file: last line {lineno}, column {names[c]!r}: {s!r} is not a number"
                    ) from None
                raise LogFormatError(f"{path}: line {lineno}, column {names[c]!r}: {s!r} is not a number") from None
            if not math.isfinite(v):
                raise LogFormatError(f"{path}: line {lineno}, column {names[c]!r}: value {s!r} is NaN or infinite")
            row.append(v)
        rows.append(row)
    if not rows:
        raise LogFormatError(f"{path}: no data rows after the column header (line {header_line})")
    data = np.asarray(rows, dtype=float)
    cols = {name: data[:, c].copy() for c, name in enumerate(names)}
    return CsvTable(path=path, header=header, columns=cols, names=names, first_line=header_line + 1)
