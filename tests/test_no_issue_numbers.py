"""Folders, files, code, comments and docstrings are named by topic, never by a tracker number: no "issue 9",
"issue-4" or "benchmarks/issue9/" in src/, tests/, the benchmark scripts and configs, or the examples (the
docs may keep a history section)."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PATTERN = re.compile(r"issue[ #_-]*[0-9]", re.IGNORECASE)
SUFFIXES = {".py", ".sh", ".toml", ".xml", ".txt", ".js", ".html", ".css"}


def files() -> list[Path]:
    out = []
    for top in ("src", "tests", "benchmarks"):
        out += [f for f in (ROOT / top).rglob("*") if f.is_file() and f.suffix in SUFFIXES]
    return sorted(f for f in out if "__pycache__" not in f.parts)


def test_no_issue_numbers_in_code_or_file_names():
    hits = []
    for f in files():
        rel = f.relative_to(ROOT)
        if PATTERN.search(str(rel)):
            hits.append(f"{rel}: the file name")
        if f.name == Path(__file__).name:
            continue
        for n, line in enumerate(f.read_text(errors="replace").splitlines(), 1):
            if PATTERN.search(line):
                hits.append(f"{rel}:{n}: {line.strip()[:100]}")
    assert not hits, "tracker numbers (say what they meant instead):\n" + "\n".join(hits)
