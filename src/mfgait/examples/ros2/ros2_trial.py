#!/usr/bin/env python3
"""One real trial on a ROS 2 robot, as an mfgait ``[real] backend = "command"`` script.

What it does (docs/ros2.md has the wiring; robot/command.py the backend's contract):

1. reads the trial's JSON (the file named by the last argument, or standard input with
   ``params_via = "stdin"``): ``trial``, ``params``, ``gains`` (every named gain, e.g. ``FootAngleY.P``),
   ``protocol`` (``walk_in_place``, ``walk_forward`` seconds) and ``log_path``;
2. sets the gains on the gait node with one ``rcl_interfaces/srv/SetParameters`` call to
   ``<node>/set_parameters`` (parameter ``<prefix><gain name>``, type double), and checks every result;
3. starts the walk: ``std_srvs/srv/SetBool`` ``true`` on ``--walk-service``, a zero
   ``geometry_msgs/msg/Twist`` on ``--cmd-vel`` for ``walk_in_place`` s, then ``linear.x = --forward-speed``
   for ``walk_forward`` s, then zero and ``SetBool false``;
4. records the trunk IMU orientation (``sensor_msgs/msg/Imu`` on ``--imu-topic``, header stamps) and,
   with ``--phase-topic``, the gait phase (``std_msgs/msg/Float64``, the latest value held for each IMU
   sample); stops early when a fused angle exceeds ``--fall-angle`` (the robot fell);
5. writes the real-log CSV of docs/real-log-format.md to ``log_path``: ``t, qw, qx, qy, qz`` (mfgait turns
   the quaternion into fused angles with ``mfgait.gait.fused`` when it reads the log), ``phase`` and the
   ``expected_*`` header constants or constant ``exp_pitch, exp_roll`` columns (``--expected KEY=RAD``),
   ``forward_start``, ``fell`` and ``fall_time``.

Exit status (robot/command.py): 0 = the log is written; 10 = the robot fell (the log is written too);
1 = the trial failed (a service missing or refusing a gain, no IMU data; the reason on stderr; the study
marks the trial failed); 2 = bad arguments or trial JSON.

The script needs only ROS 2's ``rclpy`` and standard message packages (``rcl_interfaces``, ``std_srvs``,
``geometry_msgs``, ``sensor_msgs``, ``std_msgs``) and the standard library: it runs under the ROS
installation's Python, which need not be the one mfgait runs in.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_USAGE = 2
EXIT_FELL = 10  # mfgait.robot.command.FALL_EXIT_STATUS
EXPECTED_KEYS = ("pitch_offset", "pitch_mag", "pitch_phase", "roll_offset", "roll_mag", "roll_phase")


class TrialError(Exception):
    """The trial could not be run (exit 1)."""


class UsageError(Exception):
    """Bad arguments or trial JSON (exit 2)."""


# ---------------------------------------------------------------------------- pure parts (no ROS)
def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("params", nargs="?", help="the trial's JSON file (default: read it from standard input)")
    p.add_argument("--node", required=True, help="the gait node whose parameters hold the gains, e.g. /walking")
    p.add_argument("--param-prefix", default="", help="prefix of the gain parameters' names (e.g. 'gains.')")
    p.add_argument("--only-learned", action="store_true",
                   help="set only the learned parameters (default: every gain of the trial's gain matrix)")
    p.add_argument("--walk-service", default="/walking/enable", help="std_srvs/srv/SetBool that starts/stops")
    p.add_argument("--cmd-vel", default="/walking/cmd_vel", help="geometry_msgs/msg/Twist walking command")
    p.add_argument("--forward-speed", type=float, default=0.2, help="linear.x while walking forward (m/s)")
    p.add_argument("--imu-topic", default="/imu/data", help="sensor_msgs/msg/Imu of the trunk")
    p.add_argument("--phase-topic", default=None, help="std_msgs/msg/Float64 gait phase (rad), optional")
    p.add_argument("--expected", action="append", default=[], metavar="KEY=RAD",
                   help=f"expected fused angle constant ({', '.join(EXPECTED_KEYS)}); *_mag needs --phase-topic")
    p.add_argument("--fall-angle", type=float, default=1.0,
                   help="|fused pitch| or |fused roll| above this (rad) counts as a fall")
    p.add_argument("--service-timeout", type=float, default=5.0, help="seconds to wait for a service")
    p.add_argument("--imu-timeout", type=float, default=1.0, help="seconds without an IMU message = failure")
    return p.parse_args(argv)


def load_request(params: str | None, stdin_text: str | None = None) -> dict:
    """The trial JSON of the command backend, checked for the keys this script uses."""
    try:
        text = Path(params).read_text() if params else (stdin_text if stdin_text is not None else sys.stdin.read())
        doc = json.loads(text)
    except (OSError, ValueError) as exc:
        raise UsageError(f"cannot read the trial JSON {params or '(stdin)'}: {exc}") from exc
    for key in ("trial", "params", "gains", "protocol", "log_path"):
        if key not in doc:
            raise UsageError(f"the trial JSON has no {key!r} (keys: {', '.join(doc)})")
    doc["log_path"] = os.environ.get("MFGAIT_LOG", doc["log_path"])
    return doc


def parse_expected(items: list[str]) -> dict[str, float]:
    out = dict.fromkeys(EXPECTED_KEYS, 0.0)
    for item in items:
        key, sep, val = item.partition("=")
        if not sep or key not in EXPECTED_KEYS:
            raise UsageError(f"--expected {item!r}: write KEY=RAD with KEY one of {', '.join(EXPECTED_KEYS)}")
        try:
            out[key] = float(val)
        except ValueError:
            raise UsageError(f"--expected {item!r}: {val!r} is not a number") from None
    return out


def gain_parameters(request: dict, prefix: str = "", only_learned: bool = False) -> list[tuple[str, float]]:
    """(ROS parameter name, value) of every gain to set, in a stable order."""
    source = request["params"] if only_learned else request["gains"]
    out = []
    for name in sorted(source):
        v = float(source[name])
        if not math.isfinite(v):
            raise UsageError(f"gain {name!r} = {v!r} is not finite")
        out.append((prefix + name, v))
    return out


def fused_pitch_roll(w: float, x: float, y: float, z: float) -> tuple[float, float]:
    """Fused pitch asin(-R31) and roll asin(R32) of a body -> world quaternion (Allgeuer & Behnke 2015);
    used here only to stop a falling trial (mfgait recomputes the angles from the logged quaternion)."""
    n = math.sqrt(w * w + x * x + y * y + z * z) or 1.0
    w, x, y, z = w / n, x / n, y / n, z / n
    return (math.asin(max(-1.0, min(1.0, 2.0 * (w * y - x * z)))),
            math.asin(max(-1.0, min(1.0, 2.0 * (w * x + y * z)))))


def write_log(path: str | Path, samples: list[tuple[int, float, float, float, float, float | None]],
              expected: dict[str, float], forward_start_ns: int | None, fell: bool, fall_ns: int | None) -> int:
    """Write the real-log CSV from (stamp_ns, w, x, y, z, phase or None) samples; returns the rows written.

    Samples are sorted by stamp, repeated stamps keep the first, samples without a phase are dropped when a
    phase is logged. Times are seconds from the first sample (integer ns arithmetic: no precision loss)."""
    with_phase = any(s[5] is not None for s in samples)
    rows = sorted((s for s in samples if s[5] is not None) if with_phase else samples, key=lambda s: s[0])
    uniq = []
    for s in rows:
        if not uniq or s[0] > uniq[-1][0]:
            uniq.append(s)
    if len(uniq) < 2:
        raise TrialError(f"only {len(uniq)} IMU sample(s) recorded; a log needs at least 2")
    if not with_phase and (expected["pitch_mag"] or expected["roll_mag"]):
        raise UsageError("--expected *_mag needs --phase-topic (the sinusoids are functions of the gait phase)")
    t0 = uniq[0][0]

    def rel(ns: int | None) -> float | None:
        return None if ns is None else (ns - t0) * 1e-9

    header = {"fell": bool(fell), "fall_time": rel(fall_ns), "forward_start": rel(forward_start_ns),
              "meta": {"recorder": "examples/ros2/ros2_trial.py"}}
    if with_phase:
        header.update({f"expected_{k}": v for k, v in expected.items()})
    path = Path(path)
    tmp = path.with_name(path.name + ".part")
    with open(tmp, "w", encoding="utf-8") as fh:
        for k, v in header.items():
            fh.write(f"# {k}: {json.dumps(v)}\n")
        fh.write("t,qw,qx,qy,qz," + ("phase\n" if with_phase else "exp_pitch,exp_roll\n"))
        for ns, w, x, y, z, ph in uniq:
            tail = [ph] if with_phase else [expected["pitch_offset"], expected["roll_offset"]]
            fh.write(",".join(repr(float(v)) for v in ((ns - t0) * 1e-9, w, x, y, z, *tail)) + "\n")
    tmp.replace(path)
    return len(uniq)


# ---------------------------------------------------------------------------- the ROS 2 part
def run_trial(args: argparse.Namespace, request: dict, expected: dict[str, float]) -> int:
    """One trial on the robot: set the gains, record the IMU (and the gait phase), walk in place then forward,
    stop the walk whatever happened, write the log; the exit status says whether the robot fell.

    Kept in one piece: this example is read top to bottom as the trial's sequence, and its ROS 2 callbacks
    share the trial's state (the samples, the fall flag) as closures."""
    import rclpy
    from geometry_msgs.msg import Twist
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import Imu
    from std_msgs.msg import Float64
    from std_srvs.srv import SetBool

    rclpy.init()
    node = rclpy.create_node(f"mfgait_trial_{int(request['trial'])}")
    samples: list[tuple[int, float, float, float, float, float | None]] = []
    state = {"phase": None, "fell": False, "fall_ns": None, "last_imu": time.monotonic()}

    def call(client, req, what: str):
        if not client.wait_for_service(timeout_sec=args.service_timeout):
            raise TrialError(f"{what}: service {client.srv_name} not available after {args.service_timeout:g} s")
        fut = client.call_async(req)
        rclpy.spin_until_future_complete(node, fut, timeout_sec=args.service_timeout)
        if not fut.done() or fut.result() is None:
            raise TrialError(f"{what}: no answer from {client.srv_name}")
        return fut.result()

    def on_imu(msg) -> None:
        o = msg.orientation
        ns = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
        samples.append((ns, o.w, o.x, o.y, o.z, state["phase"] if args.phase_topic else None))
        state["last_imu"] = time.monotonic()
        pitch, roll = fused_pitch_roll(o.w, o.x, o.y, o.z)
        if not state["fell"] and max(abs(pitch), abs(roll)) > args.fall_angle:
            state["fell"], state["fall_ns"] = True, ns

    def on_phase(msg) -> None:
        state["phase"] = float(msg.data)

    walking = node.create_client(SetBool, args.walk_service)
    cmd = node.create_publisher(Twist, args.cmd_vel, 10)
    forward_ns = None
    try:
        # 1. the gains, in one SetParameters call; every result must be successful
        setp = node.create_client(SetParameters, f"{args.node.rstrip('/')}/set_parameters")
        req = SetParameters.Request()
        for name, value in gain_parameters(request, args.param_prefix, args.only_learned):
            req.parameters.append(Parameter(name=name, value=ParameterValue(
                type=ParameterType.PARAMETER_DOUBLE, double_value=value)))
        res = call(setp, req, "set the gains")
        for p, r in zip(req.parameters, res.results, strict=True):
            if not r.successful:
                raise TrialError(f"{args.node} refused parameter {p.name} = {p.value.double_value}: {r.reason}")
        # 2. record, start, walk in place, walk forward
        node.create_subscription(Imu, args.imu_topic, on_imu, qos_profile_sensor_data)
        if args.phase_topic:
            node.create_subscription(Float64, args.phase_topic, on_phase, 10)
        if not call(walking, SetBool.Request(data=True), "start the walk").success:
            raise TrialError(f"{args.walk_service} refused to start walking")
        proto = request["protocol"]
        t_start = time.monotonic()
        t_fwd = t_start + float(proto["walk_in_place"])  # mfgait always sends both durations
        t_end = t_fwd + float(proto["walk_forward"])
        state["last_imu"] = t_start
        next_cmd = t_start
        while not state["fell"]:
            now = time.monotonic()
            if now >= t_end:
                break
            if now - state["last_imu"] > args.imu_timeout:
                raise TrialError(f"no sensor_msgs/msg/Imu on {args.imu_topic} for {args.imu_timeout:g} s")
            if now >= t_fwd and forward_ns is None:
                forward_ns = node.get_clock().now().nanoseconds
            if now >= next_cmd:  # 10 Hz walking command
                tw = Twist()
                tw.linear.x = args.forward_speed if now >= t_fwd else 0.0
                cmd.publish(tw)
                next_cmd = now + 0.1
            rclpy.spin_once(node, timeout_sec=0.005)
    finally:
        try:  # stop the robot whatever happened
            cmd.publish(Twist())
            if walking.service_is_ready():
                call(walking, SetBool.Request(data=False), "stop the walk")
        finally:
            node.destroy_node()
            rclpy.shutdown()
    n = write_log(request["log_path"], samples, expected, forward_ns, state["fell"], state["fall_ns"])
    print(f"trial {request['trial']}: {n} IMU samples -> {request['log_path']}"
          f"{' (FELL)' if state['fell'] else ''}", file=sys.stderr)
    return EXIT_FELL if state["fell"] else EXIT_OK


def main(argv: list[str] | None = None) -> int:
    try:
        args = parse_args(argv)
        request = load_request(args.params)
        expected = parse_expected(args.expected)
        if (expected["pitch_mag"] or expected["roll_mag"]) and not args.phase_topic:
            raise UsageError("--expected *_mag needs --phase-topic (the sinusoids are functions of the gait phase)")
        gain_parameters(request, args.param_prefix, args.only_learned)  # fail on a bad gain before moving
        return run_trial(args, request, expected)
    except UsageError as exc:
        print(f"ros2_trial: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except TrialError as exc:
        print(f"ros2_trial: trial failed: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except ImportError as exc:
        print(f"ros2_trial: ROS 2 is not available ({exc}); source /opt/ros/<distro>/setup.bash", file=sys.stderr)
        return EXIT_FAILED


if __name__ == "__main__":
    sys.exit(main())
