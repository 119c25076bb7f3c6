"""Make ``schema2_study.db`` and ``schema2_study_next.json``: a study file as mfgait wrote it before the
``fitted_spec`` column (schema version 2), for ``tests/test_study_migration.py``.

Run with the mfgait of commit 5a7171f (schema 2) on PYTHONPATH::

    git worktree add /tmp/mfgait-schema2 5a7171f
    PYTHONPATH=/tmp/mfgait-schema2/src python tests/data/make_schema2_study.py tests/data

The study: two enqueued trials, three MF-ES proposals with a MAP fit told their cost (one excluded, one
failed trial in between), and a fourth proposal left pending (as if ``learn`` was killed after ``ask``).
The JSON records what that version did next on a copy of the file: the pending trial told its cost, then
the next proposal (number, source, params, fitted_spec, recommendation).
"""

import json
import shutil
import sys
from pathlib import Path

from mfgait.study import Study

PARAMS = {"x0": (0.0, 1.0), "x1": (0.0, 1.0)}
FAST = {"n_candidates": 64, "n_representers": 20, "n_local": 1, "local_maxiter": 5}


def objective(params: dict, source: str) -> float:
    x0, x1 = params["x0"], params["x1"]
    return float((x0 - 0.6) ** 2 + (x1 - 0.3) ** 2 + (0.1 * x0 if source == "sim" else 0.0))


def build(path: Path) -> None:
    s = Study.create(path, PARAMS, {"sim": 1.0, "real": 3.0}, method="mfes", seed=7, options=FAST)
    s.enqueue({"x0": 0.2, "x1": 0.8}, "real")
    s.enqueue({"x0": 0.7, "x1": 0.1}, "sim")
    for _ in range(2):
        t = s.ask()
        s.tell(t, objective(t.params, t.source))
    for i in range(3):
        t = s.ask()
        s.tell(t, objective(t.params, t.source), user_attrs={"fell": False})
        if i == 0:
            s.fail(s.ask({"x0": 0.5, "x1": 0.5}, "sim"), "the simulation crashed")
    s.exclude(2, "a cable pulled the robot")
    s.annotate(3, "a note")
    s.ask()  # left pending
    s.close()


def main(out: Path) -> None:
    db = out / "schema2_study.db"
    build(db)
    work = out / "schema2_study_work.db"
    shutil.copy(db, work)
    s = Study.load(work)
    pending = s.ask()
    s.tell(pending, objective(pending.params, pending.source))
    nxt = s.ask()
    record = {"pending": pending.number, "pending_value": objective(pending.params, pending.source),
              "model_for_fit_before": None, "next": {"number": nxt.number, "source": nxt.source,
                                                     "params": nxt.params,
                                                     "fitted_spec": nxt.info.get("fitted_spec"),
                                                     "recommendation": nxt.info.get("recommendation")}}
    s.close()
    s = Study.load(db)
    record["model_for_fit_before"] = s.model_for_fit().to_dict()
    s.close()
    work.unlink()
    (out / "schema2_study_next.json").write_text(json.dumps(record, indent=1) + "\n")


if __name__ == "__main__":
    main(Path(sys.argv[1]))
