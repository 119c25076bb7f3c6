"""Where the time of one ``Study.ask()`` goes: the study of a fitted row of ``mfgait bench --speed``
(``--setup``, default ``learn``: 4-D, method mfes, ``falls = "constraint"``, log-cost GP, ``n_representers``
50 and ``mfgait learn``'s safety defaults, :func:`mfgait.bench.speed.setup_options`), then
``--repeats`` asks (each told), with the parts the proposal and the study record: the whole ask, the proposal
(``seconds_propose``), the stored recommendation (``seconds_recommend``) and the proposal's own timing
(``fit``: hyperparameters, cost GP and fall classifier; ``representers``; ``ep``; ``acquisition``).

    python benchmarks/profile_ask.py --n 1000 --repeats 5 [--setup falls] [--cprofile 30]

``--cprofile K`` also prints the K functions with the most cumulative time over the timed asks.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import tempfile
import time
from pathlib import Path

import numpy as np

from mfgait.bench.speed import SETUPS, fitted_study, setup_options


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=150)
    ap.add_argument("--d", type=int, default=4)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--setup", choices=SETUPS, default="learn")
    ap.add_argument("--cprofile", type=int, default=0, metavar="K")
    args = ap.parse_args(argv)
    d, n = args.d, args.n
    prof = cProfile.Profile() if args.cprofile else None
    rows = []
    with tempfile.TemporaryDirectory(prefix="mfgait-profile-") as tmp:
        st, tell = fitted_study(Path(tmp) / "s.db", d, n, "mfes", setup_options(args.setup, {"n_representers": 50}),
                                falls=args.setup != "plain")
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            if prof is not None:
                prof.enable()
            t = st.ask()
            if prof is not None:
                prof.disable()
            rows.append({"ask": time.perf_counter() - t0, "propose": t.info["seconds_propose"],
                         "recommend": t.info["seconds_recommend"], **t.info["timing"]})
            tell(t)
        st.close()
    under = " under cProfile" if prof else ""
    print(f"d={d} n={n} setup {args.setup}: seconds per ask (median, then every repeat){under}")
    for k in rows[0]:
        vals = [r[k] for r in rows]
        print(f"  {k:>13} {np.median(vals):7.3f}   {' '.join(f'{v:.3f}' for v in vals)}")
    if prof is not None:
        pstats.Stats(prof).sort_stats("cumulative").print_stats(args.cprofile)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
