"""Statistics of the comparison and the peer section of ``benchmarks/RESULTS.md``.

Regret statistics come from mfgait's own ``mfgait.bench.runner.summarize`` (median and quartiles of
the inference regret at each budget, median real evaluations), applied to mfgait's and the peers' runs
alike. The section lives between ``<!-- peers:begin -->`` and ``<!-- peers:end -->``; rewriting it leaves
the rest of the file (mfgait's own sections, written by the bench work) byte for byte unchanged.
Hand-written analysis of a run is kept in ``benchmarks/peers/NOTES.md`` and copied into the section.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

BEGIN = "<!-- peers:begin -->"
END = "<!-- peers:end -->"
NOTES = Path(__file__).with_name("NOTES.md")


def quartiles(values: list[float]) -> tuple[float, float, float]:
    """(25th percentile, median, 75th percentile), numpy's linear interpolation; NaN if empty."""
    v = np.asarray([x for x in values if x is not None and np.isfinite(x)], dtype=float)
    if v.size == 0:
        return (math.nan, math.nan, math.nan)
    q25, q50, q75 = np.percentile(v, [25, 50, 75])
    return float(q25), float(q50), float(q75)


def proposal_times(run: dict) -> tuple[list[float], list[float]]:
    """(seconds per proposal, seconds per ask incl. recommendation) of one run.

    mfgait: ``seconds_propose`` of each proposed trial, plus its ``seconds_recommend`` for the ask.
    Peers: fit + acquisition, plus the posterior-mean minimization for the ask.
    """
    if "recommend_seconds" in run:  # an mfgait run
        prop = list(run.get("proposal_seconds", []))
        rec = list(run.get("recommend_seconds", []))
        return prop, [p + r for p, r in zip(prop, rec, strict=False)]
    prop, ask = [], []
    for e in run["trace"]:
        if e.get("origin") == "proposed" and "seconds" in e:
            prop.append(float(e["seconds"]))
            ask.append(float(e["seconds"]) + float(e.get("rec_s", 0.0)))
    return prop, ask


def summarize_problem(runs: list[dict], methods: list[str], budgets: list[float]) -> dict:
    """mfgait's regret summary plus timing per method (only methods with runs)."""
    from mfgait.bench.runner import summarize, value_at_budget

    present = [m for m in methods if any(r["method"] == m for r in runs)]
    ok = [r for r in runs if not r.get("error")]
    out = summarize(ok, present, budgets)
    for m in present:
        mr = [r for r in ok if r["method"] == m]
        prop = [t for r in mr for t in proposal_times(r)[0]]
        ask = [t for r in mr for t in proposal_times(r)[1]]
        out[m]["_timing"] = {
            "n_seeds": len(mr),
            "n_failed": sum(1 for r in runs if r["method"] == m and r.get("error")),
            "sec_per_proposal": float(np.median(prop)) if prop else math.nan,
            "sec_per_ask": float(np.median(ask)) if ask else math.nan,
            "n_proposals": len(prop),
        }
        n_sim = [value_at_budget(r["trace"], budgets[-1], "n_sim") for r in mr]
        n_sim = [v for v in n_sim if v is not None]
        out[m]["_timing"]["median_n_sim"] = float(np.median(n_sim)) if n_sim else math.nan
    return out


def _fmt(v) -> str:
    if v is None or not np.isfinite(v):
        return "n/a"
    if v == 0:
        return "0"
    a = abs(v)
    if a >= 100:
        return f"{v:.0f}"
    if a >= 0.01:
        return f"{v:.3g}"
    return f"{v:.1e}"


def sim_minimizer_regret(problem_name: str, n_random: int = 20000, n_starts: int = 10) -> float | None:
    """Real inference regret of the sim source's own minimizer (how much trusting the sim alone costs).

    Random search over the box (seeded), then L-BFGS-B on the sim source from the ``n_starts`` best points.
    None for a problem without a sim source or without a known optimum.
    """
    from scipy.optimize import minimize

    from mfgait.bench import load_problem

    prob = load_problem(problem_name)
    if getattr(prob, "f_sim", None) is None or getattr(prob, "optimum", None) is None:
        return None
    b = np.asarray(prob.bounds, dtype=float)
    U = b[:, 0] + np.random.default_rng(0).random((n_random, b.shape[0])) * (b[:, 1] - b[:, 0])
    fs = prob.evaluate(U, "sim")
    runs = [minimize(lambda x: prob(x, "sim"), U[i], bounds=b, method="L-BFGS-B") for i in np.argsort(fs)[:n_starts]]
    best = min(runs, key=lambda r: r.fun)
    return float(prob(best.x, "real") - prob.optimum)


def problem_table(summary: dict, budgets: list[float]) -> str:
    """Markdown: one row per method; median [q25, q75] regret per budget, real evals, seconds."""
    head = (["method", "seeds"] + [f"regret @ cost {b:g}" for b in budgets]
            + [f"real / sim evals @ {budgets[-1]:g}", "s / proposal", "s / ask incl. rec."])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for method, s in summary.items():
        failed = s["_timing"].get("n_failed", 0)
        cells = [f"`{method}`", str(s["_timing"]["n_seeds"]) + (f" (+{failed} crashed)" if failed else "")]
        for b in budgets:
            e = s[f"{b:g}"]
            cells.append("n/a" if "median" not in e else f"{_fmt(e['median'])} [{_fmt(e['q25'])}, {_fmt(e['q75'])}]")
        last = s[f"{budgets[-1]:g}"]
        cells += [f"{_fmt(last.get('median_n_real'))} / {_fmt(s['_timing'].get('median_n_sim', math.nan))}",
                  _fmt(s["_timing"]["sec_per_proposal"]),
                  _fmt(s["_timing"]["sec_per_ask"])]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


MFGAIT_NAMES = ("mfes", "es", "ei", "random", "mfes-fit", "es-fit")


def compare_at(summary: dict, budget: float, ours: str) -> tuple[str, float, str, float] | None:
    """(word, our median, best peer, its median) at one budget; word is beats / ties with / LOSES to.

    Only peers run on as many seeds as ``ours`` count (crashed runs included), so that a peer with a
    partial run is not compared on a different set of seeds.
    """
    if ours not in summary:
        return None

    def n_run(m: str) -> int:
        t = summary[m].get("_timing", {})
        return int(t.get("n_seeds", 0)) + int(t.get("n_failed", 0))

    peers = [m for m in summary if m not in MFGAIT_NAMES and n_run(m) >= n_run(ours)]
    if not peers:
        return None
    key = f"{budget:g}"
    ov = summary[ours][key].get("median")
    pv = {m: summary[m][key].get("median") for m in peers if summary[m][key].get("median") is not None}
    if ov is None or not pv:
        return None
    best = min(pv, key=pv.get)
    tol = 1e-9 + 1e-3 * max(abs(ov), abs(pv[best]))
    word = "ties with" if abs(ov - pv[best]) <= tol else ("beats" if ov < pv[best] else "LOSES to")
    return word, ov, best, pv[best]


def verdict(summary: dict, budgets: list[float], ours: str = "mfes") -> list[str]:
    """One line per budget: one of mfgait's methods against the best peer (lowest median regret)."""
    out = []
    for b in budgets:
        c = compare_at(summary, b, ours)
        if c is not None:
            word, ov, best, bv = c
            out.append(f"- cost {b:g}: `{ours}` {_fmt(ov)} {word} the best peer `{best}` {_fmt(bv)}")
    return out


def scoreboard(summaries: dict[str, tuple[dict, list[float]]], ours: tuple[str, ...] = ("mfes", "mfes-fit")) -> str:
    """Markdown: per problem, each of ``ours`` against the best peer at every budget (W / T / L), and totals."""
    rows, totals = [], {o: {"final": 0, "all": 0, "n": 0} for o in ours}
    n_budgets = max((len(b) for _, b in summaries.values()), default=0)
    head = ["problem", "method"] + [f"{i + 1}/{n_budgets} budget" for i in range(n_budgets)]
    for prob, (summ, budgets) in summaries.items():
        for o in ours:
            cs = [compare_at(summ, b, o) for b in budgets]
            if any(c is None for c in cs):
                continue
            letters = ["W" if c[0] == "beats" else "T" if c[0] == "ties with" else "L" for c in cs]
            rows.append(f"| {prob} | `{o}` | " + " | ".join(
                f"{x} ({_fmt(c[1])} vs {_fmt(c[3])})" for x, c in zip(letters, cs, strict=True)) + " |")
            t = totals[o]
            t["n"] += 1
            t["final"] += letters[-1] != "L"
            t["all"] += all(x != "L" for x in letters)
    if not rows:
        return ""
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head), *rows, ""]
    for o, t in totals.items():
        if t["n"]:
            lines.append(f"- `{o}`: at least as good as the best peer (W or T) at the full budget on "
                         f"**{t['final']} of {t['n']}** problems, at every budget on {t['all']} of {t['n']}.")
    return "\n".join(lines)


def speed_table(rows: list[dict]) -> str:
    lines = ["| method | d | n | repeats | s / proposal + rec. (median) | CPU s | proposal | of it: fit "
             "| of it: acquisition | recommendation |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| `{r['method']}` | {r['d']} | {r['n']} | {r['repeats']} | {_fmt(r['median_seconds'])} | "
                     f"{_fmt(r.get('median_cpu_seconds'))} | "
                     f"{_fmt(r.get('median_propose_seconds'))} | {_fmt(r.get('median_fit_seconds'))} | "
                     f"{_fmt(r.get('median_acq_seconds'))} | {_fmt(r.get('median_recommend_seconds'))} |")
    return "\n".join(lines)


def speed_verdict(rows: list[dict]) -> list[str]:
    """The speed ratios of each peer to mfgait's MF-ES (wall and CPU), and the 10x goal against emukit."""
    by = {r["method"]: r for r in rows}
    ours = by.get("mfes")
    if not ours or not ours.get("median_seconds"):
        return []
    out = []
    for m, r in by.items():
        if m == "mfes" or not r.get("median_seconds"):
            continue
        ratio = r["median_seconds"] / ours["median_seconds"]
        cpu = (r.get("median_cpu_seconds") or math.nan) / (ours.get("median_cpu_seconds") or math.nan)
        line = f"- `{m}` / `mfes`: **{ratio:.1f}x** wall, {cpu:.1f}x CPU"
        if m == "emukit-miso-es":
            line += (" (the goal is at least 10x at equal representer points: "
                     + ("met" if ratio >= 10 else "NOT met") + ")")
        out.append(line)
    return ["Time per proposal relative to mfgait's MF-ES:", "", *out, ""]


def section(data: dict) -> str:
    """The markdown body of the peer section from the JSON of ``compare``."""
    hw = data.get("hardware", {})
    ps = data.get("peer_settings", {})
    proto = data.get("protocol", {})
    fr = proto.get("fractions", [0.25, 0.5, 0.75, 1.0])
    L = ["## Side by side with emukit and BoTorch", "",
         "_This section is generated by `python -m benchmarks.peers.compare` (see `benchmarks/peers/`); "
         "edit `benchmarks/peers/NOTES.md` for the analysis, not the text between the markers._", "",
         "Commands that produced these numbers (`--resume` adds runs to the same JSON):", "", "```"]
    L += data.get("commands", [data.get("command", "")]) + ["```", ""]
    L += [f"Run {data.get('started', '?')} to {data.get('finished', '?')}; "
          f"{proto.get('jobs', 1)} task(s) in parallel, {proto.get('threads', 1)} BLAS/torch thread(s) each, "
          f"on a shared machine (load average at the start `{hw.get('loadavg', '?')}`, at the end "
          f"`{data.get('hardware_end', {}).get('loadavg', '?')}`): timings are noisy, compare them within a row.", "",
          f"Hardware: `nproc` = {hw.get('nproc', '?')}, Python {hw.get('python', '?')}; versions "
          + ", ".join(f"{k} {v}" for k, v in hw.get("versions", {}).items() if v) + ".", "",
          "```", hw.get("lscpu_head", ""), "```", ""]
    codes = data.get("mfgait_code_all") or ([data["mfgait_code"]] if data.get("mfgait_code") else [])
    if codes:
        def code(c: dict) -> str:
            dirty = ", ".join(f"`{u.split(maxsplit=1)[-1]}`" for u in c.get("uncommitted", []))
            return f"`{c.get('commit', '?')}`" + (f" + uncommitted {dirty}" if dirty else "")

        L += ["Code of the tree at each command, in order (mfgait's runs use the last command that ran them): "
              + "; ".join(code(c) for c in codes) + ".", ""]
    L += ["**Protocol** (mfgait's `mfgait bench`, `mfgait.bench.runner`): the built-in problem objects with their "
          "costs; seeds 0..N-1; the seeded initial design `initial_design(problem, seed, init_real="
          f"{proto.get('init_real', 2)}, init_sim={proto.get('init_sim', 2)})` (the real points are shared by all "
          "methods; every method that uses the sim source, i.e. `mfes`, `mfes-fit` and all peers, also gets the "
          "sim points; `es` and `es-fit` get only the real ones); its cost counts; queries while the cumulative "
          "cost is below the budget (the last one may overshoot); after every observation the recommendation "
          "from the data so far. "
          "Recommendation rule for every GP method: the minimizer of that model's real-source posterior mean; "
          "inference regret `f_real(x_rec) - optimum` and its median / quartiles / real evaluations by mfgait's "
          f"`summarize` at {', '.join(f'{f:g}' for f in fr)} of the budget. Cells: median [25 %, 75 %].", "",
          "**Timing columns**: `s / proposal` is one proposal with the model fit included (mfgait: "
          "`propose()`; `mfes` and `es` have fixed hyperparameters, so no fit; peers: hyperparameter fit + "
          "acquisition optimization); `s / ask incl. rec.` adds the posterior-mean minimization that gives the "
          "recommendation (mfgait's `Study.ask()` stores one with every proposal).", "",
          "**Methods and settings**:", "",
          "- `mfes`, `es`: mfgait (`mfgait.bo.propose`), 50 representer points, the problem's fixed "
          "hyperparameters (`problem.model`, fitted offline to 64 Sobol points of the sim source and the "
          "difference, see `mfgait.bench.problems`). The peers instead fit their hyperparameters to the data "
          "of the run at every proposal, as their tutorials do; this is a real difference between the tools, "
          "and mfgait's prior knowledge is an advantage on these problems.",
          "- `mfes-fit`, `es-fit`: the same methods with mfgait's default model `ModelSpec()`, knowing only "
          "the run's data like the peers: a MAP refit of ARD lengthscales, signal stds and noises at every "
          "proposal around a prior scaled by the data seen so far (`mfgait.bo.hyperfit`, log-normal prior of "
          "std 1; `benchmarks.peers.compare.agnostic_spec`). Their `s / proposal` includes the fit.",
          f"- `emukit-miso-es`: emukit 0.5.1 `MultiInformationSourceEntropySearch` / cost on "
          f"`GPyLinearMultiFidelityModel(LinearMultiFidelityKernel([RBF-ARD, RBF-ARD]))`, scale rho and both "
          f"noises fitted, {ps.get('emukit-miso-es', {}).get('n_optimization_restarts', '?')} ML restarts; "
          f"{ps.get('emukit-miso-es', {}).get('num_representer_points', '?')} representer points, "
          f"100 innovation samples; `MultiSourceAcquisitionOptimizer(GradientAcquisitionOptimizer(num_samples="
          f"{ps.get('emukit-miso-es', {}).get('num_anchor_samples', '?')}))` (emukit's default is 1000 anchors).",
          f"- `botorch-mf-mes`: BoTorch `qMultiFidelityMaxValueEntropy` on `SingleTaskMultiFidelityGP` "
          f"(binary fidelity, target s = 1 = real), `AffineFidelityCostModel` + `InverseCostWeightedUtility`, "
          f"candidate set {ps.get('botorch-mf-mes', {}).get('n_candidates', '?')} points, "
          f"`optimize_acqf_mixed(num_restarts={ps.get('botorch-mf-mes', {}).get('num_restarts', '?')}, "
          f"raw_samples={ps.get('botorch-mf-mes', {}).get('raw_samples', '?')})`.",
          f"- `botorch-mf-kg`: BoTorch `qMultiFidelityKnowledgeGradient`, same model and cost utility, "
          f"num_fantasies={ps.get('botorch-mf-kg', {}).get('num_fantasies', '?')}, "
          f"num_restarts={ps.get('botorch-mf-kg', {}).get('num_restarts', '?')}, "
          f"raw_samples={ps.get('botorch-mf-kg', {}).get('raw_samples', '?')}, "
          f"maxiter={ps.get('botorch-mf-kg', {}).get('maxiter', '?')} (BoTorch's tutorial uses 128 fantasies; "
          "fewer here, to fit the machine, which weakens KG).", ""]
    runs = data.get("runs", [])
    boards: dict[str, tuple[dict, list[float]]] = {}
    for prob in data.get("problems", []):
        pr = [r for r in runs if r["problem"] == prob]
        if not pr:
            continue
        budget = data["budgets"][prob]
        budgets = [f * budget for f in fr]
        summ = summarize_problem(pr, data.get("methods", []), budgets)
        L += [f"### {prob} (budget {budget:g}; seeds {len({r['seed'] for r in pr})})", "",
              problem_table(summ, budgets), ""]
        try:
            sr = sim_minimizer_regret(prob)
        except Exception:  # a user problem the loader cannot rebuild here: no line
            sr = None
        if sr is not None:
            L += [f"Regret of the sim source's own minimizer on this problem: {_fmt(sr)} (a method that trusts "
                  "the sim and stops there ends at about this value).", ""]
        crashed = [r for r in pr if r.get("error")]
        if crashed:
            L += ["Crashed runs (excluded from the statistics above):", ""]
            L += [f"- `{r['method']}` seed {r['seed']}: `{r['error'][:200]}`" for r in crashed] + [""]
        boards[prob] = (summ, budgets)
        for ours in ("mfes", "mfes-fit"):
            v = verdict(summ, budgets, ours)
            if v:
                L += [f"`{ours}` against the best peer (median inference regret, lower is better):", ""] + v + [""]
    board = scoreboard(boards)
    if board:
        L += ["### Scoreboard: mfgait's MF-ES against the best peer at each budget", "",
              "W / T / L: median inference regret lower than / equal to (0.1 %) / higher than that of the best "
              "peer at that budget (the best peer may differ between budgets); in brackets ours vs the best "
              "peer's. `mfes` uses the problem's offline hyperparameters, `mfes-fit` only the run's data.", "",
              board, ""]
    if data.get("speed"):
        rows = data["speed"]
        ss = data.get("speed_settings", {})
        kg = ss.get("botorch-mf-kg", {})
        L += ["### Speed: one proposal at n = 150 observations in 4-D (two sources, mfgait's speed data)", "",
              "Same history for every method (`mfgait bench --speed`'s data: uniform points, sources alternating, "
              "costs 1 / 3), timed in one process one method after the other; 50 representer points for both ES "
              f"methods; emukit with {ss.get('emukit-miso-es', {}).get('num_anchor_samples', '?')} anchors (its "
              f"default) and {ss.get('emukit-miso-es', {}).get('n_optimization_restarts', '?')} GPy restarts; "
              f"KG with {kg.get('num_fantasies', '?')} fantasies, {kg.get('num_restarts', '?')} restarts, "
              f"{kg.get('raw_samples', '?')} raw samples (as in the runs above). `mfes` has fixed hyperparameters, so "
              "its `fit` is the GP conditioning only; `mfes-fit` adds the MAP fit of its hyperparameters, and each "
              "peer's `fit` is its hyperparameter fit.", "",
              speed_table(rows), ""]
        L += speed_verdict(rows)
    if NOTES.exists():
        L += ["### Analysis", "", NOTES.read_text().strip(), ""]
    return "\n".join(L)


def replace_section(path: Path, body: str) -> None:
    """Write ``body`` between the peer markers of ``path``; append the marked section if it is absent."""
    path = Path(path)
    text = path.read_text() if path.exists() else ""
    block = f"{BEGIN}\n{body.rstrip()}\n{END}"
    if BEGIN in text and END in text:
        pattern = re.compile(re.escape(BEGIN) + r".*?" + re.escape(END), re.S)
        text = pattern.sub(lambda _m: block, text, count=1)
    else:
        text = (text.rstrip() + "\n\n" if text.strip() else "") + block + "\n"
    path.write_text(text)


def write_results(data: dict, path: Path) -> None:
    replace_section(path, section(data))
