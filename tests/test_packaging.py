"""Python 3.11 to 3.13, MuJoCo 4.x, a [peers] extra with ranges and a constraints file with
the exact versions of the recorded comparison."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]


def _spec(req: str) -> tuple[str, str]:
    m = re.match(r"^([A-Za-z0-9_.-]+)\s*(.*)$", req)
    assert m, req
    return m.group(1).lower(), m.group(2).replace(" ", "")


def test_python_and_mujoco_ranges():
    assert PROJECT["requires-python"] == ">=3.11"
    deps = dict(_spec(r) for r in PROJECT["dependencies"])
    assert deps["mujoco"] == ">=4.0,<5"
    for v in ("3.11", "3.12", "3.13"):
        assert f"Programming Language :: Python :: {v}" in PROJECT["classifiers"]


def test_peers_extra_has_ranges_and_the_constraints_pin_the_recorded_versions():
    peers = dict(_spec(r) for r in PROJECT["optional-dependencies"]["peers"])
    assert set(peers) == {"torch", "botorch", "gpytorch", "emukit", "gpy"}
    assert all("==" not in s and "<" in s and ">=" in s for s in peers.values()), peers
    pins = {}
    for line in (ROOT / "benchmarks" / "peers" / "constraints.txt").read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            name, _, version = line.partition("==")
            pins[name.lower()] = version
    recorded = re.search(r"versions (numpy .*?), mfgait", (ROOT / "benchmarks" / "RESULTS.md").read_text()).group(1)
    for item in recorded.split(", "):
        name, version = item.split(" ")
        assert pins[name.lower()] == version.split("+")[0], (name, version)
    assert set(peers) <= set(pins)
