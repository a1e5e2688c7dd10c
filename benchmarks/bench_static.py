"""Issue 3 benchmark: Fig. 8 load cases, our jitted Newton vs scipy.optimize.fsolve.

Both start from the elastica centreline at the full load (the paper's procedure) and solve
the same residual (the scaled gradient of the total potential on the free dofs); fsolve
uses its finite-difference Jacobian (MINPACK hybrd), as MATLAB's fsolve did for the paper.

Usage: python benchmarks/bench_static.py [N ...]   (default 8 32 64; writes results/static.json)
"""

import json
import os
import platform
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
from scipy.optimize import fsolve

import cosserat_jax as cj
from cosserat_jax import paper
from cosserat_jax._static import default_scales, residual, to_state, to_unknowns

LOADS = (0.001, 0.005, 0.01, 0.02, 0.05)


def run(N):
    rod = paper.paper_rod(N)
    EI = float(cj.bending_stiffness(rod))
    guesses, bounds = [], []
    for p in LOADS:
        P = paper.load_unit(rod, p)
        el = cj.elastica(P, EI, 1.0, 90.0, n_points=N + 1)
        guesses.append(cj.elastica_directors(el))
        bounds.append(paper.cantilever_boundary(rod.reference, P, 90.0))

    def ours(check, kind="auto"):
        out = []
        for X0, b in zip(guesses, bounds):
            s = cj.solve_equilibrium(rod, b, X0=X0, stepping=cj.DirectSolve(), check=cj.TangentCheck() if check else None,
                                     throw=False, tangent=kind)
            out.append(s)
        jax.block_until_ready(out[-1].X)
        return out

    t = time.perf_counter(); ours(True); compile_s = time.perf_counter() - t
    t = time.perf_counter(); sols = ours(True); t_ours = time.perf_counter() - t
    ours(False)
    t = time.perf_counter(); ours(False); t_ours_nocheck = time.perf_counter() - t
    per_kind = {}
    for kind in ("dense", "structured"):
        ours(False, kind)
        t = time.perf_counter(); ours(False, kind); per_kind[kind] = time.perf_counter() - t

    sc = default_scales(rod)
    res = jax.jit(residual)
    t_fs, agree, fs_ok = 0.0, [], []
    for X0, b, s in zip(guesses, bounds, sols):
        args = (rod, b, jnp.asarray(1.0), sc)
        u0 = np.asarray(to_unknowns(b, sc, X0, 1.0))
        f = lambda u: np.asarray(res(jnp.asarray(u), args))
        f(u0)
        t = time.perf_counter()
        u, info, ier, msg = fsolve(f, u0, xtol=1e-12, full_output=True)
        t_fs += time.perf_counter() - t
        fs_ok.append(bool(ier == 1 and np.max(np.abs(f(u))) < 1e-8))
        X = np.asarray(to_state(b, sc, jnp.asarray(u), 1.0))
        agree.append(float(np.max(np.abs(X[-1, 0] - np.asarray(s.X[-1, 0])))))
    return {
        "N": N, "ours_s": t_ours, "ours_no_eigen_s": t_ours_nocheck, "compile_s": compile_s,
        "dense_no_eigen_s": per_kind["dense"], "structured_no_eigen_s": per_kind["structured"],
        "ratio_dense_over_structured": per_kind["dense"] / per_kind["structured"],
        "fsolve_s": t_fs, "ratio_fsolve_over_ours": t_fs / t_ours_nocheck,
        "ours_converged": [bool(s.converged) for s in sols], "fsolve_converged": fs_ok,
        "tip_difference_m": agree,
    }


def main():
    Ns = [int(a) for a in sys.argv[1:]] or [8, 32, 64]
    rows = [run(N) for N in Ns]
    print(f"{'N':>4} {'ours [s]':>9} {'ours w/o eig':>12} {'dense':>7} {'struct.':>8} {'fsolve [s]':>11} "
          f"{'fsolve/ours':>11} {'compile':>8}  converged (ours / fsolve)")
    for r in rows:
        print(f"{r['N']:>4} {r['ours_s']:>9.3f} {r['ours_no_eigen_s']:>12.3f} {r['dense_no_eigen_s']:>7.3f} "
              f"{r['structured_no_eigen_s']:>8.3f} {r['fsolve_s']:>11.3f} "
              f"{r['ratio_fsolve_over_ours']:>11.1f} {r['compile_s']:>8.1f}  {r['ours_converged']} / {r['fsolve_converged']}")
    out = {"machine": platform.platform(), "cpus": os.cpu_count(), "jax": jax.__version__, "loads": LOADS, "rows": rows}
    os.makedirs(os.path.join(os.path.dirname(__file__), "results"), exist_ok=True)
    with open(os.path.join(os.path.dirname(__file__), "results", "static.json"), "w") as fh:
        json.dump(out, fh, indent=2)


if __name__ == "__main__":
    main()
