"""How spread out a study's real trials are, in box widths (each parameter scaled by its range).

    python benchmarks/real_spread/spread.py STUDY.db [STUDY.db ...] [--radius 0.05]

Per study: the number of real trials, the median distance from a real trial to its nearest other real trial,
the largest number of real trials within ``radius`` box widths of one real trial (counting itself), that
trial's gains, and how the proposals explained the real trials (``info["real_why"]`` when stored). The
studies are only read.
"""

from __future__ import annotations

import argparse
from collections import Counter
from pathlib import Path

import numpy as np

from mfgait.study import Study


def spread(X: np.ndarray, radius: float) -> tuple[float, int, int]:
    """(median nearest-neighbour distance, largest count within ``radius`` of one point, that point's index)
    of the rows of ``X`` (already in box widths); (nan, len(X), 0) for fewer than two rows."""
    if X.shape[0] < 2:
        return float("nan"), int(X.shape[0]), 0
    D = np.sqrt(((X[:, None, :] - X[None, :, :]) ** 2).sum(-1))
    near = D.copy()
    np.fill_diagonal(near, np.inf)
    counts = (D <= radius).sum(1)
    i = int(np.argmax(counts))
    return float(np.median(near.min(1))), int(counts[i]), i


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("studies", nargs="+")
    ap.add_argument("--radius", type=float, default=0.05, help="in box widths (default 0.05)")
    args = ap.parse_args(argv)
    print(f"| study | real trials | median nearest real (box widths) | most within {args.radius:g} of one | at |")
    print("|---|---|---|---|---|")
    whys: dict[str, Counter] = {}
    for path in args.studies:
        with Study.load(path) as st:
            lo, hi = st.bounds[:, 0], st.bounds[:, 1]
            real = [t for t in st.complete_trials() if t.source == "real"]
            X = np.array([[t.params[n] for n in st.param_names] for t in real]).reshape(-1, len(lo))
            whys[Path(path).stem] = Counter(str(t.info.get("real_why", "-")).split(":")[0] for t in real)
        med, most, i = spread((X - lo) / (hi - lo), args.radius)
        at = "(" + ", ".join(f"{v:.3f}" for v in X[i]) + ")" if X.shape[0] else "-"
        print(f"| {Path(path).stem} | {X.shape[0]} | {med:.3f} | {most} | {at} |")
    for stem, c in whys.items():
        if set(c) != {"-"}:
            print(f"{stem}: why real here: " + "; ".join(f"{k} x{v}" for k, v in c.most_common()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
