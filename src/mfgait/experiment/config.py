"""Experiment configuration files (TOML), loaded and validated.

A config names the gains to learn and their bounds, the two sources (simulation and the real robot
or its proxy), the cost (thesis Sec. 5.1), the GP hyperparameters (Sec. 5.2) and the stop rule
(Sec. 5.3). See ``docs/config.md`` for every key. Every problem found raises
:class:`mfgait.errors.ConfigError` with the file, the key and the offending value.

Calibration (``mfgait calibrate``) writes a second file next to the config,
``<config>.calibration.toml``, holding a ``[model]`` table and ``[cost] default_cost`` (the measured real
cost of the default gains, which scales the penalty's s and psi_J); :func:`load_config` merges it over the
config's own values unless told not to.
"""

from __future__ import annotations

import copy
import math
import re
import shlex
import tomllib
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from mfgait.errors import ConfigError

ACTIONS = ("ArmAngle", "HipAngle", "FootAngleCts", "FootAngle", "ComShift")
PLANES = {"sagittal": "Y", "lateral": "X"}
TERMS = ("P", "I", "D")
GAIN_NAMES = tuple(f"{a}{p}.{t}" for a in ACTIONS for p in ("X", "Y") for t in TERMS)
_GAIN_RE = re.compile(r"^(ArmAngle|HipAngle|FootAngleCts|FootAngle|ComShift)([XY])\.([PID])$")

BACKENDS = ("proxy", "operator", "command", "sim")
EXECUTORS = ("process", "dask")
SCHEDULER_RE = re.compile(r"^(local|(tcp|tls|ws|wss|ucx|inproc)://\S+)$")
AVERAGES = ("mean", "median")
# = mfgait.bo.kernels.KERNELS (tested equal), not imported from there: mfgait.bo adds 0.7 s to start-up
KERNELS = ("rq", "se", "matern52")
CONFIG_METHODS = ("mfes", "random", "es")
MODEL_PRIORS = ("auto", "data", "config")
KLD_FILTERS = ("smooth", "literal")
CALIBRATION_KEYS = ("mu_sim", "mu_eps", "noise_sim", "noise_real", "s_tot")
FALL_MODES = ("constraint", "clip")
TRANSFORMS = ("log", "identity")


@dataclass(frozen=True)
class Parameter:
    """One learned gain: its name, bounds and (optional) default value used by calibrate."""

    name: str
    low: float
    high: float
    default: float | None = None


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
    #: overrides that count only towards the evaluation's falls (k of N + probes), never its cost
    probes: int = 0
    probe: dict[str, Any] = field(default_factory=dict)


#: The default robustness probe ([sim.probe]): two random pushes on the trunk, each 5-8 N for 0.1-0.2 s from any
#: direction, 1-12 s after walking starts, at least 3 s apart. Smaller than the 10 N x 0.15 s push the reference
#: gains were tuned on (docs/SIM.md), so gains that fall under them are fragile: they would fall on the first
#: unevenness of a lab floor. Chosen after seeing, on the proxy, that gains tuned on flat ground alone fell on a
#: 5 mm strip (docs/RESULTS.md, issue 9) and that pushes of this size separate those gains from the reference
#: gains (4.8-8 N: reference 0 of 10 falls, the flat-ground optimum 8 of 10).
DEFAULT_PROBE: dict[str, Any] = {
    "pushes": {"count": 2, "force": [5.0, 8.0], "duration": [0.1, 0.2], "direction_deg": [0.0, 360.0],
               "window": [1.0, 12.0], "min_gap": 3.0},
}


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


THESIS_DEFAULT_COST = 16.28  # the thesis's real cost of the hand-tuned gains (Sec. 6.2.3), the unit of s and psi_J
S_RATIO = 7.5 / THESIS_DEFAULT_COST  # the thesis's penalty magnitude s = 7.5 over that cost
PSI_J_RATIO = 25.0 / THESIS_DEFAULT_COST  # and its admissible distance psi_J = 25


@dataclass
class CostConfig:
    """[cost]: penalty (5.6), fall clip (5.11, 5.12) and the trial protocol (Sec. 6.1).

    ``s`` and ``psi_j`` are the resolved values: given absolutely, or ``s_ratio`` / ``psi_j_ratio`` times
    ``default_cost`` (the real cost of the default gains, measured by ``mfgait calibrate``); without a
    default cost the ratios apply to the thesis's 16.28 (its own units: s = 7.5, psi_J = 25).
    ``scaled_by`` says which: ``"default_cost"``, ``"thesis"`` or ``"absolute"`` (both given absolutely).
    """

    s: float = 7.5
    gamma: float = 6.0
    lam: float = 0.75
    theta_max: list[float] | None = None  # None: the upper bounds
    psi_j: float = 25.0
    s_ratio: float = S_RATIO
    psi_j_ratio: float = PSI_J_RATIO
    default_cost: float | None = None
    scaled_by: str = "thesis"
    absolute: tuple[str, ...] = ()  # the keys among s, psi_j given absolutely (not scaled by default_cost)
    walk_in_place: float = 3.0
    walk_forward: float = 10.0
    falls: str = "constraint"  # "constraint": a fall is a learned constraint (cost unknown); "clip": J_max (5.12)


@dataclass
class SafetyConfig:
    """[safety]: the fall constraint (``[cost] falls = "constraint"``): a real trial only where the predicted
    P_real(fall) <= p_fall_real; the recommendation only where P_real(fall) <= p_fall_recommend; with
    robustness probes ([sim] probes) both also need P_probe(fall) <= p_probe_fall (mfgait.bo.safety)."""

    p_fall_real: float = 0.05
    p_fall_recommend: float = 0.05
    p_probe_fall: float = 0.1
    fit_fall_model: bool = False  # type-II MAP fit of the fall classifier's lengthscales (mfgait.bo.fall_fit)


@dataclass
class ModelConfig:
    """[model]: GP hyperparameters in the thesis's parametrization (5.13)."""

    kernel: str = "rq"
    s_tot: float = 10.0
    kappa: float = 0.6
    lengthscales: list[float] | None = None  # None: theta_max / 8 per dimension
    alpha: float = 0.25
    noise_sim: float = 0.1298
    noise_real: float = 5.3515
    mu_sim: float = 0.0
    mu_eps: float = 0.0
    fit: bool = True  # MAP refit of lengthscales, signal stds and noises at every proposal (false: thesis, fixed)
    prior: str = "auto"  # centre of the fit's prior: "data" (scaled by the history), "config" (the values above),
    # "auto": "config" when [model] s_tot is set (by the config or a calibration file, i.e. measured), else "data"
    s_tot_given: bool = False
    transform: str | None = None  # "log" (GP of log J) or "identity"; None: log with falls = constraint


@dataclass
class StopConfig:
    """[stop]: KLD threshold with its filter (5.14, 5.15) and hard budgets."""

    eps_kld: float | None = 0.01
    v: float = 0.9
    min_iter: int = 10
    max_iter: int | None = 100
    max_real: int | None = 20
    max_cost: float | None = None
    filter: str = "smooth"  # "smooth": weight v on the previous filtered KLD; "literal": (5.15) as printed


@dataclass
class CalibrateConfig:
    """[calibrate]: how many evaluations ``mfgait calibrate`` makes (Sec. 5.2)."""

    sim_evals: int = 5
    real_evals: int = 5
    spread_evals: int = 8  # sim evaluations at random points in the box, for the signal std


@dataclass
class ExperimentConfig:
    path: Path
    name: str
    plane: str
    seed: int
    method: str
    parameters: list[Parameter]
    fixed_gains: dict[str, float]
    sim: SimConfig
    real: RealConfig
    costs: dict[str, float]
    cost: CostConfig
    model: ModelConfig
    stop: StopConfig
    calibrate: CalibrateConfig
    calibration_path: Path | None = None  # the calibration file merged in, if any
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    source_rule: str = "threshold"  # [sources] rule: MF-ES's source choice (mfgait.bo.methods.MultiFidelityES)

    @property
    def transform(self) -> str:
        """The cost GP's output transform: ``[model] transform``, else log with falls as a constraint (the
        cost is then a positive measured integral) and identity with the thesis's clip."""
        if self.model.transform is not None:
            return self.model.transform
        return "log" if self.cost.falls == "constraint" else "identity"

    @property
    def names(self) -> list[str]:
        return [p.name for p in self.parameters]

    @property
    def bounds(self) -> list[tuple[float, float]]:
        return [(p.low, p.high) for p in self.parameters]

    @property
    def theta_max(self) -> list[float]:
        return list(self.cost.theta_max) if self.cost.theta_max is not None else [p.high for p in self.parameters]

    @property
    def lengthscales(self) -> list[float]:
        if self.model.lengthscales is not None:
            return list(self.model.lengthscales)
        return [abs(t) / 8.0 for t in self.theta_max]  # Sec. 5.2: l_i = theta_i,max / 8

    def gains(self, params: dict[str, float]) -> dict[str, float]:
        """The full gain set of a trial: the fixed gains plus the learned ones."""
        out = dict(self.fixed_gains)
        out.update({k: float(v) for k, v in params.items()})
        return out

    @property
    def model_prior(self) -> str:
        """The resolved [model] prior: "data" or "config" ("auto": "config" when s_tot was given or calibrated)."""
        if self.model.prior == "auto":
            return "config" if self.model.s_tot_given else "data"
        return self.model.prior

    def model_spec(self):
        """The :class:`mfgait.bo.ModelSpec` of this config (5.13: s_sim = kappa s_tot, s_eps = s_tot sqrt(1-k^2))."""
        from mfgait.bo import ModelSpec

        m = self.model
        # the data prior centres the lengthscales at width/4 unless the config gives them (mfgait.bo.hyperfit)
        data_prior = m.fit and self.model_prior == "data"
        return ModelSpec.from_thesis(
            m.s_tot,
            m.kappa,
            kernel=m.kernel,
            lengthscales=None if data_prior and m.lengthscales is None else self.lengthscales,
            alpha=m.alpha,
            mean_sim=m.mu_sim,
            mean_err=m.mu_eps,
            noise_sim=m.noise_sim,
            noise_real=m.noise_real,
            fit=m.fit,
            prior="data" if self.model_prior == "data" else "spec",
        )

    def stop_rule(self):
        from mfgait.bo import StopRule

        s = self.stop
        return StopRule(
            eps_kld=s.eps_kld, min_iter=s.min_iter, v=s.v, max_iter=s.max_iter, max_real=s.max_real,
            max_cost=s.max_cost, filter=s.filter,
        )

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able summary (stored with a study so that a report can show the setup)."""
        d = asdict(self)
        d["path"] = str(self.path)
        d["calibration_path"] = str(self.calibration_path) if self.calibration_path else None
        d["parameters"] = [asdict(p) for p in self.parameters]
        return d


def calibration_path_for(config_path: str | Path) -> Path:
    """Where ``mfgait calibrate`` writes, and ``mfgait learn`` reads, a config's calibration."""
    p = Path(config_path)
    return p.with_name(p.stem + ".calibration.toml")


# --------------------------------------------------------------------------------------------- helpers


class _Table:
    """One TOML table being read; remembers which keys were used so unknown ones are an error."""

    def __init__(self, file: Path, name: str, data: Any):
        self.file = file
        self.name = name
        if not isinstance(data, dict):
            raise ConfigError(f"{file}: [{name}] must be a table, got {data!r}")
        self.data = data
        self.used: set[str] = set()

    def where(self, key: str) -> str:
        return f"{self.file}: [{self.name}] {key}"

    def error(self, key: str, value: Any, why: str) -> ConfigError:
        return ConfigError(f"{self.where(key)} = {_show(value)}: {why}")

    def has(self, key: str) -> bool:
        return key in self.data

    def raw(self, key: str, default: Any = None) -> Any:
        self.used.add(key)
        return self.data.get(key, default)

    def number(self, key: str, default: float | None, *, positive: bool = False, nonneg: bool = False,
               allow_none: bool = False) -> float | None:
        if key not in self.data:
            self.used.add(key)
            return default
        value = self.raw(key)
        if allow_none and isinstance(value, str) and value.lower() == "none":
            return None
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.error(key, value, "expected a number")
        value = float(value)
        if not math.isfinite(value):
            raise self.error(key, value, "must be finite")
        if positive and not value > 0:
            raise self.error(key, value, "must be > 0")
        if nonneg and value < 0:
            raise self.error(key, value, "must be >= 0")
        return value

    def integer(self, key: str, default: int | None, *, minimum: int = 0, allow_none: bool = False) -> int | None:
        if key not in self.data:
            self.used.add(key)
            return default
        value = self.raw(key)
        if allow_none and isinstance(value, str) and value.lower() == "none":
            return None
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(key, value, "expected an integer")
        if value < minimum:
            raise self.error(key, value, f"must be >= {minimum}")
        return int(value)

    def string(self, key: str, default: str | None, choices: tuple[str, ...] | None = None) -> str | None:
        if key not in self.data:
            self.used.add(key)
            return default
        value = self.raw(key)
        if not isinstance(value, str):
            raise self.error(key, value, "expected a string")
        if choices is not None and value not in choices:
            raise self.error(key, value, f"must be one of {', '.join(choices)}")
        return value

    def boolean(self, key: str, default: bool) -> bool:
        if key not in self.data:
            self.used.add(key)
            return default
        value = self.raw(key)
        if not isinstance(value, bool):
            raise self.error(key, value, "expected true or false")
        return value

    def table(self, key: str) -> dict[str, Any]:
        if key not in self.data:
            self.used.add(key)
            return {}
        value = self.raw(key)
        if not isinstance(value, dict):
            raise self.error(key, value, "expected a table")
        return dict(value)

    def finish(self, allowed_extra: tuple[str, ...] = ()) -> None:
        unknown = sorted(set(self.data) - self.used - set(allowed_extra))
        if unknown:
            key = unknown[0]
            raise self.error(key, self.data[key], f"unknown key (known keys: {', '.join(sorted(self.used))})")


def _show(value: Any) -> str:
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    return repr(value)


def _finite_list(t: _Table, key: str, n: int | None, *, positive: bool = False) -> list[float] | None:
    if not t.has(key):
        t.used.add(key)
        return None
    value = t.raw(key)
    if not isinstance(value, list) or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value):
        raise t.error(key, value, "expected a list of numbers")
    vals = [float(v) for v in value]
    if n is not None and len(vals) != n:
        raise t.error(key, value, f"expected {n} values (one per parameter)")
    if not all(math.isfinite(v) for v in vals):
        raise t.error(key, value, "values must be finite")
    if positive and not all(v > 0 for v in vals):
        raise t.error(key, value, "values must be > 0")
    return vals


def _sensing_and_protocol(t: _Table, world: dict[str, Any]) -> dict[str, Any]:
    """``imu = "estimator" | "true+noise"`` and ``protocol = "robustness"`` of [sim] / [real]: world keys
    (mfgait.sim.imu, mfgait.sim.disturbances), merged into the table's world overrides."""
    from mfgait.sim.disturbances import PROTOCOLS
    from mfgait.sim.imu import IMU_MODES

    for key, choices in (("imu", IMU_MODES), ("protocol", tuple(PROTOCOLS))):
        value = t.string(key, None, choices)
        if value is not None:
            if key in world and world[key] != value:
                raise t.error(key, value, f"conflicts with {t.name}.world.{key} = {_show(world[key])}")
            world = {key: value, **world}
    return world


def _world_table(t: _Table, base_dir: Path) -> dict[str, Any]:
    """``world``: a table of world overrides, or a string naming the world (a shipped world such as
    ``"proxy_lab"`` or a world TOML), the same as ``{base = "..."}``. A ``base`` that is a TOML path is taken
    relative to the config file (mfgait.sim.world.get_world)."""
    value = t.data.get("world")
    if isinstance(value, str):
        t.used.add("world")
        world: dict[str, Any] = {"base": value}
    else:
        world = t.table("world")
    base = world.get("base")
    if isinstance(base, str) and base.endswith(".toml") and not Path(base).is_absolute():
        world["base"] = str((base_dir / base).resolve())
    if "base" in world:
        from mfgait.sim.world import get_world

        get_world("sim", {"base": world["base"]}, source=t.where("world"))  # a bad world fails here, named
    return world


def check_gain_name(t: _Table, name: str, value: Any) -> None:
    if not _GAIN_RE.match(name):
        raise ConfigError(
            f"{t.where(_quote(name))} = {_show(value)}: unknown gain name {name!r} "
            f"(gains are {{Action}}{{X|Y}}.{{P|I|D}} with Action in {', '.join(ACTIONS)}; e.g. 'FootAngleY.P')"
        )


def _quote(name: str) -> str:
    return f'"{name}"' if "." in name else name


# --------------------------------------------------------------------------------------------- loading


def load_config(path: str | Path, *, use_calibration: bool = True, overrides: Sequence[str] = ()) -> ExperimentConfig:
    """Read and validate an experiment config; merge ``<config>.calibration.toml`` if it exists; then apply
    ``overrides`` (``SECTION.KEY=VALUE``, the command line's ``--set``: :func:`apply_overrides`)."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: config file not found")
    try:
        with path.open("rb") as fh:
            data = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read: {exc}") from None
    calibration_path = None
    if use_calibration:
        cal = calibration_path_for(path)
        if cal.is_file():
            data = _merge_calibration(data, cal)
            calibration_path = cal
    data = apply_overrides(data, overrides)
    cfg = parse_config(data, path)
    cfg.calibration_path = calibration_path
    return cfg


def apply_overrides(data: dict, overrides: Sequence[str]) -> dict:
    """``data`` with each ``KEY=VALUE`` set, KEY a TOML dotted key of at least two parts (``safety.p_fall_real``,
    ``sim.world.friction``, ``parameters."FootAngleY.P"`` for a gain name with its dot).

    VALUE is read as a TOML value (``0.01``, ``true``, ``[0.0, 1.5]``, ``"operator"``); what is not valid TOML is
    taken as a string (``real.backend=operator``). The result is validated like the file itself, so an unknown
    key or a bad value is refused with the key's name."""
    out = copy.deepcopy(data)
    for item in overrides:
        key, sep, text = item.partition("=")
        path = _key_path(key.strip()) if sep else None
        if path is None or len(path) < 2:
            raise ConfigError(f"--set {item!r}: expected SECTION.KEY=VALUE, e.g. safety.p_fall_real=0.01")
        try:
            value = tomllib.loads(f"v = {text.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            value = text.strip()
        table = out
        for k in path[:-1]:
            table = table.setdefault(k, {})
            if not isinstance(table, dict):
                raise ConfigError(f"--set {item!r}: {k!r} is a value in the config, not a table")
        table[path[-1]] = value
    return out


def _key_path(key: str) -> list[str] | None:
    """The parts of a TOML dotted key (quoted parts may hold dots), or None if it is not one."""
    if not key or "\n" in key:
        return None
    try:
        d: Any = tomllib.loads(f"{key} = 0")
    except tomllib.TOMLDecodeError:
        return None
    path = []
    while isinstance(d, dict):
        (k, d), = d.items()
        path.append(k)
    return path


def _merge_calibration(data: dict, cal: Path) -> dict:
    try:
        with cal.open("rb") as fh:
            cdata = tomllib.load(fh)
    except (tomllib.TOMLDecodeError, OSError) as exc:
        raise ConfigError(f"{cal}: cannot read the calibration file: {exc}") from None
    top = _Table(cal, "calibration", {k: v for k, v in cdata.items() if k not in ("model", "cost")})
    top.raw("measured")
    top.finish()
    model = _Table(cal, "model", cdata.get("model", {}))
    for key in CALIBRATION_KEYS:
        model.number(key, None)
    model.finish()
    cost = _Table(cal, "cost", cdata.get("cost", {}))
    cost.number("default_cost", None, positive=True)
    cost.finish()
    merged = dict(data)
    merged["model"] = {**dict(data.get("model", {})), **cdata.get("model", {})}
    if cdata.get("cost"):
        merged["cost"] = {**dict(data.get("cost", {})), **cdata["cost"]}
    return merged


def parse_config(data: dict, path: str | Path = "<config>") -> ExperimentConfig:
    """Validate a parsed TOML document (``path`` is used in messages only)."""
    path = Path(path)
    top = _Table(path, "top level", data)
    sections = ("experiment", "parameters", "fixed_gains", "sim", "real", "sources", "cost", "model", "stop",
                "calibrate", "safety")
    for key in data:
        if key not in sections:
            raise ConfigError(f"{path}: unknown section [{key}] (known sections: {', '.join(sections)})")
        if not isinstance(data[key], dict):
            raise top.error(key, data[key], "expected a table ([section])")

    for required in ("experiment", "parameters", "sources"):
        if required not in data:
            raise ConfigError(f"{path}: missing section [{required}]")

    ex = _Table(path, "experiment", data["experiment"])
    name = ex.string("name", path.stem)
    if not name or not re.match(r"^[A-Za-z0-9_.-]+$", name):
        raise ex.error("name", name, "use letters, digits, '_', '-' or '.' only")
    plane = ex.string("plane", "sagittal", tuple(PLANES))
    seed = ex.integer("seed", 0)
    method = ex.string("method", "mfes", CONFIG_METHODS)
    ex.finish()

    pt = _Table(path, "parameters", data["parameters"])
    if not pt.data:
        raise ConfigError(f"{path}: [parameters] is empty; name at least one gain with its [low, high] bounds")
    parameters: list[Parameter] = []
    for gname, spec in pt.data.items():
        pt.used.add(gname)
        check_gain_name(pt, gname, spec)
        parameters.append(_parse_parameter(pt, gname, spec, plane))

    ft = _Table(path, "fixed_gains", data.get("fixed_gains", {}))
    fixed: dict[str, float] = {}
    for gname, value in ft.data.items():
        ft.used.add(gname)
        check_gain_name(ft, gname, value)
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(float(value)):
            raise ConfigError(f"{ft.where(_quote(gname))} = {_show(value)}: expected a finite number")
        if gname in pt.data:
            raise ConfigError(f"{ft.where(_quote(gname))} = {_show(value)}: {gname} is also a learned parameter")
        fixed[gname] = float(value)

    st = _Table(path, "sim", data.get("sim", {}))
    sim = SimConfig(
        trials=st.integer("trials", 5, minimum=1),
        average=st.string("average", "mean", AVERAGES),
        workers=st.integer("workers", 2, minimum=1),
        world=_sensing_and_protocol(st, _world_table(st, path.parent)),
        runner=_runner(st),
        executor=st.string("executor", "process", EXECUTORS),
        scheduler=st.string("scheduler", None),
    )
    robot = st.string("robot", None)
    probes_given = st.has("probes")
    sim.probes = st.integer("probes", 0, minimum=0)
    probe_given = st.has("probe")
    probe_table = st.table("probe")
    sim.probe = probe_table if probe_given else dict(DEFAULT_PROBE)
    if sim.scheduler is not None and sim.executor != "dask":
        raise st.error("scheduler", sim.scheduler, 'only used with executor = "dask"')
    if sim.executor == "dask":
        sim.scheduler = sim.scheduler or "local"
        if not SCHEDULER_RE.match(sim.scheduler):
            raise st.error("scheduler", sim.scheduler, 'expected "local" or a scheduler address like "tcp://host:8786"')
    st.finish()

    rt = _Table(path, "real", data.get("real", {}))
    backend = rt.string("backend", "proxy", BACKENDS)
    command = _command(rt, backend)
    real = RealConfig(
        backend=backend,
        command=command,
        params_via=rt.string("params_via", "file", ("file", "stdin")),
        timeout=rt.number("timeout", None, positive=True),
        grace_seconds=rt.number("grace_seconds", 5.0, positive=True),
        world=_world_table(rt, path.parent),
        asynchronous=rt.boolean("async", False),
    )
    real.world = _sensing_and_protocol(rt, real.world)
    rt.finish()
    if robot is not None:
        set_robot(sim, real, robot, st.where("robot"), path.parent)
    check_world_robots(sim, real, st.where("world"), rt.where("world"))

    so = _Table(path, "sources", data["sources"])
    costs = {}
    for src in ("sim", "real"):
        if not so.has(src):
            raise ConfigError(
                f"{path}: [sources] {src}: missing source cost u_{src} (time per evaluation, e.g. {src} = 1.0)"
            )
        costs[src] = so.number(src, None, positive=True)
    source_rule = so.string("rule", "threshold", ("threshold", "dh"))
    so.finish()

    ct = _Table(path, "cost", data.get("cost", {}))
    cost = CostConfig(
        gamma=ct.number("gamma", 6.0, positive=True),
        lam=ct.number("lambda", 0.75, nonneg=True),
        theta_max=_finite_list(ct, "theta_max", len(parameters), positive=True),
        walk_in_place=ct.number("walk_in_place", 3.0, nonneg=True),
        walk_forward=ct.number("walk_forward", 10.0, positive=True),
        falls=ct.string("falls", "constraint", FALL_MODES),
    )
    _penalty_scale(ct, cost)
    if cost.lam > 1:
        raise ct.error("lambda", cost.lam, "must be in [0, 1] (Eq. 5.6)")
    ct.finish()
    _resolve_probes(st, sim, cost, probes_given, probe_given)

    mt = _Table(path, "model", data.get("model", {}))
    model = ModelConfig(
        kernel=mt.string("kernel", "rq", KERNELS),
        s_tot=mt.number("s_tot", 10.0, positive=True),
        kappa=mt.number("kappa", 0.6, nonneg=True),
        lengthscales=_finite_list(mt, "lengthscales", len(parameters), positive=True),
        alpha=mt.number("alpha", 0.25, positive=True),
        noise_sim=mt.number("noise_sim", 0.1298, positive=True),
        noise_real=mt.number("noise_real", 5.3515, positive=True),
        mu_sim=mt.number("mu_sim", 0.0),
        mu_eps=mt.number("mu_eps", 0.0),
        fit=mt.boolean("fit", True),
        prior=mt.string("prior", "auto", MODEL_PRIORS),
        s_tot_given=mt.has("s_tot"),
        transform=mt.string("transform", None, TRANSFORMS),
    )
    if model.kappa > 1:
        raise mt.error("kappa", model.kappa, "must be in [0, 1] (Eq. 5.13)")
    mt.finish()

    sp = _Table(path, "stop", data.get("stop", {}))
    stop = StopConfig(
        eps_kld=sp.number("eps_kld", 0.01, positive=True, allow_none=True),
        v=sp.number("v", 0.9),
        min_iter=sp.integer("min_iter", 10),
        max_iter=sp.integer("max_iter", 100, minimum=1, allow_none=True),
        max_real=sp.integer("max_real", 20, minimum=1, allow_none=True),
        max_cost=sp.number("max_cost", None, positive=True, allow_none=True),
        filter=sp.string("filter", "smooth", KLD_FILTERS),
    )
    if not 0.0 < stop.v < 1.0:
        raise sp.error("v", stop.v, "the KLD filter velocity must be in (0, 1) (Eq. 5.15)")
    if stop.eps_kld is None and stop.max_iter is None and stop.max_real is None and stop.max_cost is None:
        raise ConfigError(f"{path}: [stop]: no stop criterion left (set eps_kld, max_iter, max_real or max_cost)")
    if stop.max_iter is not None and stop.max_real is not None and stop.max_real > stop.max_iter:
        raise sp.error("max_real", stop.max_real, f"exceeds max_iter = {stop.max_iter}")
    sp.finish()

    sf = _Table(path, "safety", data.get("safety", {}))
    safety = SafetyConfig(p_fall_real=sf.number("p_fall_real", 0.05, positive=True),
                          p_fall_recommend=sf.number("p_fall_recommend", 0.05, positive=True),
                          p_probe_fall=sf.number("p_probe_fall", 0.1, positive=True),
                          fit_fall_model=sf.boolean("fit_fall_model", False))
    for key in ("p_fall_real", "p_fall_recommend", "p_probe_fall"):
        if getattr(safety, key) > 1.0:
            raise sf.error(key, getattr(safety, key), "a probability must be in (0, 1]")
    sf.finish()

    ca = _Table(path, "calibrate", data.get("calibrate", {}))
    calibrate = CalibrateConfig(
        sim_evals=ca.integer("sim_evals", 5, minimum=2),
        real_evals=ca.integer("real_evals", 5, minimum=2),
        spread_evals=ca.integer("spread_evals", 8, minimum=0),
    )
    ca.finish()

    return ExperimentConfig(
        path=path, name=name, plane=plane, seed=seed, method=method, parameters=parameters, fixed_gains=fixed,
        sim=sim, real=real, costs=costs, cost=cost, model=model, stop=stop, calibrate=calibrate, safety=safety,
        source_rule=source_rule,
    )


def _resolve_probes(st: _Table, sim: SimConfig, cost: CostConfig, probes_given: bool, probe_given: bool) -> None:
    """``[sim] probes`` / ``[sim.probe]``: robustness probes need falls = "constraint" (a probe only adds to the
    fall count); with a custom runner they are off unless asked for (its worlds may not know the probe's keys).
    The probe's world (the sim world plus the probe's overrides) is checked here, not at the first trial."""
    if cost.falls != "constraint" or (sim.runner is not None and not probe_given):
        if probes_given and sim.probes > 0:
            why = ('needs [cost] falls = "constraint" (a probe only counts towards the fall model)'
                   if cost.falls != "constraint" else
                   "with a custom [sim] runner, give the probe's world overrides as [sim.probe] too")
            raise st.error("probes", sim.probes, why)
        sim.probes = 0
    if (sim.probes or probe_given) and sim.runner is None:
        from mfgait.sim.world import get_world

        get_world("sim", {**sim.world, **sim.probe}, source=f"{st.where('probe')}")


def scale_penalty(cost: CostConfig, default_cost: float) -> None:
    """Set ``default_cost`` and the s, psi_J not given absolutely to ratio x default_cost (calibrate)."""
    cost.default_cost = float(default_cost)
    if "s" not in cost.absolute:
        cost.s = cost.s_ratio * cost.default_cost
    if "psi_j" not in cost.absolute:
        cost.psi_j = cost.psi_j_ratio * cost.default_cost
    cost.scaled_by = "absolute" if len(cost.absolute) == 2 else "default_cost"


def _penalty_scale(ct: _Table, cost: CostConfig) -> None:
    """Resolve s and psi_J: absolute, or ratio x default_cost (the measured real cost at the default gains)."""
    cost.default_cost = ct.number("default_cost", None, positive=True)
    absolute = []
    for key, ratio_key, thesis_ratio in (("s", "s_ratio", S_RATIO), ("psi_j", "psi_j_ratio", PSI_J_RATIO)):
        if ct.has(key) and ct.has(ratio_key):
            raise ct.error(ratio_key, ct.data[ratio_key], f"give either {key} (absolute) or {ratio_key} (times "
                                                          "default_cost), not both")
        ratio = ct.number(ratio_key, thesis_ratio, nonneg=(key == "s"), positive=(key == "psi_j"))
        setattr(cost, ratio_key, ratio)
        if ct.has(key):
            setattr(cost, key, ct.number(key, None, nonneg=(key == "s"), positive=(key == "psi_j")))
            absolute.append(key)
        else:
            setattr(cost, key, ratio * (cost.default_cost if cost.default_cost is not None else THESIS_DEFAULT_COST))
    cost.absolute = tuple(absolute)
    if len(absolute) == 2:
        cost.scaled_by = "absolute"
    elif cost.default_cost is not None:
        cost.scaled_by = "default_cost"
    else:
        cost.scaled_by = "thesis"


def _parse_parameter(pt: _Table, gname: str, spec: Any, plane: str) -> Parameter:
    key = pt.where(_quote(gname))
    default = None
    if isinstance(spec, dict):
        extra = sorted(set(spec) - {"bounds", "default"})
        if extra:
            raise ConfigError(f"{key}.{extra[0]} = {_show(spec[extra[0]])}: unknown key (known: bounds, default)")
        if "bounds" not in spec:
            raise ConfigError(f"{key} = {_show(spec)}: missing 'bounds = [low, high]'")
        default = spec.get("default")
        if default is not None and (isinstance(default, bool) or not isinstance(default, int | float)):
            raise ConfigError(f"{key}.default = {_show(default)}: expected a number")
        bounds = spec["bounds"]
    else:
        bounds = spec
    if (
        not isinstance(bounds, list)
        or len(bounds) != 2
        or not all(isinstance(b, int | float) and not isinstance(b, bool) for b in bounds)
    ):
        raise ConfigError(f"{key} = {_show(bounds)}: expected bounds [low, high] (two numbers)")
    low, high = float(bounds[0]), float(bounds[1])
    if not (math.isfinite(low) and math.isfinite(high)):
        raise ConfigError(f"{key} = {_show(bounds)}: bounds must be finite")
    if not low < high:
        raise ConfigError(f"{key} = {_show(bounds)}: low must be < high")
    if default is not None:
        default = float(default)
        if not (math.isfinite(default) and low <= default <= high):
            raise ConfigError(f"{key}.default = {_show(default)}: must lie within the bounds [{low:g}, {high:g}]")
    gplane = _GAIN_RE.match(gname).group(2)
    if gplane != PLANES[plane]:
        raise ConfigError(
            f"{key} = {_show(spec)}: gain of the {'sagittal' if gplane == 'Y' else 'lateral'} plane in a "
            f"{plane} experiment (the cost is measured in one plane, Sec. 5.1: use {PLANES[plane]}-plane gains)"
        )
    return Parameter(gname, low, high, default)


def set_robot(sim: SimConfig, real: RealConfig, robot: str, where: str, base: Path | None = None,
              force: bool = False) -> None:
    """Use ``robot`` (a shipped name, or a directory relative to ``base``) in the sim and the proxy world
    (``world.robot`` of both, unless a world table sets its own or ``force``). Raises ConfigError for a bad
    robot."""
    from mfgait.sim.robot_description import load_robot, shipped_robots

    if not robot:
        raise ConfigError(f"{where} = {robot!r}: expected a robot name or a directory")
    if robot not in shipped_robots() and base is not None and not Path(robot).is_absolute():
        robot = str((base / robot).resolve()) if (base / robot).exists() else robot
    try:
        load_robot(robot)
    except ConfigError as exc:
        raise ConfigError(f"{where} = {robot!r}: {exc}") from None
    sim.robot = robot
    for w in (sim.world, real.world):
        if force:
            w["robot"] = robot
        else:
            w.setdefault("robot", robot)
    if force:
        check_world_robots(sim, real, f"{where} {robot}: [sim] world", f"{where} {robot}: [real] world")


def check_world_robots(sim: SimConfig, real: RealConfig, where_sim: str, where_real: str) -> None:
    """A world's own expected angles must be those of the robot it runs (ConfigError now, not at the first trial)."""
    for where, w, default in ((where_sim, sim.world, "sim"), (where_real, real.world, "proxy")):
        if "base" in w or "expected" in w:
            from mfgait.sim.robot_description import load_robot
            from mfgait.sim.world import get_world

            world = get_world(default, w, source=where)
            rd = load_robot(world.robot)
            try:
                world.expected_for(rd.name, rd.expected)
            except ConfigError as exc:
                raise ConfigError(f"{where}: {exc}") from None


def _runner(t: _Table) -> str | None:
    value = t.string("runner", None)
    if value is not None and not re.match(r"^[A-Za-z_][\w.]*:[A-Za-z_]\w*$", value):
        raise t.error("runner", value, "expected 'module:attribute'")
    return value


def _command(t: _Table, backend: str) -> list[str] | None:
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
