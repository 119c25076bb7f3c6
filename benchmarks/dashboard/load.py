"""The dashboard under load: concurrent clients polling every endpoint the page polls, on a large study, while
``mfgait learn`` runs and proposes.

1. A study of ``--trials`` trials (default 1000): a Sobol sequence over the box, every fifth one real, costed
   as learn costs them (toy runner and proxy, :func:`build_study`).
2. ``mfgait learn`` then proposes ``--proposals`` more trials with no client (the baseline).
3. ``mfgait learn --dashboard`` proposes ``--proposals`` more while ``--clients`` clients (threads, one
   keep-alive connection each, like a browser tab) poll what the page polls: ``GET /api/study`` and
   ``GET /api/trials`` every ``--interval`` seconds (the page's 1.5 s; 0: as fast as they can), and
   ``GET /api/model`` when the study has a new trial (as the page does; ``--model-every-poll`` to fetch it
   at every poll). They stop by themselves when learn ends, or after ``--max-seconds``. They run in this
   process, at its priority (``--clients-niceness 19``: below the learner, as browsers on another machine).
4. With ``--rounds R`` (default 1) steps 2 and 3 alternate R times (no client, clients, no client, ...), each
   phase ``--proposals`` proposals, so that each loaded phase has a no-client phase next to it at nearly the
   same study size and machine load: the learner's time per proposal drifts with both. ``--end-quiet`` adds a
   last no-client phase, so that every loaded phase lies between two: its median is then compared with the
   mean of theirs (``ratio_to_neighbours``, free of a linear drift), and each inner no-client phase with the
   mean of the no-client phases around it (``control_to_neighbours``: the same comparison without clients,
   the noise a ratio must beat).

Only 127.0.0.1 is used. The JSON (``--out``/load.json) has per endpoint: requests, errors, requests per second,
latency p50/p95/max; the clients' own CPU seconds (they parse every JSON reply, as a page does); the
learner's seconds per proposal (``seconds_propose`` stored with each trial) without
and with the clients, per phase and pooled; the CPU seconds of the dashboard's process (the child of
``learn --dashboard``) per loaded phase; the load average before and after each phase. Run it on a quiet
machine for a figure to quote (a loaded machine's numbers say so: the load average is in the output).

    python benchmarks/dashboard/load.py --out runs/dashboard-load [--trials 1000] [--clients 20] [--proposals 5] \
        [--rounds 1]
"""

from __future__ import annotations

import argparse
import http.client
import json
import os
import re
import signal
import statistics
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

ENDPOINTS = ("/api/study", "/api/trials", "/api/model")


def _env() -> dict[str, str]:
    src = str(Path(__file__).resolve().parents[2] / "src")
    return dict(os.environ, PYTHONPATH=src + os.pathsep + os.environ.get("PYTHONPATH", ""), PYTHONUNBUFFERED="1",
                MFGAIT_DASHBOARD_TOKEN="")


def _default_sigint() -> None:  # a shell's background job ignores SIGINT, and its children inherit that
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _learn(cfg: Path, db: Path, log: Path, dashboard: bool = False) -> subprocess.Popen:
    args = [sys.executable, "-m", "mfgait.cli", "learn", str(cfg), "--study", str(db)]
    if dashboard:
        args += ["--dashboard", "--port", "0"]
    return subprocess.Popen(args, stdin=subprocess.DEVNULL, stdout=log.open("w"), stderr=subprocess.STDOUT,
                            env=_env(), preexec_fn=_default_sigint)


def _n_told(db: Path) -> int:
    """The evaluated trials (complete or excluded) so far: one COUNT on a read-only connection, the same cheap
    poll in every phase (reading the study through ``Study`` would decode all 1000 trials at every poll)."""
    import sqlite3
    import urllib.parse

    con = sqlite3.connect("file:" + urllib.parse.quote(str(db.resolve())) + "?mode=ro", uri=True, timeout=30)
    try:
        return int(con.execute("SELECT COUNT(*) FROM trials WHERE state IN ('complete', 'excluded')").fetchone()[0])
    finally:
        con.close()


def learn_until(cfg: Path, db: Path, log: Path, told: int) -> None:
    """Run ``mfgait learn`` until the study has ``told`` evaluated trials, then stop it as Ctrl-C does (the
    study keeps a pending trial, which the next run takes up)."""
    proc = _learn(cfg, db, log)
    while proc.poll() is None and _n_told(db) < told:
        time.sleep(0.5)
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        proc.wait(120)
    elif proc.returncode != 0:
        raise SystemExit(f"mfgait learn failed: {log.read_text()[-2000:]}")


def build_study(out: Path, n: int, proposals: int, rounds: int = 1, extra: int = 0) -> tuple[Path, Path]:
    """The config and a study of ``n`` evaluated trials (a Sobol sequence over the box, every fifth one real),
    costed as learn costs them (the toy runner's outcomes through ``mfgait.experiment.costing``, the values
    and user attributes learn stores) and added with ``Study.add_trial``; its stop rule ends learning after
    ``2 * rounds * proposals + extra`` further trials (the timed phases). (Learning the ``n`` trials with
    ``mfgait learn`` itself would take hours: its loop rereads the study at every trial.)"""
    from scipy.stats import qmc

    from mfgait.experiment import costing
    from mfgait.experiment.config import load_config
    from mfgait.experiment.sim_eval import REAL_STREAM, SIM_STREAM, trial_seed
    from mfgait.experiment.study_setup import open_study
    from mfgait.experiment.toy import toy_config, toy_runner

    cfg_path = out / "load.toml"
    cfg_path.write_text(toy_config("load", n + 2 * rounds * proposals + extra))
    db = out / "load.db"
    for p in out.glob("load.db*"):
        p.unlink()
    cfg = load_config(cfg_path)
    sim = toy_runner("sim", {}, {}, "sagittal")
    real = toy_runner("proxy", {}, {}, "sagittal")
    pts = qmc.Sobol(2, seed=7, bits=30).random_base2(max(1, (n - 1).bit_length()))[:n] * 4.0
    s, _ = open_study(cfg, db, "mfes")
    with s:
        for i, (a, b) in enumerate(pts):
            params = {"FootAngleY.P": float(a), "FootAngleY.D": float(b)}
            if i % 5 == 4:
                o = real(params, trial_seed(cfg.seed, REAL_STREAM, i))
                value, attrs = costing.real_value(cfg, params, None if o.fell else o.cost, o.fell)
                s.add_trial(params, "real", value, user_attrs=attrs)
            else:
                runs = [sim(params, trial_seed(cfg.seed, SIM_STREAM, i, r)) for r in range(cfg.sim.trials)]
                value, attrs = costing.sim_value(cfg, params, runs)
                s.add_trial(params, "sim", value, user_attrs=attrs)
    return cfg_path, db


def proposal_seconds_between(db: Path, first: int, end: int) -> list[float]:
    """``seconds_propose`` of the trials numbered ``first`` .. ``end - 1`` that stored one."""
    from mfgait.study import Study

    with Study.load(db) as s:
        return [float(t.info["seconds_propose"]) for t in s.trials
                if first <= t.number < end and t.info.get("seconds_propose") is not None]


class Client(threading.Thread):
    """One browser tab: polls /api/study and /api/trials, and /api/model when the study has a new trial."""

    def __init__(self, port: int, interval: float, stop: threading.Event, model_every_poll: bool,
                 ended: Callable[[], bool], niceness: int = 0) -> None:
        super().__init__(daemon=True)
        self.niceness = niceness
        self.port, self.interval, self.stop, self.model_every_poll = port, interval, stop, model_every_poll
        self.ended = ended
        self.samples: dict[str, list[float]] = {e: [] for e in ENDPOINTS}
        self.errors: dict[str, list[str]] = {e: [] for e in ENDPOINTS}
        self.conn: http.client.HTTPConnection | None = None

    def get(self, path: str) -> dict | None:
        if self.stop.is_set():  # learn has ended: its server is closing
            return None
        t0 = time.perf_counter()
        try:
            if self.conn is None:
                self.conn = http.client.HTTPConnection("127.0.0.1", self.port, timeout=60)
            self.conn.request("GET", path)
            r = self.conn.getresponse()
            body = r.read()
            dt = time.perf_counter() - t0
            if r.status != 200:
                self.errors[path].append(f"HTTP {r.status}: {body[:200]!r}")
                return None
            self.samples[path].append(dt)
            return json.loads(body)
        except (OSError, http.client.HTTPException, ValueError) as exc:
            if not (self.stop.is_set() or self.ended()):  # not the server closing after learn's summary
                self.errors[path].append(f"{type(exc).__name__}: {exc}")
            if self.conn is not None:
                self.conn.close()
            self.conn = None
            return None

    def run(self) -> None:
        if self.niceness:  # this thread only (Linux): the clients stand for browsers, maybe on another machine
            os.setpriority(os.PRIO_PROCESS, threading.get_native_id(),
                           max(self.niceness, os.getpriority(os.PRIO_PROCESS, 0)))
        key = None
        while not self.stop.is_set():
            t0 = time.perf_counter()
            st = self.get("/api/study")
            self.get("/api/trials")
            now = None if st is None else (st.get("n_complete"), st.get("n_trials"))
            if self.model_every_poll or now != key:
                key = now
                self.get("/api/model")
            rest = self.interval - (time.perf_counter() - t0)
            if rest > 0:
                self.stop.wait(rest)
        if self.conn is not None:
            self.conn.close()


def _pct(xs: list[float], q: float) -> float | None:
    if not xs:
        return None
    s = sorted(xs)
    return s[min(len(s) - 1, int(round(q * (len(s) - 1))))]


def _cpu_self() -> float:
    import resource

    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _cpu_of(pid: int) -> float | None:
    """The CPU seconds (user + system) of process ``pid`` so far, from /proc (None when it is gone)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def run_clients(cfg: Path, db: Path, out: Path, clients: int, interval: float, max_seconds: float,
                model_every_poll: bool, told: int | None = None, log_name: str = "learn-dashboard.log",
                clients_niceness: int = 0) -> dict:
    """``mfgait learn --dashboard`` to the end of the study's budget (or until the study has ``told`` evaluated
    trials, then stopped as Ctrl-C does), with the clients polling meanwhile."""
    log = out / log_name
    proc = _learn(cfg, db, log, dashboard=True)
    t0 = time.monotonic()
    port = child = None
    while port is None:
        m = re.search(r"dashboard: http://127\.0\.0\.1:(\d+)/ \(process (\d+)", log.read_text())
        if m:
            port, child = int(m.group(1)), int(m.group(2))
        elif proc.poll() is not None or time.monotonic() - t0 > 120:
            proc.kill()
            raise SystemExit(f"the dashboard did not start: {log.read_text()[-2000:]}")
        else:
            time.sleep(0.1)
    stop = threading.Event()
    def ended() -> bool:
        return "\nstopped:" in log.read_text()

    pool = [Client(port, interval, stop, model_every_poll, ended, clients_niceness) for _ in range(clients)]
    t_start = time.perf_counter()
    cpu_start = _cpu_self()
    for c in pool:
        c.start()
    # the clients stop when learn says it stopped (its summary), before it closes the server
    child_cpu = _cpu_of(child)
    while proc.poll() is None and not ended() and time.perf_counter() - t_start < max_seconds:
        if told is not None and _n_told(db) >= told:
            break
        child_cpu = _cpu_of(child) or child_cpu
        time.sleep(0.5)  # the no-client phase's cadence (learn_until)
    child_cpu = _cpu_of(child) or child_cpu
    stop.set()
    interrupted = told is not None and proc.poll() is None and not ended()
    if interrupted:
        proc.send_signal(signal.SIGINT)  # as Ctrl-C: the pending trial stays for the next phase
    try:
        proc.wait(timeout=120)
    except subprocess.TimeoutExpired:
        proc.terminate()
        proc.wait(30)
    for c in pool:
        c.join(60)
    wall = time.perf_counter() - t_start
    clients_cpu = _cpu_self() - cpu_start  # the clients' CPU time (this process), next to the learner's
    per = {}
    for e in ENDPOINTS:
        xs = [x for c in pool for x in c.samples[e]]
        errs = [x for c in pool for x in c.errors[e]]
        per[e] = {"requests": len(xs) + len(errs), "errors": len(errs), "error_examples": errs[:3],
                  "requests_per_s": (len(xs) + len(errs)) / wall if wall > 0 else None,
                  "p50_s": _pct(xs, 0.5), "p95_s": _pct(xs, 0.95), "max_s": max(xs) if xs else None}
    samples = {e: [x for c in pool for x in c.samples[e]] for e in ENDPOINTS}
    return {"port": port, "seconds": wall, "clients_cpu_seconds": clients_cpu, "dashboard_cpu_seconds": child_cpu,
            "learn_exit": proc.returncode, "learn_ok": proc.returncode == 0 or interrupted, "endpoints": per,
            "_samples": samples}


def _pooled(phases: list[dict]) -> dict:
    """The endpoints' figures over all loaded phases."""
    wall = sum(ph["seconds"] for ph in phases)
    out = {}
    for e in ENDPOINTS:
        xs = [x for ph in phases for x in ph["_samples"][e]]
        n = sum(ph["endpoints"][e]["requests"] for ph in phases)
        errs = sum(ph["endpoints"][e]["errors"] for ph in phases)
        out[e] = {"requests": n, "errors": errs,
                  "error_examples": [x for ph in phases for x in ph["endpoints"][e]["error_examples"]][:3],
                  "requests_per_s": n / wall if wall > 0 else None, "p50_s": _pct(xs, 0.5), "p95_s": _pct(xs, 0.95),
                  "max_s": max(xs) if xs else None}
    return out


def _median(xs: list[float]) -> float | None:
    return statistics.median(xs) if xs else None


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, type=Path, help="folder for the study, logs and load.json")
    ap.add_argument("--trials", type=int, default=1000, help="trials in the study before the timed proposals")
    ap.add_argument("--clients", type=int, default=20)
    ap.add_argument("--proposals", type=int, default=5, help="learner proposals timed per phase")
    ap.add_argument("--rounds", type=int, default=1, help="no-client and client phases, alternated, this many times")
    ap.add_argument("--interval", type=float, default=1.5, help="seconds between a client's polls (0: flat out)")
    ap.add_argument("--model-every-poll", action="store_true", help="fetch /api/model at every poll")
    ap.add_argument("--max-seconds", type=float, default=1800.0, help="stop a loaded phase after this long")
    ap.add_argument("--end-quiet", action="store_true", help="end with one more no-client phase")
    ap.add_argument("--clients-niceness", type=int, default=0,
                    help="run the client threads at this niceness (default 0: this process's own); 19 separates "
                    "the server's cost from the clients' own CPU (browsers on another machine)")
    args = ap.parse_args()
    if args.rounds < 1 or args.proposals < 1:
        ap.error("--rounds and --proposals must be at least 1")
    args.out.mkdir(parents=True, exist_ok=True)
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "src"))
    from mfgait.study import Study

    load_before = os.getloadavg()
    t0 = time.perf_counter()
    cfg, db = build_study(args.out, args.trials, args.proposals, args.rounds, args.proposals if args.end_quiet else 0)
    with Study.load(db) as s:
        n0 = len(s.trials)
    build_s = time.perf_counter() - t0
    rounds, loaded_phases = [], []
    for r in range(args.rounds):
        last = r == args.rounds - 1
        tag = "" if args.rounds == 1 else f"-{r + 1}"
        base = args.trials + 2 * r * args.proposals
        la0 = os.getloadavg()
        with Study.load(db) as s:
            a = len(s.trials)
        learn_until(cfg, db, args.out / f"learn-quiet{tag}.log", base + args.proposals)  # no client
        with Study.load(db) as s:
            b = len(s.trials)
        la1 = os.getloadavg()
        ph = run_clients(cfg, db, args.out, args.clients, args.interval, args.max_seconds, args.model_every_poll,
                         None if last and not args.end_quiet else base + 2 * args.proposals,
                         f"learn-dashboard{tag}.log", args.clients_niceness)
        with Study.load(db) as s:
            c = len(s.trials)
        quiet = proposal_seconds_between(db, a, b)
        busy = proposal_seconds_between(db, b, c)
        loaded_phases.append(ph)
        rounds.append({"no_clients": quiet, "with_clients": busy, "median_no_clients": _median(quiet),
                       "median_with_clients": _median(busy),
                       "ratio": _median(busy) / _median(quiet) if quiet and busy else None,
                       "dashboard_cpu_seconds": ph["dashboard_cpu_seconds"], "loaded_seconds": ph["seconds"],
                       "clients_cpu_seconds": ph["clients_cpu_seconds"], "learn_exit": ph["learn_exit"],
                       "loadavg_before_quiet": la0, "loadavg_before_loaded": la1, "loadavg_after": os.getloadavg()})
    end_quiet = None
    if args.end_quiet:
        with Study.load(db) as s:
            a = len(s.trials)
        learn_until(cfg, db, args.out / "learn-quiet-end.log", args.trials + (2 * args.rounds + 1) * args.proposals)
        with Study.load(db) as s:
            b = len(s.trials)
        end_quiet = proposal_seconds_between(db, a, b)
    q_all = [rd["median_no_clients"] for rd in rounds] + ([_median(end_quiet)] if end_quiet else [])
    to_neighbours = control = None
    if end_quiet and all(x is not None for x in q_all):
        to_neighbours = [rd["median_with_clients"] / ((q_all[i] + q_all[i + 1]) / 2) for i, rd in enumerate(rounds)]
        control = [q_all[i] / ((q_all[i - 1] + q_all[i + 1]) / 2) for i in range(1, len(q_all) - 1)]
    quiet = [x for rd in rounds for x in rd["no_clients"]] + (end_quiet or [])
    busy = [x for rd in rounds for x in rd["with_clients"]]
    q_meds = [x for x in q_all if x is not None]
    endpoints = _pooled(loaded_phases)
    wall = sum(ph["seconds"] for ph in loaded_phases)
    doc = {
        "trials_before": n0, "clients": args.clients, "interval_s": args.interval, "rounds": args.rounds,
        "clients_niceness": args.clients_niceness, "niceness": os.getpriority(os.PRIO_PROCESS, 0),
        "proposals_per_phase": args.proposals, "model_every_poll": args.model_every_poll, "build_seconds": build_s,
        "propose_seconds_no_clients": quiet, "propose_seconds_with_clients": busy,
        "propose_median_no_clients": _median(quiet), "propose_median_with_clients": _median(busy),
        "ratio_pooled": _median(busy) / _median(quiet) if quiet and busy else None,
        "ratio_median_of_rounds": _median([rd["ratio"] for rd in rounds if rd["ratio"] is not None]),
        "no_client_spread": (max(q_meds) - min(q_meds)) / statistics.median(q_meds) if len(q_meds) > 1 else None,
        "per_round": rounds, "end_quiet": end_quiet, "median_end_quiet": _median(end_quiet or []),
        "ratio_to_neighbours": to_neighbours, "control_to_neighbours": control, "seconds": wall,
        "clients_cpu_seconds": sum(ph["clients_cpu_seconds"] for ph in loaded_phases),
        "dashboard_cpu_seconds": sum(ph["dashboard_cpu_seconds"] or 0.0 for ph in loaded_phases),
        "learn_exit": [ph["learn_exit"] for ph in loaded_phases], "endpoints": endpoints,
        "loadavg_before": load_before, "loadavg_after": os.getloadavg(), "cpus": os.cpu_count(),
        "python": sys.version.split()[0],
    }
    (args.out / "load.json").write_text(json.dumps(doc, indent=1))
    print(f"{n0} trials, {args.clients} clients every {args.interval:g} s, {args.rounds} round(s), {wall:.0f} s "
          f"loaded (load average {load_before[0]:.1f} -> {doc['loadavg_after'][0]:.1f} on {os.cpu_count()} CPUs; the "
          f"clients used {doc['clients_cpu_seconds']:.0f} s of CPU, the dashboard process "
          f"{doc['dashboard_cpu_seconds']:.1f} s)")
    for e, r in endpoints.items():
        p50 = "-" if r["p50_s"] is None else f"{r['p50_s'] * 1000:.0f} ms"
        p95 = "-" if r["p95_s"] is None else f"{r['p95_s'] * 1000:.0f} ms"
        rate = 0.0 if r["requests_per_s"] is None else r["requests_per_s"]
        print(f"  {e:<12} {r['requests']:6d} requests  {r['errors']} errors  {rate:.1f}/s  p50 {p50}  p95 {p95}")
    for i, rd in enumerate(rounds, 1):
        print(f"  round {i}: median s per proposal {rd['median_no_clients']} without clients, "
              f"{rd['median_with_clients']} with (ratio {rd['ratio']}); dashboard CPU {rd['dashboard_cpu_seconds']} s")
    print(f"  learner: median seconds per proposal {doc['propose_median_no_clients']} without clients, "
          f"{doc['propose_median_with_clients']} with (pooled ratio {doc['ratio_pooled']}, median of rounds' ratios "
          f"{doc['ratio_median_of_rounds']}, spread of the no-client medians {doc['no_client_spread']})")
    if to_neighbours is not None:
        print(f"  each loaded phase against the mean of the no-client phases around it: "
              f"{[round(x, 3) for x in to_neighbours]}; each inner no-client phase against its neighbours (control): "
              f"{[round(x, 3) for x in control]}")
    print(f"  -> {args.out / 'load.json'}")
    ok = all(r["errors"] == 0 for r in endpoints.values()) and all(ph["learn_ok"] for ph in loaded_phases)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
