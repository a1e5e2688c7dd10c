"""Issue 27 benchmark: what a solve does per Newton iteration and per check, against N.

For the paper's cantilever (3-D, ``9 (N+1)`` unknowns in the padded ordering) under its end
force at the straight reference (the Newton iteration's first: a full residual; the tangent
of a stable state, positive definite, as at every converged point of branch I), N = 32 ...
65536 elements:

* ``newton_hessian``: one Newton iteration with the element-Hessian tangent (`BlockNewton`'s
  step: `masked_tangent_blocks` + block Thomas elimination);
* ``newton_probes``: the same with the tangent from 27 coloured probes (`tangent_blocks`);
* ``inertia``: the number of negative eigenvalues from the block LDL^T (`count_below`);
* ``lowest6``: the 6 lowest eigenpairs (`lowest_eigenpairs`: the eigen-check of every solve).

Times are the best of `--repeat` calls after compilation; memory is XLA's account of each
compiled program (arguments + outputs + temporaries) and the process's peak RSS.  The
fitted exponent is the slope of log(time) against log(N) over N >= 1024 (below, fixed
costs dominate).

Usage: python benchmarks/bench_scale.py [--quick] [--max N] [--repeat R]   (writes results/scale.json)
"""

import argparse
import json
import os
import platform
import resource
import time

import jax
import jax.numpy as jnp
import numpy as np

from cosserat_jax import paper
from cosserat_jax._misc.linalg import block_tridiagonal_factor
from cosserat_jax._solver.block_tridiagonal import default_probe_batch, tangent_blocks
from cosserat_jax._solver.spectrum import count_below, lowest_eigenpairs
from cosserat_jax._static import default_scales
from cosserat_jax._static.hessian import masked_tangent_blocks
from cosserat_jax._static.scaling import masked_residual, masked_unknowns

HERE = os.path.dirname(os.path.abspath(__file__))


def _solve(blocks, r):
    n = blocks.diag.shape[0]
    f = block_tridiagonal_factor(blocks.diag, blocks.upper, blocks.lower)
    return f.solve(r.reshape(n, 9, 1)).reshape(-1)


def _programs(n_nodes):
    @jax.jit
    def newton_hessian(u, args):
        return u - _solve(masked_tangent_blocks(u, args), masked_residual(u, args))

    @jax.jit
    def newton_probes(u, args):
        r, lin = jax.linearize(lambda v: masked_residual(v, args), u)
        blocks = tangent_blocks(lin, n_nodes, jnp.arange(u.shape[0]), np.zeros((n_nodes, 3, 3), bool),
                                default_probe_batch())
        return u - _solve(blocks, r)

    @jax.jit
    def inertia(u, args):
        return count_below(masked_tangent_blocks(u, args), args[4].reshape(-1, 9), 0.0)

    @jax.jit
    def lowest6(u, args):
        spec = lowest_eigenpairs(masked_tangent_blocks(u, args), args[4].reshape(-1, 9), 6)
        return spec.values, spec.iterations

    return {"newton_hessian": newton_hessian, "newton_probes": newton_probes, "inertia": inertia,
            "lowest6": lowest6}


def measure(N, repeat):
    rod = paper.paper_rod(N)
    b = paper.cantilever_boundary(rod.reference, paper.load_unit(rod, 0.001), 90.0)
    sc = default_scales(rod)
    free = jnp.asarray(~b.fixed.reshape(-1))
    b_all = b.all_free()
    lam = jnp.asarray(1.0)
    args = (rod, b_all, lam, sc, free)
    u = masked_unknowns(b_all, sc, rod.reference.nodes, lam)
    row = {"N": N, "unknowns": int(b.n_free)}
    for name, fn in _programs(b.n_nodes).items():
        t = time.perf_counter()
        compiled = fn.lower(u, args).compile()
        row[f"{name}_compile_s"] = time.perf_counter() - t
        mem = compiled.memory_analysis()
        row[f"{name}_xla_bytes"] = None if mem is None else int(
            mem.argument_size_in_bytes + mem.output_size_in_bytes + mem.temp_size_in_bytes)
        first = jax.block_until_ready(compiled(u, args))
        if name == "lowest6":
            row["lowest6_iterations"] = int(first[1])
            row["lowest6_values"] = [float(v) for v in first[0]]
        times = []
        for _ in range(repeat):
            t = time.perf_counter()
            jax.block_until_ready(compiled(u, args))
            times.append(time.perf_counter() - t)
        row[f"{name}_s"] = min(times)
    row["peak_rss_bytes"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    return row


def exponent(rows, key, n_min=1024):
    pts = [(r["N"], r[key]) for r in rows if r["N"] >= n_min]
    if len(pts) < 2:
        return None
    x, y = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
    return float(np.polyfit(x, y, 1)[0])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="N up to 4096")
    ap.add_argument("--max", type=int, default=None)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    top = args.max or (4096 if args.quick else 65536)
    sizes = [n for n in (32, 128, 512, 1024, 2048, 4096, 8192, 16384, 32768, 65536) if n <= top]
    keys = ("newton_hessian", "newton_probes", "inertia", "lowest6")
    print(f"{'N':>6} " + " ".join(f"{k + ' [ms]':>20}" for k in keys) + f" {'XLA lowest6 [MB]':>17} {'RSS [MB]':>9}")
    rows = []
    for N in sizes:
        r = measure(N, args.repeat)
        rows.append(r)
        print(f"{N:>6} " + " ".join(f"{r[k + '_s'] * 1e3:>20.2f}" for k in keys)
              + f" {(r['lowest6_xla_bytes'] or 0) / 1e6:>17.1f} {r['peak_rss_bytes'] / 1e6:>9.0f}", flush=True)
    fits = {k: exponent(rows, k + "_s") for k in keys}
    print("fitted exponents (N >= 1024): " + ", ".join(f"{k} {v:.3f}" for k, v in fits.items() if v is not None))
    os.makedirs(os.path.join(HERE, "results"), exist_ok=True)
    with open(os.path.join(HERE, "results", "scale.json"), "w") as f:
        json.dump({"machine": platform.platform(), "cpus": os.cpu_count(), "jax": jax.__version__,
                   "rows": rows, "exponents": fits}, f, indent=2)


if __name__ == "__main__":
    main()
