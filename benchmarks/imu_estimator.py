"""The attitude estimator against the true trunk orientation in default walking.

    python benchmarks/imu_estimator.py [--seeds 10] [--out benchmarks/out/imu_estimator.json]
    python benchmarks/imu_estimator.py --kp-sweep [--seeds 4]


Per world (sim, proxy) and IMU mode (estimator, true+noise), reference gains, the standard 13 s trial: the
error of the sensed fused pitch and roll against the true (gravity-relative) ones over the walking phase (RMS
and max, pooled over seeds), the trunk roll amplitude (half the 5-95 % range of the true fused roll), falls
and the median sagittal / lateral cost.

``--kp-sweep``: the attitude filter gain ``att_kp`` (2.2, NimbRo's, 1.0, 0.5, 0.25) against true+noise in the
sim world: falls of unpushed trials with the reference gains, and the median sagittal cost of a 10 N, 0.15 s
push from behind at t = 6 s with feedback off and with the reference gains.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from mfgait.sim.runner import DEFAULT_GAINS, SimRunner


def measure(world: str, imu: str, seeds: int) -> dict:
    r = SimRunner(world, world_overrides={"imu": imu})
    ep, er, amp, falls, cs, cl = [], [], [], 0, [], []
    for seed in range(seeds):
        res = r.run(DEFAULT_GAINS, seed, log_joints=False)
        t = res.truth
        ep.append(t["sensed_pitch"] - t["true_pitch"])
        er.append(t["sensed_roll"] - t["true_roll"])
        q = np.percentile(t["true_roll"], [5, 95])
        amp.append(0.5 * float(q[1] - q[0]))
        falls += int(res.summary["fell"])
        cs.append(res.summary["cost_sagittal"])
        cl.append(res.summary["cost_lateral"])
    ep_all, er_all = np.concatenate(ep), np.concatenate(er)
    return {"world": world, "imu": imu, "seeds": seeds, "falls": falls,
            "pitch_err_rms": float(np.sqrt(np.mean(ep_all ** 2))), "pitch_err_max": float(np.abs(ep_all).max()),
            "roll_err_rms": float(np.sqrt(np.mean(er_all ** 2))), "roll_err_max": float(np.abs(er_all).max()),
            "trunk_roll_amplitude": float(np.median(amp)),
            "cost_sagittal_median": float(np.median(cs)), "cost_lateral_median": float(np.median(cl))}


PUSH = {"force": 10.0, "time": 6.0, "duration": 0.15, "direction_deg": 0.0}


def kp_sweep(seeds: int) -> None:
    for imu, kp in (("true+noise", None), ("estimator", 2.2), ("estimator", 1.0), ("estimator", 0.5),
                    ("estimator", 0.25)):
        ov = {"imu": imu, **({"att_kp": kp} if kp else {})}
        r = SimRunner("sim", world_overrides=ov)
        falls = sum(r.run(DEFAULT_GAINS, s, log_joints=False).summary["fell"] for s in range(seeds))
        rp = SimRunner("sim", world_overrides={**ov, "push": PUSH})
        off = [rp.run({}, s, log_joints=False).summary["cost_sagittal"] for s in range(seeds)]
        on = [rp.run(DEFAULT_GAINS, s, log_joints=False).summary for s in range(seeds)]
        print(f"{imu} att_kp={kp}: unpushed falls {falls}/{seeds} | push: off {np.median(off):.3f} -> reference "
              f"gains {np.median([x['cost_sagittal'] for x in on]):.3f}, falls {sum(x['fell'] for x in on)}",
              flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--out", default="benchmarks/out/imu_estimator.json")
    ap.add_argument("--kp-sweep", action="store_true", help="sweep att_kp with and without a push")
    args = ap.parse_args()
    if args.kp_sweep:
        kp_sweep(args.seeds)
        return
    rows = [measure(w, m, args.seeds) for w in ("sim", "proxy") for m in ("estimator", "true+noise")]
    print("| world | imu | falls | pitch err rms / max | roll err rms / max | trunk roll amp | cost sag / lat |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['world']} | {r['imu']} | {r['falls']}/{r['seeds']} | {r['pitch_err_rms']:.4f} / "
              f"{r['pitch_err_max']:.4f} | {r['roll_err_rms']:.4f} / {r['roll_err_max']:.4f} | "
              f"{r['trunk_roll_amplitude']:.4f} | {r['cost_sagittal_median']:.3f} / {r['cost_lateral_median']:.3f} |")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(rows, indent=1))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
