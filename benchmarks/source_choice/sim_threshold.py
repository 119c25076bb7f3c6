"""Would a fidelity threshold have sent MF-ES to the real source? (an analysis of MF-ES's source rule)

For every MF-ES proposal of a study that chose the simulation, the posterior std of the sim latent at the
chosen point, sigma_sim(x_t), from the model the proposal used (its stored ``fitted_spec``, else the study's
model) on the history before it, against the threshold of Kandasamy et al.'s MF-GP-UCB ("Gaussian Process
Bandit Optimisation with Multi-fidelity Evaluations", NeurIPS 2016): query the cheap source only while its
posterior std at the chosen point exceeds gamma = sqrt(u_sim / u_real) * xi, xi the scale of the sim-real
gap (here the model's s_eps). Prints, per block of iterations, the medians and the share of sim queries below
the threshold (those the rule would have turned into real experiments).

    python benchmarks/source_choice/sim_threshold.py runs/gait4d-u3-fit-s0.db ...
"""

from __future__ import annotations

import sys

import numpy as np

from mfgait.bo import ModelSpec
from mfgait.report.data import load_study_data


def main(paths: list[str], block: int = 15) -> int:
    for path in paths:
        data = load_study_data(path)
        u = data.costs.get("sim", 1.0) / data.costs.get("real", 1.0)
        X, d, y = [], [], []
        rows = []
        for t in sorted(data.complete(), key=lambda t: t.number):
            x = np.array([t.params[n] for n in data.param_names], dtype=float)
            info = t.info or {}
            if t.source == "sim" and info.get("acq") and len(y) >= 3:
                spec = ModelSpec.from_dict(info["fitted_spec"]) if info.get("fitted_spec") else data.spec
                gp = spec.build_gp(data.bounds).fit(np.array(X), np.array(d), np.array(y))
                _, v = gp.predict(x[None], np.zeros(1))
                rows.append((t.number, float(np.sqrt(v[0])), float(np.sqrt(u) * spec.std_err)))
            X.append(x)
            d.append(1 if t.source == "real" else 0)
            y.append(float(t.cost))
        r = np.array(rows).reshape(-1, 3)
        print(f"{path}: u_sim / u_real = {u:g}, {len(r)} sim proposals")
        for q in range(0, len(r), block):
            s = r[q:q + block]
            print(f"  iterations {int(s[0, 0])}-{int(s[-1, 0])}: median sigma_sim(x_t) {np.median(s[:, 1]):.4f}, "
                  f"gamma {np.median(s[:, 2]):.4f}, below gamma {np.mean(s[:, 1] < s[:, 2]):.0%}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
