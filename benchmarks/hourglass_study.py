"""Issue 4, item 5: how the hour-glass constant ``k`` of (121) sets the branch-I limit load,
and how much it changes the physical responses.

For every ``k`` and N the cantilever of Section 10 (vertical tip force, ``L0/H = 10``) is
continued from zero load towards ``P/(mu* A) = 0.05`` by pseudo-arclength continuation
(`continue_load`; the first eigenvalue sign change located to 1e-6); the table gives the
limit load (``-`` where 0.05 is reached).  ``k = 0`` has two exact zero eigenvalues at every
load (the hour-glass modes), so its limit is 0.

The responses (relative change against the paper's ``k = 0.001``):
Fig. 3 uniaxial tension ``lambda_3`` (N = 10, ``P = 0.3 E* A``), Fig. 4 ring element
``Mbar`` and Fig. 5 torsion element ``Tbar`` (N = 8, ``L0/H = 10``), the small-load
cantilever tip (N = 16, ``P/(mu* A) = 1e-6``, the Timoshenko limit) and the thin-rod tip
(``L0/H = 100``, N = 32, ``P L^2/(E* I*) = 2``, the elastica limit).

Usage: python benchmarks/hourglass_study.py [--quick]   (writes results/hourglass.json and
results/hourglass.png; ``--quick``: N in {4, 8, 16}, k in {1e-3, 1e-1})
"""

import argparse
import json
import pathlib
import time

import numpy as np

import cosserat_jax as cj
from cosserat_jax import paper

OUT = pathlib.Path(__file__).parent / "results"


def limit_load(n, k, top=0.05):
    """First loss of stability on branch I below `top` (None: none), by pseudo-arclength
    continuation -- natural stepping can jump over a fold onto another stable state."""
    if k == 0.0:
        return 0.0
    rod = paper.paper_rod(n, k=k)
    unit = paper.load_unit(rod)
    b = paper.cantilever_boundary(rod.reference, unit, 90.0)
    lp = cj.continue_load(rod, b, lam_stop=top, lam_scale=top, stop_at_first_fold=True)
    if lp.path.special:
        return lp.path.special[0].lam
    if not lp.path.completed:
        raise RuntimeError(f"N = {n}, k = {k}: continuation stopped: {lp.path.reason}")
    return None


def responses(k):
    _, _, uni = paper.uniaxial(10, 0.3, k=k)
    ring = paper.ring_element(8, 10.0, k=k)
    tor = paper.torsion_element(8, 10.0, k=k)
    small = paper.cantilever(16, 1e-6, 90.0, k=k, load_steps=1)
    rod = paper.paper_rod(32, 100.0, k=k)
    EI = float(cj.bending_stiffness(rod))
    load = 2.0 * EI / paper.load_unit(rod)  # q = 2
    thin = paper.cantilever(32, load, 90.0, slenderness=100.0, k=k, load_steps=10)
    ok = all(bool(v) for v in (uni.converged, ring.converged, tor.converged,
                               small.solution.converged, thin.solution.converged))
    return {"uniaxial_lambda3": float(uni.X[-1, 0, 2]), "ring_Mbar": ring.normalized,
            "torsion_Tbar": tor.normalized, "small_load_tip": float(small.tip[0]),
            "thin_rod_tip_x": float(thin.tip[0]), "thin_rod_tip_z": float(thin.tip[2]),
            "converged": ok}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    ks = (1e-3, 1e-1) if args.quick else (0.0, 1e-4, 1e-3, 1e-2, 1e-1, 1.0)
    ns = (4, 8, 16) if args.quick else (4, 8, 16, 32, 64)
    OUT.mkdir(exist_ok=True)
    t0 = time.perf_counter()
    table = {}
    for n in ns:
        for k in ks:
            t = time.perf_counter()
            table[(n, k)] = limit_load(n, k)
            print(f"N = {n:3d}  k = {k:7.0e}  limit = {table[(n, k)]}  ({time.perf_counter() - t:.1f} s)",
                  flush=True)
    resp = {k: responses(k) for k in ks if k > 0}
    ref = resp.get(1e-3)
    print("\nbranch-I limit load P/(mu* A) ('-': none up to 0.05)")
    print("   N " + "".join(f"{k:>11.0e}" for k in ks))
    for n in ns:
        print(f"{n:4d} " + "".join(f"{'-':>11}" if table[(n, k)] is None else f"{table[(n, k)]:11.6f}"
                                   for k in ks))
    print("\nresponses, relative change against k = 1e-3")
    names = [m for m in ref if m != "converged"]
    print(f"{'k':>8} " + "".join(f"{m:>17}" for m in names))
    for k, r in resp.items():
        print(f"{k:8.0e} " + "".join(f"{(r[m] - ref[m]) / abs(ref[m]):17.2e}" for m in names)
              + ("" if r["converged"] else "  (not all converged)"))
    out = {"limit_load": [{"elements": n, "k": k, "limit_load": table[(n, k)]} for n in ns for k in ks],
           "responses": [{"k": k, **r} for k, r in resp.items()],
           "seconds": time.perf_counter() - t0}
    (OUT / "hourglass.json").write_text(json.dumps(out, indent=1))
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(5, 3.6))
    for k in ks:
        if k == 0:
            continue
        lim = [0.05 if table[(n, k)] is None else table[(n, k)] for n in ns]
        ax.plot(ns, lim, "o-", label=f"k = {k:g}")
    ax.axhline(0.05, color="0.6", lw=0.8, ls=":")
    ax.set_xscale("log", base=2)
    ax.set_yscale("log")
    ax.set_xlabel("N")
    ax.set_ylabel(r"branch-I limit load $P/\mu^*A$ (0.05: none)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(OUT / "hourglass.png", dpi=120)
    print(f"\nwrote {OUT / 'hourglass.json'} and hourglass.png ({out['seconds']:.0f} s)")


if __name__ == "__main__":
    main()
