"""Issue 9 benchmark: one Newton iteration, structured O(N) tangent vs dense jacfwd + LU.

One iteration is what `optimistix.Newton` does per step: linearise the residual and solve
with the exact tangent -- dense (materialise by forward mode, LU) or structured (27 coloured
JVPs, block Thomas elimination; `cosserat_jax.BlockTridiagonal`).  The cantilever of
Fig. 8 in 3-D (9(N+1) - 5 unknowns) at a perturbed state.  Times are the best of `repeat`
calls after compilation; compile time is reported apart; memory is XLA's own account of
the compiled step (arguments + outputs + temporaries) and the process's peak RSS.

Usage: python benchmarks/bench_newton.py [--quick] [--max-dense N]   (writes results/newton.json)
"""

import argparse
import json
import os
import platform
import resource
import time

import jax
import jax.numpy as jnp
import lineax as lx
import numpy as np

import cosserat_jax as cj
from cosserat_jax import paper
from cosserat_jax._static import default_scales, residual, to_unknowns


def _step(linear_solver):
    @jax.jit
    def step(u, args):
        fx, lin = jax.linearize(lambda v: residual(v, args), u)
        op = lx.FunctionLinearOperator(lin, jax.ShapeDtypeStruct(u.shape, u.dtype))
        return u - lx.linear_solve(op, fx, linear_solver, throw=False).value

    return step


def measure(N, kind, repeat):
    rod = paper.paper_rod(N)
    b = paper.cantilever_boundary(rod.reference, 1.0e5, 90.0)
    sc = default_scales(rod)
    args = (rod, b, jnp.asarray(1.0), sc)
    u = to_unknowns(b, sc, rod.reference.nodes, 1.0)
    u = u + 1e-4 * jnp.asarray(np.random.default_rng(0).normal(size=u.shape))
    solver = cj.BlockTridiagonal.for_boundary(b) if kind == "structured" else lx.AutoLinearSolver(well_posed=None)
    step = _step(solver)
    t = time.perf_counter()
    compiled = step.lower(u, args).compile()
    compile_s = time.perf_counter() - t
    mem = compiled.memory_analysis()
    mem_bytes = None if mem is None else int(
        mem.argument_size_in_bytes + mem.output_size_in_bytes + mem.temp_size_in_bytes)
    jax.block_until_ready(compiled(u, args))
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        out = jax.block_until_ready(compiled(u, args))
        times.append(time.perf_counter() - t)
    return {
        "N": N, "kind": kind, "unknowns": int(u.shape[0]), "iteration_s": min(times),
        "compile_s": compile_s, "xla_bytes": mem_bytes,
        "peak_rss_bytes": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024,
        "finite": bool(jnp.all(jnp.isfinite(out))),
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="N up to 2048")
    ap.add_argument("--max-dense", type=int, default=256)
    a = ap.parse_args()
    Ns = [8, 16, 32, 64, 128, 256, 512, 1024, 2048] + ([] if a.quick else [4096, 8192, 16384])
    rows = []
    print(f"{'N':>6} {'unknowns':>9} {'kind':>11} {'iteration [ms]':>15} {'compile [s]':>12} {'XLA [MiB]':>10}")
    for N in Ns:
        for kind in ("dense", "structured"):
            if kind == "dense" and N > a.max_dense:
                continue
            r = measure(N, kind, repeat=20 if N <= 1024 else 5)
            rows.append(r)
            mib = float("nan") if r["xla_bytes"] is None else r["xla_bytes"] / 2**20
            print(f"{N:>6} {r['unknowns']:>9} {kind:>11} {1e3 * r['iteration_s']:>15.3f} "
                  f"{r['compile_s']:>12.2f} {mib:>10.1f}", flush=True)
    big = [r for r in rows if r["kind"] == "structured" and r["N"] >= 512]
    slope = None
    if len(big) >= 2:
        slope = float(np.polyfit(np.log([r["N"] for r in big]), np.log([r["iteration_s"] for r in big]), 1)[0])
        print(f"structured: fitted exponent of iteration time vs N over N >= 512: {slope:.3f}")
    out = {"machine": platform.platform(), "cpus": os.cpu_count(), "jax": jax.__version__,
           "rows": rows, "structured_exponent_N_ge_512": slope,
           "peak_rss_bytes": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024}
    os.makedirs(os.path.join(os.path.dirname(__file__), "results"), exist_ok=True)
    with open(os.path.join(os.path.dirname(__file__), "results", "newton.json"), "w") as fh:
        json.dump(out, fh, indent=2)


if __name__ == "__main__":
    main()
