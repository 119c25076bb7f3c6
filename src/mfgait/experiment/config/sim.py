"""``[sim]``: the cheap source, the mean or median of ``trials`` simulated trials (thesis 5.1, 5.9, 5.10), where
they run, and the robustness probes."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mfgait.cost.aggregate import AVERAGES
from mfgait.experiment.config.table import Table
from mfgait.experiment.config.worlds import sensing_and_protocol, world_table
from mfgait.experiment.executors import EXECUTORS

SCHEDULER_RE = re.compile(r"^(local|(tcp|tls|ws|wss|ucx|inproc)://\S+)$")

#: The default robustness probe ([sim.probe]): two random pushes on the trunk, each 5-8 N for 0.1-0.2 s from any
#: direction, 1-12 s after walking starts, at least 3 s apart. Smaller than the 10 N x 0.15 s push the reference
#: gains were tuned on (docs/SIM.md), so gains that fall under them are fragile: they would fall on the first
#: unevenness of a lab floor. Chosen after seeing, on the proxy, that gains tuned on flat ground alone fell on a
#: 5 mm strip (docs/RESULTS.md, the robustness section) and that pushes of this size separate those gains from
#: the reference gains (4.8-8 N: reference 0 of 10 falls, the flat-ground optimum 8 of 10).
DEFAULT_PROBE: dict[str, Any] = {
    "pushes": {"count": 2, "force": [5.0, 8.0], "duration": [0.1, 0.2], "direction_deg": [0.0, 360.0],
               "window": [1.0, 12.0], "min_gap": 3.0},
}


@dataclass
class SimConfig:
    """[sim]: the cheap source, the mean or median of ``trials`` simulated trials (5.1, 5.9, 5.10)."""

    trials: int = 5
    average: str = "mean"
    workers: int = 2
    world: dict[str, Any] = field(default_factory=dict)
    runner: str | None = None  # "module:attr" factory of a trial function (custom simulators, tests)
    robot: str | None = None  # robot name or directory (None: the default, igus_hop); goes into both worlds
    executor: str = "process"  # where the trials run: "process" (local pool) or "dask"
    scheduler: str | None = None  # dask: "local" (a LocalCluster started here) or "tcp://host:port"
    #: robustness probes per simulated evaluation (falls = "constraint"): extra runs under ``probe``'s world
    #: overrides that count only towards the evaluation's falls (k of N + probes), never its cost. A config
    #: without a [sim.probe] table gets DEFAULT_PROBE.
    probes: int = 0
    probe: dict[str, Any] = field(default_factory=dict)


def parse_sim(data: Any, path: Path) -> SimConfig:
    """The [sim] table; ``robot`` is the name as written (resolved by :func:`robots.set_robot`), the probes are
    resolved against [cost] falls by :func:`resolve_probes`."""
    d = SimConfig()
    st = Table(path, "sim", data)
    sim = SimConfig(
        trials=st.integer("trials", d.trials, minimum=1),
        average=st.string("average", d.average, AVERAGES),
        workers=st.integer("workers", d.workers, minimum=1),
        world=sensing_and_protocol(st, world_table(st, path.parent)),
        runner=_runner(st),
        executor=st.string("executor", d.executor, EXECUTORS),
        scheduler=st.string("scheduler", d.scheduler),
    )
    sim.robot = st.string("robot", d.robot)
    sim.probes = st.integer("probes", d.probes, minimum=0)
    probe_table = st.table("probe")
    sim.probe = probe_table if st.has("probe") else dict(DEFAULT_PROBE)
    if sim.scheduler is not None and sim.executor != "dask":
        raise st.error("scheduler", sim.scheduler, 'only used with executor = "dask"')
    if sim.executor == "dask":
        sim.scheduler = sim.scheduler or "local"
        if not SCHEDULER_RE.match(sim.scheduler):
            raise st.error("scheduler", sim.scheduler, 'expected "local" or a scheduler address like "tcp://host:8786"')
    st.finish()
    return sim


def resolve_probes(data: Any, path: Path, sim: SimConfig, falls: str) -> None:
    """``[sim] probes`` / ``[sim.probe]``: robustness probes need falls = "constraint" (a probe only adds to the
    fall count); with a custom runner they are off unless asked for (its worlds may not know the probe's keys).
    The probe's world (the sim world plus the probe's overrides) is checked here, not at the first trial."""
    st = Table(path, "sim", data)
    probes_given, probe_given = st.has("probes"), st.has("probe")
    if falls != "constraint" or (sim.runner is not None and not probe_given):
        if probes_given and sim.probes > 0:
            why = ('needs [cost] falls = "constraint" (a probe only counts towards the fall model)'
                   if falls != "constraint" else
                   "with a custom [sim] runner, give the probe's world overrides as [sim.probe] too")
            raise st.error("probes", sim.probes, why)
        sim.probes = 0
    if (sim.probes or probe_given) and sim.runner is None:
        from mfgait.sim.checks import check_world  # loads MuJoCo (mfgait.experiment.config.worlds)

        check_world("sim", {**sim.world, **sim.probe}, st.where("probe"))


def _runner(t: Table) -> str | None:
    value = t.string("runner", None)
    if value is not None and not re.match(r"^[A-Za-z_][\w.]*:[A-Za-z_]\w*$", value):
        raise t.error("runner", value, "expected 'module:attribute'")
    return value
