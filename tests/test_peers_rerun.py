"""The re-run subsection beside the recorded peer section (benchmarks/peers/rerun.py; no peer library needed)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.peers.report import BEGIN, END  # noqa: E402
from benchmarks.peers.rerun import RBEGIN, REND, recorded_rows, replace_rerun, subsection  # noqa: E402

RECORDED = f"""# Results

mfgait part A

{BEGIN}
## Side by side

### toy (budget 8; seeds 3)

| method | seeds | regret @ cost 4 | regret @ cost 8 | real / sim evals @ 8 | s / proposal | s / ask incl. rec. |
|---|---|---|---|---|---|---|
| `emukit-miso-es` | 2 (+1 crashed) | n/a | 0.5 [0.25, 0.75] | 2 / 3 | 9.1 | 9.2 |
| `botorch-mf-mes` | 3 | 1.5 [1, 2] | 2.5e-03 [1.0e-03, 0.004] | 3 / 2 | 3.5 | 4 |
| `mfes` | 3 | 2 [2, 2] | 9 [9, 9] | 3 / 2 | 0.3 | 0.3 |

### Speed: one proposal

| `botorch-mf-mes` | 4 | 150 | 3 | 5.48 | 5.48 | 4.82 | 1.89 | 2.93 | 0.71 |
{END}

## later part B
"""


def _run(method, seed, regrets):
    tr = [{"cost": float(c), "n_real": 1, "regret": r, "origin": "proposed", "seconds": 0.1, "rec_s": 0.0}
          for c, r in zip([4, 8], regrets, strict=True)]
    return {"problem": "toy", "method": method, "seed": seed, "trace": tr}


def test_recorded_rows_reads_peer_medians_only():
    rows = recorded_rows(RECORDED)
    assert set(rows) == {"toy"}  # the speed table is not a problem table
    assert set(rows["toy"]) == {"emukit-miso-es", "botorch-mf-mes"}  # mfgait's rows are not "recorded peers"
    assert rows["toy"]["emukit-miso-es"]["medians"] == [None, 0.5]
    assert rows["toy"]["emukit-miso-es"]["seeds"] == "2 (+1 crashed)"
    assert rows["toy"]["botorch-mf-mes"]["medians"] == pytest.approx([1.5, 2.5e-3])
    assert recorded_rows("no section here") == {}


def test_subsection_compares_and_keeps_the_recorded_section(tmp_path):
    runs = [_run("mfes", s, [2.0, r]) for s, r in enumerate([1e-3, 2e-3, 3e-3])]  # median 2e-3 at cost 8
    runs += [_run("mfes-fit", s, [1.0, r]) for s, r in enumerate([0.1, 0.2, 0.3])]  # median 0.2
    runs += [_run("botorch-mf-mes", s, [1.0, r]) for s, r in enumerate([0.01, 0.05])]  # re-run on seeds 0, 1
    data = {"runs": runs, "problems": ["toy"], "budgets": {"toy": 8.0}, "protocol": {"fractions": [0.5, 1.0]},
            "commands": ["python -m benchmarks.peers.compare --problems toy"], "mfgait_code": {"commit": "abc1234"}}
    body = subsection(data, RECORDED, "r0 (2026-01-01)")
    assert "python -m benchmarks.peers.compare --problems toy" in body and "`abc1234`" in body
    # mfes-fit 1 vs mfes 2 at cost 4 (beats), 0.2 vs 2e-3 at cost 8 (loses)
    assert "cost 4: 1 beats 2; cost 8: 0.2 LOSES to 2.0e-03" in body
    # best recorded peer at the full budget is botorch-mf-mes (2.5e-3): mfes beats it, mfes-fit loses
    assert "`mfes` at cost 8: 2.0e-03 beats the best recorded peer `botorch-mf-mes` 2.5e-03" in body
    assert "`mfes-fit` at cost 8: 0.2 LOSES to the best recorded peer `botorch-mf-mes` 2.5e-03" in body
    # the re-run peer is compared on its own seeds: mfes median of seeds 0, 1 = 1.5e-3, mfes-fit 0.15, peer 0.03
    assert "seeds 0..1 (2) at cost 8: `mfes-fit` 0.15 LOSES to `botorch-mf-mes` 0.03; `mfes` 1.5e-03 beats" in body
    assert "| `botorch-mf-mes` (recorded r0 (2026-01-01)) | 3 | 1.5 [1, 2] |" in body
    assert "recorded 2.5e-03 on 3 seeds (different seed sets" in body
    # the same seeds 0..2 as the recorded row: a reproduction check, exact as printed
    same = [r for r in runs if r["method"] != "botorch-mf-mes"]
    same += [_run("botorch-mf-mes", s, [m, r]) for s, (m, r) in enumerate([(1.0, 1e-3), (1.5, 2.5e-3), (2.0, 4e-3)])]
    assert "its recorded row (same seeds): the same medians" in subsection({**data, "runs": same}, RECORDED, "r0")
    same[-1]["trace"][-1]["regret"] = 9e-3  # median of 1e-3, 2.5e-3, 9e-3 is still 2.5e-3
    same[-2]["trace"][-1]["regret"] = 8e-3  # now 8e-3
    assert "DIFFERENT medians: 1.5 vs 1.5, 8.0e-03 vs 2.5e-03" in subsection({**data, "runs": same}, RECORDED, "r0")
    assert "**1 of 1** problems (toy)" in body and "**0 of 1** problems." in body

    f = tmp_path / "RESULTS.md"
    f.write_text(RECORDED)
    replace_rerun(f, body)
    t1 = f.read_text()
    recorded = RECORDED.split(BEGIN)[1].split(END)[0]
    assert recorded in t1 and t1.index(END) < t1.index(RBEGIN) < t1.index(REND) < t1.index("## later part B")
    replace_rerun(f, "v2")  # a second write replaces the subsection, nothing else
    t2 = f.read_text()
    assert t2.count(RBEGIN) == 1 and f"{RBEGIN}\nv2\n{REND}" in t2 and recorded in t2
    assert t2.replace(f"{RBEGIN}\nv2\n{REND}", "") == t1.replace(t1[t1.index(RBEGIN):t1.index(REND) + len(REND)], "")


def test_compare_seed_list_runs_only_those_seeds(tmp_path):
    from benchmarks.peers.compare import main

    out = tmp_path / "runs.json"
    done = {"problem": "forrester", "method": "es", "seed": 3, "trace": [{"cost": 3.0, "regret": 1.0}]}
    out.write_text(json.dumps({"runs": [done]}))
    # seed 3 is the only one asked for and it exists: nothing runs (seeds 0..2 would, without --seed-list)
    assert main(["--problems", "forrester", "--methods", "es", "--seed-list", "3", "--resume", "--out", str(out),
                 "--no-results", "--jobs", "1"]) == 0
    data = json.loads(out.read_text())
    assert data["runs"] == [done] and data["seeds"] == [3]
    assert main(["--problems", "forrester", "--methods", "es", "--seed-list", "x", "--out", str(out),
                 "--no-results"]) == 2
