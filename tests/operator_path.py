"""Helpers for the operator-path tests: a toy experiment config on disk and `mfgait learn` / `evaluate` / `report`
run through the command line (``mfgait.cli.main``) with a scripted console input."""

from __future__ import annotations

import io
import os
import subprocess
import sys
from pathlib import Path

TOY = "mfgait.experiment.toy:toy_runner"


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return repr(v)


def write_config(path: Path, **sections) -> Path:
    """A toy config (sagittal FootAngleY.P/D in [0, 4], J_max real = 30 - 10 + 25 = 45) with ``sections``
    ({section: {key: value}}) merged in."""
    data = {
        "experiment": {"name": "toy", "plane": "sagittal", "seed": 5},
        "parameters": {"FootAngleY.P": [0.0, 4.0], "FootAngleY.D": [0.0, 4.0]},
        "sim": {"trials": 2, "workers": 1, "runner": TOY, "average": "mean"},
        "real": {"backend": "operator"},
        "sources": {"sim": 1.0, "real": 10.0},
        "cost": {"s": 7.5, "gamma": 6.0, "lambda": 0.75, "psi_j": 25.0},
        "model": {"mu_sim": 30.0, "mu_eps": -10.0, "s_tot": 10.0, "kappa": 0.6},
        "stop": {"eps_kld": "none", "max_iter": 2, "max_real": 2},
    }
    for sec, kv in sections.items():
        data.setdefault(sec, {}).update(kv)
    lines = []
    for sec, kv in data.items():
        lines.append(f"[{sec}]")
        for k, v in kv.items():
            key = f'"{k}"' if "." in k else k
            lines.append(f"{key} = {_toml_value(v)}")
        lines.append("")
    path.write_text("\n".join(lines))
    return path


def run_cli(argv: list[str], stdin: str | io.TextIOBase = "", capsys=None) -> tuple[int, str, str]:
    """``mfgait ARGV`` in this process with ``stdin`` as the console input; (exit status, stdout, stderr)."""
    from mfgait.cli import main

    old = sys.stdin
    sys.stdin = io.StringIO(stdin) if isinstance(stdin, str) else stdin
    try:
        code = main([str(a) for a in argv])
    finally:
        sys.stdin = old
    out, err = capsys.readouterr() if capsys is not None else ("", "")
    return code, out, err


def learn_process(cfg: Path, db: Path, *extra, stdin=subprocess.DEVNULL, out: Path) -> subprocess.Popen:
    """``mfgait learn CFG --study DB EXTRA`` as its own process (console input: ``stdin``, /dev/null by default)."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    fh = open(out, "w")  # noqa: SIM115 - closed with the process by the caller's wait
    return subprocess.Popen([sys.executable, "-m", "mfgait.cli", "learn", str(cfg), "--study", str(db),
                             *map(str, extra)], stdin=stdin, stdout=fh, stderr=subprocess.STDOUT, env=env)
