"""The video of the simulated trial at a trial's gains, on demand, rendered in a worker process and
cached as a GIF in the study's output folder (``<study>-dashboard/``).

The trial is the study's simulation setup as stored with the study (``options["config"]``): the fixed
gains plus the trial's learned ones, the protocol (walk in place, then forward), the ``[sim] world``
overrides and the seed of the trial's first simulated run (``trial_seed(seed, SIM_STREAM, number, 0)``,
so the video of a simulated trial is its first run). It is rendered by :mod:`mfgait.sim.video`, as
``mfgait sim trial --video`` does. A study whose ``[sim] runner`` is not mfgait's MuJoCo runner gets
the MuJoCo simulation with the default world (and a note saying so).
"""

from __future__ import annotations

import concurrent.futures as cf
import hashlib
import json
import multiprocessing as mp
import os
import threading
from pathlib import Path
from typing import Any

from mfgait.robot.outcome import DEFAULT_RUNNER
from mfgait.sim.protocol import TrialConfig

WIDTH, HEIGHT, FPS = 400, 300, 15  # a 13.5 s trial: about 200 frames, a GIF of a few MB


def output_dir(study_path: Path) -> Path:
    """The dashboard's folder next to the study file: cached videos and uploaded logs."""
    return study_path.with_name(study_path.stem + "-dashboard")


def video_spec(config: dict, params: dict[str, float], seed: int) -> dict[str, Any]:
    """What the video shows: gains, seed, world overrides and protocol (JSON-able; hashed for the cache)."""
    sim = config.get("sim") or {}
    cost = config.get("cost") or {}
    runner = sim.get("runner") or DEFAULT_RUNNER
    custom = runner != DEFAULT_RUNNER
    gains = {**{str(k): float(v) for k, v in (config.get("fixed_gains") or {}).items()},
             **{k: float(v) for k, v in params.items()}}
    return {
        "gains": gains,
        "seed": int(seed),
        "world": {} if custom else dict(sim.get("world") or {}),
        "protocol": {"walk_in_place": float(cost.get("walk_in_place", TrialConfig.walk_in_place)),
                     "walk_forward": float(cost.get("walk_forward", TrialConfig.walk_forward))},
        "note": (f"the study's simulation is the custom runner {runner!r}; this is mfgait's MuJoCo simulation "
                 "(default world) at the same gains") if custom else None,
    }


def spec_key(spec: dict[str, Any]) -> str:
    text = json.dumps({k: spec[k] for k in ("gains", "seed", "world", "protocol")}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def render_gif(spec: dict[str, Any], out: str) -> dict[str, Any]:
    """Run the trial with a recorder and write the GIF to ``out`` (atomically). In the worker process."""
    from mfgait.sim import SimRunner, TrialConfig
    from mfgait.sim.video import Recorder

    runner = SimRunner("sim", world_overrides=spec["world"] or None)
    rec = Recorder(runner.model, width=WIDTH, height=HEIGHT, fps=FPS)
    try:
        res = runner.run(spec["gains"], seed=spec["seed"], trial=TrialConfig(**spec["protocol"]), recorder=rec,
                         log_joints=False)
        tmp = Path(out).with_suffix(".part.gif")
        rec.save(tmp)
        os.replace(tmp, out)
    finally:
        rec.close()
    s = res.summary
    return {"frames": len(rec.frames), "fell": bool(s["fell"]), "fall_time": s.get("fall_time"),
            "distance": s.get("distance")}


class VideoJobs:
    """One worker process (spawned on first use) renders the requested videos one after the other."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._pool: cf.ProcessPoolExecutor | None = None
        self._jobs: dict[str, cf.Future] = {}

    def status(self, folder: Path, spec: dict[str, Any], start: bool) -> dict[str, Any]:
        key = spec_key(spec)
        path = folder / f"sim-{key}.gif"
        out: dict[str, Any] = {"key": key, "note": spec.get("note"), "seed": spec["seed"]}
        with self._lock:
            job = self._jobs.get(key)
            if job is not None and job.done():
                exc = job.exception()
                if exc is not None:
                    del self._jobs[key]
                    return {**out, "state": "error", "error": f"{type(exc).__name__}: {exc}"}
                out["summary"] = job.result()
            if path.is_file():
                return {**out, "state": "ready", "file": path.name}
            if job is not None:
                return {**out, "state": "rendering"}
            if not start:
                return {**out, "state": "none"}
            folder.mkdir(parents=True, exist_ok=True)
            if self._pool is None:
                self._pool = cf.ProcessPoolExecutor(max_workers=1, mp_context=mp.get_context("spawn"))
            self._jobs[key] = self._pool.submit(render_gif, spec, str(path))
            return {**out, "state": "rendering"}

    def close(self) -> None:
        with self._lock:
            if self._pool is not None:
                self._pool.shutdown(wait=False, cancel_futures=True)
                self._pool = None
