"""Replay: small fixed foot2d, gait4d and benchmark studies give the same trials, bit for bit, as recorded.

A refactor must keep this passing. A deliberate behaviour change regenerates the record in its own commit
(``python tests/replay_studies.py --write``) and says so in the commit message. The record holds on the
machine it was made on (BLAS, CPU); elsewhere the test skips and names the command that re-records it.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import replay_studies  # noqa: E402


def _diff(a, b, path="") -> str | None:
    """The first place where two JSON values differ (exact: floats compared by their value, i.e. bits)."""
    if type(a) is not type(b):
        return f"{path}: {a!r} != {b!r}"
    if isinstance(a, dict):
        if a.keys() != b.keys():
            return f"{path}: keys {sorted(a.keys() ^ b.keys())} differ"
        for k in a:
            d = _diff(a[k], b[k], f"{path}.{k}")
            if d:
                return d
        return None
    if isinstance(a, list):
        if len(a) != len(b):
            return f"{path}: length {len(a)} != {len(b)}"
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            d = _diff(x, y, f"{path}[{i}]")
            if d:
                return d
        return None
    if a != b and not (isinstance(a, float) and a != a and b != b):  # NaN == NaN here
        return f"{path}: {a!r} != {b!r}"
    return None


def test_replay_matches_golden(tmp_path: Path) -> None:
    golden = json.loads(replay_studies.GOLDEN.read_text())
    here = replay_studies.fingerprint()
    if here != golden["fingerprint"]:
        pytest.skip(f"replay golden was recorded on another machine ({golden['fingerprint']}, here {here}); "
                    f"bit-for-bit replay needs the same one: re-record it at the base commit with "
                    f"`{replay_studies.REGENERATE}` before comparing a change")
    out = tmp_path / "replay.json"
    env = dict(os.environ, PYTHONPATH=str(HERE.parent / "src") + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.run([sys.executable, str(HERE / "replay_studies.py"), "--out", str(out)], env=env,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    now = json.loads(out.read_text())
    diff = _diff(golden["runs"], now["runs"], "runs")
    assert diff is None, (f"replay differs from tests/data/replay_golden.json at {diff}; if the change is "
                          f"deliberate, regenerate with `{replay_studies.REGENERATE}` in its own commit")
