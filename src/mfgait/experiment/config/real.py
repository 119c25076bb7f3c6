"""``[real]``: how a real experiment is run (the backend, its command, the proxy's world)."""

from __future__ import annotations

import shlex
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mfgait.errors import ConfigError
from mfgait.experiment.config.table import Table
from mfgait.experiment.config.worlds import sensing_and_protocol, world_table

BACKENDS = ("proxy", "operator", "command", "sim")
PARAMS_VIA = ("file", "stdin")


@dataclass
class RealConfig:
    """[real]: how a real experiment is run."""

    backend: str = "proxy"
    command: list[str] | None = None
    params_via: str = "file"  # "file" (path as last argument / {params}) or "stdin"
    timeout: float | None = None
    grace_seconds: float = 5.0  # command: SIGINT -> SIGTERM -> SIGKILL steps when its process group is stopped
    world: dict[str, Any] = field(default_factory=dict)  # proxy world overrides
    asynchronous: bool = False  # key "async": simulations go on while a real trial is out (async_loop)


def parse_real(data: Any, path: Path) -> RealConfig:
    d = RealConfig()
    rt = Table(path, "real", data)
    backend = rt.string("backend", d.backend, BACKENDS)
    command = _command(rt, backend)
    real = RealConfig(
        backend=backend,
        command=command,
        params_via=rt.string("params_via", d.params_via, PARAMS_VIA),
        timeout=rt.number("timeout", d.timeout, positive=True),
        grace_seconds=rt.number("grace_seconds", d.grace_seconds, positive=True),
        world=world_table(rt, path.parent),
        asynchronous=rt.boolean("async", d.asynchronous),
    )
    real.world = sensing_and_protocol(rt, real.world)
    rt.finish()
    return real


def _command(t: Table, backend: str) -> list[str] | None:
    value = t.raw("command")
    if value is None:
        if backend == "command":
            raise ConfigError(f"{t.where('command')}: missing; backend 'command' needs the command line to run")
        return None
    if isinstance(value, str):
        try:
            parts = shlex.split(value)
        except ValueError as exc:
            raise t.error("command", value, f"cannot split into words: {exc}") from None
    elif isinstance(value, list) and all(isinstance(v, str) for v in value):
        parts = list(value)
    else:
        raise t.error("command", value, "expected a string or a list of strings")
    if not parts:
        raise t.error("command", value, "empty command")
    return parts
