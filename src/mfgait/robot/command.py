"""Real-trial backend ``command``: run a user command per real experiment and read back its log.

The command gets a JSON document describing the trial::

    {"trial": 12, "params": {"FootAngleY.P": 1.2, ...}, "gains": {... all gains ...},
     "plane": "sagittal", "seed": 123, "protocol": {"walk_in_place": 3.0, "walk_forward": 10.0},
     "log_path": "/abs/path/trial-0012.csv"}

plus ``"disturbance": {"name": "push_10N", "seed": 7, "instruction": "push the trunk 10 N ...", "world":
{...}, ...}`` when the trial has one (a trial protocol's draw or a robustness suite trial,
:mod:`mfgait.sim.disturbance_classes`): the command applies it (or tells the lab to).

``params_via = "file"`` (default): the JSON is written to a file whose path replaces ``{params}`` in
the command's arguments (or is appended as the last argument when no argument has ``{params}``);
``params_via = "stdin"``: the JSON is written to the command's standard input. ``{log}`` in an
argument is replaced by the log path; the environment has ``MFGAIT_PARAMS`` (the JSON file, in file
mode) and ``MFGAIT_LOG``. The command must write the trial's CSV log (see docs/real-log-format.md) to
``log_path`` and exit with status 0. Exit status 10 means "the robot fell" (a log is then optional).
Any other non-zero status, a timeout, a missing or bad log: the trial fails with the reason.

The command runs as its own process group (:mod:`mfgait.robot.process`): its standard output and error
are streamed to ``trial-NNNN.stdout.log`` and ``trial-NNNN.stderr.log`` next to the log (never held in
memory, and decoded only for messages, with undecodable bytes replaced); on a timeout or Ctrl-C the
whole group gets SIGINT, then SIGTERM after ``grace`` seconds, then SIGKILL.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path

from mfgait.errors import BackendError, MfgaitError
from mfgait.robot.base import RealRequest, RealResult, TrialFailed
from mfgait.robot.process import run_group, tail_text

FALL_EXIT_STATUS = 10
# Seconds between SIGINT, SIGTERM and SIGKILL when the command's process group is stopped: the defaults of
# ``ros2 launch`` (sigterm_timeout, sigkill_timeout), the common way a ROS robot's processes are started.
DEFAULT_GRACE_SECONDS = 5.0

LogCoster = Callable[[Path, str], tuple[float, dict]]


def _default_log_coster(path: Path, plane: str) -> tuple[float, dict]:
    from mfgait.robot.logcost import cost_of_log_file

    return cost_of_log_file(path, plane)


class CommandBackend:
    name = "command"

    def __init__(
        self,
        command: list[str],
        workdir: str | Path,
        params_via: str = "file",
        timeout: float | None = None,
        log_coster: LogCoster | None = None,
        grace: float = DEFAULT_GRACE_SECONDS,
    ) -> None:
        if not command:
            raise BackendError("the command backend needs a command line")
        self.command = list(command)
        self.workdir = Path(workdir)
        self.params_via = params_via
        self.timeout = timeout
        self.grace = float(grace)
        self.log_coster = log_coster or _default_log_coster

    def run(self, request: RealRequest) -> RealResult:
        self.workdir.mkdir(parents=True, exist_ok=True)
        stem = f"trial-{request.number:04d}"
        log_path = (self.workdir / f"{stem}.csv").resolve()
        params_path = (self.workdir / f"{stem}.json").resolve()
        out_path = (self.workdir / f"{stem}.stdout.log").resolve()
        err_path = (self.workdir / f"{stem}.stderr.log").resolve()
        if log_path.exists():
            log_path.unlink()  # a stale log from an interrupted run of this trial must not be read back
        doc = {
            "trial": request.number,
            "params": request.params,
            "gains": request.gains,
            "plane": request.plane,
            "seed": request.seed,
            "protocol": request.protocol,
            "log_path": str(log_path),
        }
        if getattr(request, "disturbance", None):
            doc["disturbance"] = request.disturbance  # what to apply: name, seed, instruction, simulated world
        params_path.write_text(json.dumps(doc, indent=2))
        env = dict(os.environ, MFGAIT_LOG=str(log_path))
        args = [a.replace("{log}", str(log_path)) for a in self.command]
        if self.params_via != "stdin":
            env["MFGAIT_PARAMS"] = str(params_path)
            if any("{params}" in a for a in args):
                args = [a.replace("{params}", str(params_path)) for a in args]
            else:
                args.append(str(params_path))
        shown = " ".join(args)
        try:
            run = run_group(
                args, stdin_path=params_path if self.params_via == "stdin" else None, stdout_path=out_path,
                stderr_path=err_path, env=env, cwd=self.workdir, timeout=self.timeout, grace=self.grace,
            )
        except FileNotFoundError:
            raise TrialFailed(f"command not found: {args[0]!r} (from [real] command)") from None
        except PermissionError:
            raise TrialFailed(f"command not executable: {args[0]!r} (from [real] command)") from None
        stderr_tail = tail_text(err_path)[-2000:]
        detail = {"command": args, "returncode": run.returncode, "stderr_tail": stderr_tail,
                  "stdout_log": str(out_path), "stderr_log": str(err_path)}
        if run.left_running:
            detail["left_running"] = True  # the command exited but processes it started still run
        if run.timed_out:
            raise TrialFailed(f"command timed out after {self.timeout:g} s (its process group was stopped with "
                              f"{', '.join(run.signals)}): {shown}; output in {err_path.name}")
        if run.returncode == FALL_EXIT_STATUS:  # a fall: the log the script wrote (if any) is the trial's log
            written = str(log_path) if log_path.is_file() else None
            detail["log_path"] = written
            return RealResult(kind="fall", log_path=written, detail=detail)
        if run.returncode != 0:
            tail = stderr_tail.strip().splitlines()[-1:] or ["(no stderr output)"]
            raise TrialFailed(f"command exited with status {run.returncode}: {shown}; last stderr line: {tail[0]}")
        if not log_path.is_file():
            raise TrialFailed(f"command exited 0 but wrote no log at {log_path}: {shown}")
        try:
            cost, info = self.log_coster(log_path, request.plane)
        except MfgaitError as exc:
            raise TrialFailed(f"bad log from the command ({log_path}): {exc}") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise TrialFailed(f"cannot read the log from the command ({log_path}): {exc}") from None
        detail["log"] = info
        kind = "fall" if info.get("fell") else "cost"  # a log whose header says fell: true
        return RealResult(kind=kind, cost=float(cost), log_path=str(log_path), detail=detail)

    def close(self) -> None:
        pass
