"""``python -m benchmarks.peers.rerun``: a re-run of some methods beside the recorded peer section.

The peer section of ``benchmarks/RESULTS.md`` (between ``<!-- peers:begin -->`` and ``<!-- peers:end -->``) was
generated from a JSON that is not kept. When only some methods are run again (mfgait's, after its defaults
changed), this writes a separate subsection right after that section, between ``<!-- peers-rerun:begin -->`` and
``<!-- peers-rerun:end -->``: per problem, the re-run methods' rows (mfgait's ``summarize`` statistics, as
``report.problem_table``) and, below them, the recorded peer rows copied verbatim from the recorded section and
labelled as recorded; then the comparisons ``mfes-fit`` vs ``mfes`` at every budget and each of them against
the best recorded peer (same seeds 0..9, same designs) and against a re-run peer (on the seeds that peer ran).
The recorded section is read, never rewritten.

    python -m benchmarks.peers.rerun --out benchmarks/out/peers2.json --merge benchmarks/out/peers2-spot.json \\
        --recorded-label "825e9b5, 2026-12-14"
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

from benchmarks.peers.report import (
    BEGIN,
    END,
    MFGAIT_NAMES,
    _fmt,
    problem_table,
    summarize_problem,
)

RBEGIN = "<!-- peers-rerun:begin -->"
REND = "<!-- peers-rerun:end -->"
OURS = ("mfes-fit", "mfes")


def recorded_rows(text: str) -> dict[str, dict[str, dict]]:
    """Peer rows of the recorded section: ``{problem: {method: {"line": str, "seeds": str, "medians": [...]}}}``.

    Only tables under ``### <problem> (budget ...`` headings and only methods that are not mfgait's are read; a
    cell ``"0.171 [0.0717, 3.93]"`` gives the median 0.171, ``"n/a"`` gives None.
    """
    if BEGIN not in text or END not in text:
        return {}
    body = text.split(BEGIN, 1)[1].split(END, 1)[0]
    out: dict[str, dict[str, dict]] = {}
    problem = None
    for line in body.splitlines():
        h = re.match(r"^### (\S+) \(budget", line)
        if h:
            problem = h.group(1)
            continue
        if line.startswith("### "):
            problem = None
        m = re.match(r"^\| `([^`]+)` \| ([^|]+) \|(.*)$", line)
        if problem is None or not m or m.group(1) in MFGAIT_NAMES:
            continue
        cells = [c.strip() for c in m.group(3).split("|")]
        medians = []
        for c in cells:
            if not re.match(r"^(n/a|-?[0-9.e+-]+ \[)", c):
                break
            medians.append(None if c == "n/a" else float(c.split(" ", 1)[0]))
        out.setdefault(problem, {})[m.group(1)] = {"line": line, "seeds": m.group(2).strip(), "medians": medians}
    return out


def _word(ours: float, other: float) -> str:
    tol = 1e-9 + 1e-3 * max(abs(ours), abs(other))  # the tie tolerance of report.compare_at
    return "ties with" if abs(ours - other) <= tol else ("beats" if ours < other else "LOSES to")


def problem_block(problem: str, runs: list[dict], budgets: list[float], recorded: dict[str, dict],
                  label: str) -> tuple[str, dict]:
    """Markdown for one problem and its full-budget outcome ``{ours: (word vs best recorded peer, ...)}``."""
    methods = list(dict.fromkeys(r["method"] for r in runs))
    methods = [m for m in OURS if m in methods] + [m for m in methods if m not in OURS]
    summary = summarize_problem(runs, methods, budgets)
    lines = [f"#### {problem} (budget {budgets[-1]:g})", "", problem_table(summary, budgets)]
    for m, rec in recorded.items():  # the recorded rows, verbatim but for the label
        lines.append(rec["line"].replace(f"| `{m}` |", f"| `{m}` (recorded {label}) |", 1))
    lines.append("")
    med = {m: [summary[m][f"{b:g}"].get("median") for b in budgets] for m in summary}
    outcome = {}
    if all(o in med for o in OURS):
        words = []
        for b, a, c in zip(budgets, med["mfes-fit"], med["mfes"], strict=True):
            if a is not None and c is not None:
                words.append(f"cost {b:g}: {_fmt(a)} {_word(a, c)} {_fmt(c)}")
        lines.append("- `mfes-fit` (new default) against `mfes` (offline), median regret: " + "; ".join(words))
    for o in OURS:
        if o not in med or med[o][-1] is None:
            continue
        peers = {m: r["medians"][-1] for m, r in recorded.items()
                 if len(r["medians"]) == len(budgets) and r["medians"][-1] is not None}
        if peers:
            best = min(peers, key=peers.get)
            w = _word(med[o][-1], peers[best])
            outcome[o] = w
            lines.append(f"- `{o}` at cost {budgets[-1]:g}: {_fmt(med[o][-1])} {w} the best recorded peer "
                         f"`{best}` {_fmt(peers[best])} (recorded {label}, seeds {recorded[best]['seeds']})")
    ok = [r for r in runs if not r.get("error")]
    for p in [m for m in methods if m not in MFGAIT_NAMES]:  # a peer re-run here: ours on its seeds only
        seeds = sorted({r["seed"] for r in ok if r["method"] == p})
        if not seeds:
            continue
        sub = summarize_problem([r for r in ok if r["seed"] in seeds], methods, budgets)
        pv = sub[p][f"{budgets[-1]:g}"].get("median")
        parts = []
        for o in OURS:
            ov = sub.get(o, {}).get(f"{budgets[-1]:g}", {}).get("median")
            if ov is not None and pv is not None:
                parts.append(f"`{o}` {_fmt(ov)} {_word(ov, pv)} `{p}` {_fmt(pv)}")
        if parts:
            lines.append(f"- re-run `{p}`, on its seeds {seeds[0]}..{seeds[-1]} ({len(seeds)}) at cost "
                         f"{budgets[-1]:g}: " + "; ".join(parts))
        if p in recorded and len(recorded[p]["medians"]) == len(budgets):
            mine = [_fmt(summary[p][f"{b:g}"].get("median")) for b in budgets]
            theirs = [_fmt(v) for v in recorded[p]["medians"]]
            same_seeds = seeds == list(range(len(seeds))) and recorded[p]["seeds"] == str(len(seeds))
            if same_seeds:
                word = ("the same medians at every budget (as printed)" if mine == theirs
                        else "DIFFERENT medians: " + ", ".join(f"{a} vs {b}" for a, b in zip(mine, theirs,
                                                                                           strict=True)))
                lines.append(f"- re-run `{p}` against its recorded row (same seeds): {word}")
            else:
                lines.append(f"- re-run `{p}` median at cost {budgets[-1]:g}: {mine[-1]} on seeds "
                             f"{seeds[0]}..{seeds[-1]}; recorded {theirs[-1]} on {recorded[p]['seeds']} seeds "
                             "(different seed sets, not a reproduction check)")
    return "\n".join(lines).rstrip() + "\n", outcome


def subsection(data: dict, results_text: str, label: str, preface: str = "") -> str:
    """The whole re-run subsection (without the markers)."""
    rec = recorded_rows(results_text)
    code = data.get("mfgait_code", {})
    dirty = code.get("uncommitted") or []
    head = [
        "## Re-run of mfgait's methods beside the recorded peers",
        "",
        "_Generated by `python -m benchmarks.peers.rerun` from the JSON of the commands below; the peer rows "
        f"marked \"recorded\" are copied from the section above (recorded {label}), not re-run unless a row "
        "without that mark says so._",
        "",
        "```",
        *data.get("commands", []),
        "```",
        "",
        f"Code of the last command: `{code.get('commit', '?')}`"
        + (f" + uncommitted {', '.join(dirty)}" if dirty else "")
        + f"; run {data.get('started', '?')} to {data.get('finished', '?')}, "
        f"{data.get('protocol', {}).get('jobs', '?')} task(s) at a time on a shared 2-core machine.",
        "",
    ]
    if preface:
        head += [preface.rstrip(), ""]
    blocks, tally = [], {o: {} for o in OURS}
    for p in data.get("problems", []):
        runs = [r for r in data["runs"] if r["problem"] == p]
        if not runs:
            continue
        b = float(data["budgets"][p])
        budgets = [b * f for f in data.get("protocol", {}).get("fractions", [0.25, 0.5, 0.75, 1.0])]
        text, outcome = problem_block(p, runs, budgets, rec.get(p, {}), label)
        blocks.append(text)
        for o, w in outcome.items():
            tally[o][p] = w
    tail = []
    for o in OURS:
        if tally[o]:
            good = [p for p, w in tally[o].items() if w != "LOSES to"]
            tail.append(f"- `{o}`: at least as good as the best recorded peer at the full budget on "
                        f"**{len(good)} of {len(tally[o])}** problems"
                        + (f" ({', '.join(good)})" if good else "") + ".")
    return "\n".join(head) + "\n" + "\n".join(blocks) + ("\n" + "\n".join(tail) + "\n" if tail else "")


def replace_rerun(path: Path, body: str) -> None:
    """Write ``body`` between the re-run markers; absent, insert them right after the recorded peer section."""
    text = Path(path).read_text()
    block = f"{RBEGIN}\n{body.rstrip()}\n{REND}"
    if RBEGIN in text and REND in text:
        text = re.sub(re.escape(RBEGIN) + r".*?" + re.escape(REND), lambda _m: block, text, count=1, flags=re.S)
    elif END in text:
        i = text.index(END) + len(END)
        text = text[:i] + "\n\n" + block + text[i:]
    else:
        text = text.rstrip() + "\n\n" + block + "\n"
    Path(path).write_text(text)


def main(argv: list[str] | None = None) -> int:
    from benchmarks.peers.compare import merge

    p = argparse.ArgumentParser(prog="python -m benchmarks.peers.rerun", description=__doc__.split("\n")[0])
    p.add_argument("--out", type=Path, required=True, help="the re-run's JSON (from benchmarks.peers.compare)")
    p.add_argument("--merge", nargs="*", default=[], help="more JSON files folded in (e.g. a spot check)")
    p.add_argument("--results", type=Path, default=Path("benchmarks/RESULTS.md"))
    p.add_argument("--recorded-label", default="earlier run", help="commit/date of the recorded section")
    p.add_argument("--preface", type=Path, default=None, help="a hand-written note put above the tables")
    p.add_argument("--print", action="store_true", help="print the subsection instead of writing it")
    args = p.parse_args(argv)
    data = json.loads(args.out.read_text())
    for other in args.merge:
        data = merge(data, json.loads(Path(other).read_text()))
    pre = args.preface.read_text() if args.preface else ""
    body = subsection(data, args.results.read_text(), args.recorded_label, pre)
    if args.print:
        print(body)
    else:
        replace_rerun(args.results, body)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
