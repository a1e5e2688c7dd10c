"""Compile cost of the static solve: tracing + lowering, and XLA's compilation, per rod size.

The suite and the figure script are compile-bound on 2 cores: every distinct rod size (and
solver type) compiles `solve_equilibrium`'s program (`_solve`) once; the boundary's
prescribed components are traced data of it.  This measures it
for the Fig. 8 cantilever (continuation, default settings: dense tangent with the eigen
check up to N = 8, structured above), with the size of the lowered program, and the run
time of a solve after compilation.  The persistent compilation cache is off here.  The
sizes are bucket sizes of `solve_equilibrium`'s padding (`pad_problem`), so `_solve` called
directly here is the program it runs.
Importing the package sets its XLA:CPU flag (`cosserat_jax._config`);
``COSSERAT_JAX_XLA_DEFAULTS=1`` measures XLA's defaults instead.

Usage: [COSSERAT_JAX_XLA_DEFAULTS=1] python benchmarks/bench_compile.py [--sizes 8,16,32] [--out results/compile.json]
"""

import argparse
import json
import os
import platform
import time

os.environ.pop("JAX_COMPILATION_CACHE_DIR", None)

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

from cosserat_jax import _static as st  # noqa: E402
import cosserat_jax as cj  # noqa: E402
from cosserat_jax import paper  # noqa: E402


def measure(n):
    rod = paper.paper_rod(n)
    b = paper.cantilever_boundary(rod.reference, paper.load_unit(rod, 0.001), 90.0)
    solver = st.choose_solver(b, None, "auto")
    # the eigen-check is on at every N (dense up to EIGEN_THRESHOLD free unknowns, O(N) above)
    b_all, free, X0, scales, solver, max_newton, settings, method = st.solve.solve_arguments(
        rod, b, solver, check=cj.TangentCheck())
    args = (rod, b_all, free, jnp.asarray(1.0), jnp.asarray(0.0), X0, scales, solver, max_newton, settings, method)
    t = time.perf_counter()
    lowered = st.solve._solve.lower(*args)
    trace = time.perf_counter() - t
    t = time.perf_counter()
    lowered.compile()
    comp = time.perf_counter() - t
    sol = st.solve._solve(*args)  # through the jit's own cache (may compile once more)
    sol.X.block_until_ready()
    t = time.perf_counter()
    st.solve._solve(*args).X.block_until_ready()
    run = time.perf_counter() - t
    return {"elements": n, "free_unknowns": int(b.n_free), "tangent": "structured" if b.n_free > st.STRUCTURED_THRESHOLD
            else "dense", "eigen_check": method, "trace_lower_s": trace, "xla_compile_s": comp,
            "hlo_chars": len(lowered.as_text()), "run_s": run, "converged": bool(sol.converged)}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="8,16,32")
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "results", "compile.json"))
    a = ap.parse_args()
    jax.config.update("jax_enable_x64", True)
    rows = [measure(int(n)) for n in a.sizes.split(",")]
    print(f"{'N':>4} {'free':>5} {'tangent':>10} {'trace+lower s':>14} {'XLA compile s':>14} {'HLO chars':>10} {'run ms':>8}")
    for r in rows:
        print(f"{r['elements']:>4} {r['free_unknowns']:>5} {r['tangent']:>10} {r['trace_lower_s']:>14.2f} "
              f"{r['xla_compile_s']:>14.2f} {r['hlo_chars']:>10} {1e3 * r['run_s']:>8.1f}")
    with open(a.out, "w") as fh:
        json.dump({"machine": platform.processor() or platform.machine(), "cpus": os.cpu_count(),
                   "jax": jax.__version__, "xla_flags": os.environ.get("XLA_FLAGS", ""), "rows": rows}, fh, indent=1)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
