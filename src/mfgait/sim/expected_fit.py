"""Refit the gait's expected fused angles for one world, as an operator refits them on a real robot.

The Fused Feedback acts on the deviation of the measured fused pitch and roll from their expected values,
``offset + mag sin(mu - phase)`` in the gait phase mu (cap_gait ``expected{X,Y}Sin*``;
:class:`mfgait.gait.feedback.ExpectedAngles`). On a real robot these are refitted whenever the robot changes
(IMU remounted, servos or joints recalibrated, a payload added): the operator lets it walk with the
feedback off and fits the sinusoids to the logged fused angles. Without the refit every constant offset of
that robot (IMU mounting, CoM, joint calibration) counts as deviation and enters the cost.

:func:`fit_in_world` does that in a simulated world (``trials`` feedback-free trials, the world's own
sensing, without its pushes and obstacles); :func:`fit_from_logs` does it from recorded trial logs of a real
robot (docs/real-log-format.md, with the ``phase`` column). Both fit by linear least squares
(:func:`mfgait.gait.feedback.fit_sinusoid`) on the samples from ``t_min`` = 1 s after walking starts (the
start blend is over). :func:`write_expected` puts the result into a world TOML as its ``[expected]`` table,
which :class:`mfgait.sim.world.WorldConfig` applies over the robot's. The command is
``mfgait sim fit-expected`` (docs/SIM.md "Refitting the expected angles").
"""

from __future__ import annotations

import math
import os
import re
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from mfgait.errors import ConfigError
from mfgait.gait.feedback import ExpectedAngles
from mfgait.gait.trial_log import TrialLog

__all__ = ["ExpectedFit", "fit_from_logs", "fit_in_world", "write_expected", "T_MIN"]

T_MIN = 1.0  # s after walking starts: the start blend (pi of phase at 3.4 steps/s) is over by then


@dataclass(frozen=True)
class ExpectedFit:
    """A fitted set of expected angles with its residuals (rad) and what it was fitted on."""

    expected: ExpectedAngles
    residual_pitch: float  # std of measured - fitted pitch
    residual_roll: float
    samples: int
    logs: int
    skipped_falls: int = 0
    robot: str | None = None  # the robot (name) of the world it was fitted in


def fit_from_logs(logs: Sequence[TrialLog], t_min: float = T_MIN, source: str = "logs") -> ExpectedFit:
    """Least-squares sinusoids through the fused angles of feedback-free walking logs (fallen logs skipped)."""
    keep = [lg for lg in logs if not lg.fell]
    if not keep:
        raise ConfigError(f"{source}: every log fell; the expected angles need undisturbed walking")
    mu, p, r = [], [], []
    for i, lg in enumerate(keep):
        if lg.phase is None or lg.n < 3 or float(np.ptp(lg.phase)) == 0.0:
            raise ConfigError(f"{source}: log {i} has no gait phase (a 'phase' column is needed to fit the "
                              "expected angles)")
        k = lg.t >= t_min
        mu.append(lg.phase[k])
        p.append(lg.fused_pitch[k])
        r.append(lg.fused_roll[k])
    mu_a, p_a, r_a = np.concatenate(mu), np.concatenate(p), np.concatenate(r)
    try:
        ex = ExpectedAngles.fit(mu_a, p_a, r_a)
    except ValueError as exc:
        raise ConfigError(f"{source}: {exc} (walking after t = {t_min} s)") from None
    return ExpectedFit(ex, float(np.std(p_a - ex.pitch(mu_a))), float(np.std(r_a - ex.roll(mu_a))), int(mu_a.size),
                       len(keep), len(logs) - len(keep))


def fit_in_world(world, trials: int = 5, seed: int = 1000, robot=None, trial=None) -> ExpectedFit:
    """Fit in a simulated world (a :class:`mfgait.sim.world.WorldConfig` or a world name): ``trials``
    seeded trials (seeds ``seed``, ``seed + 1``, ...) with all gains 0, without the world's pushes and
    obstacles (undisturbed walking; a slope or soft ground stays: it is the lab's floor)."""
    from mfgait.sim.runner import SimRunner, TrialConfig
    from mfgait.sim.world import get_world

    if isinstance(trials, bool) or not isinstance(trials, int) or trials < 1:
        raise ConfigError(f"--trials {trials!r}: must be an integer >= 1")
    w = get_world(world)
    w = replace(w, push=None, pushes=None, protocol=None, obstacles=())
    runner = SimRunner(w, expected=ExpectedAngles(), robot=robot)  # the feedback is off: its expected is unused
    logs = [runner.run({}, seed=seed + k, trial=trial or TrialConfig(), log_joints=False).log for k in range(trials)]
    fit = fit_from_logs(logs, source=f"world {w.name!r}")
    return replace(fit, robot=runner.robot.name)


def _toml_value(v: float | str) -> str:
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    return repr(round(float(v), 5))


def _expected_block(fit: ExpectedFit, header: str, note: str) -> str:
    lines = [f"# {note}", f"# residual std: pitch {fit.residual_pitch:.4f} rad, roll {fit.residual_roll:.4f} rad "
             f"({fit.samples} samples of {fit.logs} trials)", header]
    if fit.robot is not None:
        lines.append(f"robot = {_toml_value(fit.robot)}")
    lines += [f"{k} = {_toml_value(v)}" for k, v in fit.expected.to_dict().items()]
    return "\n".join(lines) + "\n"


_HEADER = re.compile(r"^\s*\[\s*(?:world\s*\.\s*)?expected\s*\]\s*(#.*)?$")
_ANY_HEADER = re.compile(r"^\s*\[")


def write_expected(path: str | Path, fit: ExpectedFit, base: str | None = None, note: str = "") -> Path:
    """Write ``fit`` as the ``[expected]`` table of the world TOML ``path``.

    An existing file keeps everything else (its old ``[expected]`` / ``[world.expected]`` table and the two
    comment lines before it are replaced); a new file gets ``base = <base>`` (the world the fit was made in)
    and the table. The result is read back as a world before it replaces the file."""
    from mfgait.sim.world import load_world_toml

    path = Path(path)
    note = note or "expected fused angles refitted by mfgait sim fit-expected"
    if path.exists():
        try:
            text = path.read_text()
            data = tomllib.loads(text)
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
            raise ConfigError(f"{path}: cannot read the world file to update: {exc}") from None
        nested = isinstance(data.get("world"), dict)
        table = data.get("world", data) if nested else data
        lines = text.splitlines()
        start = next((i for i, ln in enumerate(lines) if _HEADER.match(ln)), None)
        if start is None and "expected" in table:
            raise ConfigError(f"{path}: expected is given inline; write it as an [expected] table (or remove it) "
                              "so that fit-expected can replace it")
        if start is not None:
            end = next((j for j in range(start + 1, len(lines)) if _ANY_HEADER.match(lines[j])), len(lines))
            while start > 0 and lines[start - 1].startswith("# ") and (
                    "fit-expected" in lines[start - 1] or lines[start - 1].startswith("# residual std")):
                start -= 1
            lines = lines[:start] + lines[end:]
        body = "\n".join(lines).rstrip("\n")
        text = (body + "\n\n" if body else "") + _expected_block(fit, "[world.expected]" if nested else "[expected]",
                                                                 note)
    else:
        if base is None:
            raise ConfigError(f"{path}: a new world file needs the world it extends (base)")
        if base.endswith(".toml"):
            base = os.path.relpath(Path(base).resolve(), path.resolve().parent)
        text = (f"# A world extending {base!r} with its refitted expected fused angles.\nbase = {_toml_value(base)}\n\n"
                + _expected_block(fit, "[expected]", note))
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    try:
        w = load_world_toml(tmp)
        got = w.expected or {}
        if any(not math.isclose(got.get(k, math.nan), round(v, 5), abs_tol=1e-9)
               for k, v in fit.expected.to_dict().items()):
            raise ConfigError(f"{path}: the written [expected] table does not read back (another expected key "
                              "overrides it?)")
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    os.replace(tmp, path)
    return path
