"""Issue 28 use (b): a twisted rod under end tension buckling into a loop that rests on
itself (`paper.plectoneme`): the end torque against the end twist through the instability,
down the unstable branch while the rod writhes, and up the stable stretch once the loop
has closed on itself.

Printed and written (results/plectoneme.json): the bifurcation's twist and torque (against
``2 sqrt(E I T)``, the infinite rod's critical torque, which the clamped finite rod exceeds),
where the loop closes (the fold: twist, torque, end shortening), the torque's slope beyond it
against ``G J / L`` (a locked loop stores further twist as twist), the smallest gap along the
path (it must stay positive), the most pairs inside ``d_hat`` against the corrector's
``coupled_pairs``, and the wall time (compilation included; the continuation is one call).

Usage: python benchmarks/bench_plectoneme.py [--elements 32] [--tension 36] [--points 600]
"""

import argparse
import json
import pathlib
import time

import numpy as np

from cosserat_jax import paper
from cosserat_jax.paper import section_stiffnesses

HERE = pathlib.Path(__file__).parent


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--elements", type=int, default=32)
    ap.add_argument("--tension", type=float, default=36.0, help="T L^2 / (E I)")
    ap.add_argument("--points", type=int, default=600)
    ap.add_argument("--coupled-pairs", type=int, default=16)
    args = ap.parse_args()
    t = time.perf_counter()
    out = paper.plectoneme(args.elements, args.tension, max_points=args.points, coupled_pairs=args.coupled_pairs)
    wall = time.perf_counter() - t
    tr, br, M = out["problem"], out["branch"], out["torque"]
    EI, GJ = section_stiffnesses(tr.rod)
    L = float(np.sum(np.asarray(tr.rod.reference.elements.length)))  # the rod's length (paper.plectoneme: 1 m)
    unit = EI / L  # torques in E I / L
    phi = np.asarray(br.lam)
    gap = np.asarray(br.contact.min_gap)
    active = np.asarray(br.contact.active_contacts)
    stable = np.asarray(br.stable)
    # the fold where the loop closes: the twist's smallest value on the branch
    i_fold = int(np.argmin(phi))
    locked = slice(i_fold + (len(phi) - i_fold) // 2, None)  # the second half of the stable stretch
    slope = float(np.polyfit(phi[locked], M[locked], 1)[0]) if len(phi) - i_fold > 10 else float("nan")
    row = {
        "elements": args.elements, "tension_EI_per_L2": args.tension, "points": int(len(phi)),
        "reason": br.path.reason or "completed", "wall_s": wall,
        "bifurcation_twist_rad": float(out["bifurcation"].lam), "bifurcation_torque_EI_per_L": float(M[0] / unit),
        "infinite_rod_critical_torque_EI_per_L": 2.0 * np.sqrt(args.tension),
        "fold_twist_rad": float(phi[i_fold]), "fold_torque_EI_per_L": float(M[i_fold] / unit),
        "end_shortening_at_fold_L": float(1.0 - br.X[i_fold, -1, 0, 2] / L),
        "unstable_before_fold": bool(not np.any(stable[1:i_fold])), "stable_after_fold": bool(np.all(stable[i_fold + 2:])),
        "slope_after_fold_GJ_per_L": slope / (GJ / L), "last_twist_rad": float(phi[-1]),
        "last_torque_EI_per_L": float(M[-1] / unit), "min_gap_m": float(np.min(gap)),
        "max_active_pairs": int(np.max(active)), "coupled_pairs": args.coupled_pairs,
        "path": {"twist_rad": phi.tolist(), "torque_EI_per_L": (M / unit).tolist(), "min_gap_m": gap.tolist(),
                 "active": active.tolist(), "stable": stable.tolist()},
    }
    for key, value in row.items():
        if key != "path":
            print(f"{key:40s} {value}")
    print("\n  twist [rad]  torque [EI/L]  min gap [m]  active  stable")
    for i in np.unique(np.linspace(0, len(phi) - 1, 25).astype(int)):
        print(f"  {phi[i]:10.4f}  {M[i] / unit:12.4f}  {gap[i]:11.3e}  {active[i]:6d}  {bool(stable[i])}")
    res = HERE / "results"
    res.mkdir(exist_ok=True)
    (res / "plectoneme.json").write_text(json.dumps(row, indent=1))


if __name__ == "__main__":
    main()
