"""The dashboard's CPU time for its two polled documents after one commit, on a copy of a study.

After each of ``--commits`` commits (a simulated trial asked and told, as the learner does) it requests
``/api/study`` and ``/api/trials`` once (Starlette's TestClient, in this process) and measures this process's CPU
time for the two requests: what the dashboard pays per commit of the learner, whatever the number of clients
(they then get the same bytes). Run it with the ``src`` of the code to measure first on ``PYTHONPATH``; it works
with any version that has :func:`mfgait.dashboard.app.create_app`.

    python benchmarks/dashboard/per_commit.py runs/dashboard-load/load.db [--commits 10]
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import tempfile
import time
from pathlib import Path


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("study", type=Path, help="a study file (copied: the original is not written)")
    ap.add_argument("--commits", type=int, default=10)
    args = ap.parse_args()
    from starlette.testclient import TestClient

    from mfgait.dashboard.app import create_app
    from mfgait.study import Study

    with tempfile.TemporaryDirectory() as tmp:
        db = Path(tmp) / "s.db"
        shutil.copy(args.study, db)
        c = TestClient(create_app(db), base_url="http://127.0.0.1:8750")
        c.get("/api/study")
        c.get("/api/trials")
        cpu = []
        with Study.load(db) as w:
            for i in range(args.commits):
                t = w.ask({n: 0.5 + 0.01 * i for n in w.param_names}, "sim")
                w.tell(t, 12.0, user_attrs={"falls": 0})
                t0 = time.process_time()
                assert c.get("/api/study").status_code == 200 and c.get("/api/trials").status_code == 200
                cpu.append(time.process_time() - t0)
            n = len(w.trials)
    print(f"{n} trials: CPU seconds for /api/study + /api/trials after a commit, {args.commits} commits: "
          f"median {statistics.median(cpu):.4f}, min {min(cpu):.4f}, max {max(cpu):.4f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
