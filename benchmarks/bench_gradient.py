"""Issues 6 and 9 benchmark: cost of one gradient of the tip position against one forward solve.

The cantilever (vertical tip force P/(mu* A) = 0.001, adaptive load stepping from zero, 10
nominal steps, no eigen-check) at N = 32 and 256 (structured tangent).  "gradient" is
``jax.grad`` of the tip deflection with respect to the load and the constants ``k_i`` of
every element (a (N, 6) array: a 6N + 1 parameter gradient), which runs the forward solve
plus one transposed linear solve of the implicit adjoint.  Best of `repeat` after
compilation; compile times apart.

Usage: python benchmarks/bench_gradient.py [N ...]   (default 32 256; writes results/gradient.json)
"""

import json
import os
import platform
import sys
import time

import equinox as eqx
import jax
import jax.numpy as jnp

import cosserat_jax as cj
from cosserat_jax import paper


def best(fn, repeat):
    t = time.perf_counter()
    jax.block_until_ready(fn())
    first = time.perf_counter() - t
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        jax.block_until_ready(fn())
        times.append(time.perf_counter() - t)
    return min(times), first - min(times)


def run(N, repeat=5):
    rod = paper.paper_rod(N)
    unit = paper.load_unit(rod)
    b = paper.cantilever_boundary(rod.reference, unit, 90.0)

    @eqx.filter_jit
    def tip(load, k):
        r = eqx.tree_at(lambda r: r.psi.k, rod, k)
        s = cj.solve_equilibrium(r, b, load=load, stepping=cj.LoadStepping(steps=10), check=None, throw=False)
        return s.X[-1, 0, 0], s.iterations

    grad = eqx.filter_jit(jax.grad(lambda p, k: tip(p, k)[0], argnums=(0, 1)))
    load, k = jnp.asarray(0.001), rod.psi.k
    t_fwd, c_fwd = best(lambda: tip(load, k)[0], repeat)
    t_grad, c_grad = best(lambda: grad(load, k), repeat)
    return {"N": N, "unknowns": b.n_free, "newton_iterations": int(tip(load, k)[1]),
            "forward_s": t_fwd, "gradient_s": t_grad, "ratio": t_grad / t_fwd,
            "forward_compile_s": c_fwd, "gradient_compile_s": c_grad, "parameters": 1 + int(k.size)}


def main():
    Ns = [int(a) for a in sys.argv[1:]] or [32, 256]
    rows = []
    print(f"{'N':>5} {'unknowns':>9} {'params':>7} {'iters':>6} {'forward [s]':>12} {'gradient [s]':>13} "
          f"{'ratio':>6} {'compile f/g [s]':>16}")
    for N in Ns:
        r = run(N)
        rows.append(r)
        print(f"{N:>5} {r['unknowns']:>9} {r['parameters']:>7} {r['newton_iterations']:>6} {r['forward_s']:>12.4f} "
              f"{r['gradient_s']:>13.4f} {r['ratio']:>6.2f} {r['forward_compile_s']:>7.1f} /{r['gradient_compile_s']:>6.1f}",
              flush=True)
    out = {"machine": platform.platform(), "cpus": os.cpu_count(), "jax": jax.__version__, "rows": rows}
    os.makedirs(os.path.join(os.path.dirname(__file__), "results"), exist_ok=True)
    with open(os.path.join(os.path.dirname(__file__), "results", "gradient.json"), "w") as fh:
        json.dump(out, fh, indent=2)


if __name__ == "__main__":
    main()
