"""Issue 27 item 4 benchmark: the element Hessians of `BlockNewton`'s tangent by the chain
rule through ``Fbar`` (`_element_hessians`: ``A^T W_FF A + Psi_dd`` in the directors
``d_1..d_5``) against `jax.hessian` of `element_energy` in the 18 nodal components (the
earlier kernel, kept here as the reference), in one run:

* ``kernel``: the (N, 18, 18) Hessians alone, per call, inside one compiled loop of
  `--loops` calls (so dispatch is not timed);
* ``solve``: the paper's cantilever at N = 32 from the straight rod (`_solve`, the compiled
  program `solve_equilibrium` calls, with its defaults), one program traced with each
  kernel, calls alternated, best and median of `--repeat`.

Usage: python benchmarks/bench_hessian.py [--sizes 32,256,2048] [--loops 100] [--repeat 30]
       (prints a table, writes results/hessian.json)
"""

import argparse
import json
import os
import platform
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import cosserat_jax as cj
import cosserat_jax._static.hessian as hessian
from cosserat_jax import paper
from cosserat_jax._model.energy import element_energy
from cosserat_jax._model.kinematics import element_directors
from cosserat_jax._model.material import material_axis
from cosserat_jax._static import solve as static_solve

HERE = os.path.dirname(os.path.abspath(__file__))


def reference_hessians(rod, X):
    """(N, 18, 18) by `jax.hessian` of the element energy of the node pair (the earlier kernel)."""
    el = rod.reference.elements

    def energy(pair, length, eref, material, psi_e):
        return element_energy(element_directors(pair.reshape(2, 3, 3), length[None])[0], eref, material, psi_e)

    pairs = jnp.concatenate([X[:-1], X[1:]], axis=1).reshape(-1, 18)
    return jax.vmap(jax.hessian(energy), in_axes=(0, 0, 0, material_axis(rod.material), 0))(
        pairs, el.length, el, rod.material, rod.psi)


KERNELS = {"chain rule (now)": hessian._element_hessians, "jax.hessian, 18 inputs (before)": reference_hessians}


def kernel_time(kernel, rod, X, loops, repeat=5):
    @jax.jit
    def many(X):
        def body(_, acc):  # the carry enters X, so the call is not hoisted out of the loop
            return acc + kernel(rod, X + acc[0, 0, 0] * 1e-300)
        return jax.lax.fori_loop(0, loops, body, jnp.zeros((rod.n_elements, 18, 18)))

    jax.block_until_ready(many(X))
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        jax.block_until_ready(many(X))
        best = min(best, (time.perf_counter() - t) / loops)
    return best


def solve_times(load, repeat):
    rod = paper.paper_rod(32)
    b = paper.cantilever_boundary(rod.reference, paper.load_unit(rod, load), 90.0)
    solver = static_solve.choose_solver(b, None, "auto")
    check = static_solve._resolve_check("auto", b.n_free)
    r, bb, X0, sc = static_solve._on_bucket(rod, b, rod.reference.nodes, None, True)
    b_all, free, X0, scales, solver, max_newton, settings, method = static_solve.solve_arguments(
        r, bb, solver, X0, sc, stepping=cj.LoadStepping(), check=check)
    args = (r, b_all, free, jnp.asarray(1.0), jnp.asarray(0.0), X0, scales, solver, max_newton, settings, method)
    traced = static_solve._solve.__wrapped__
    programs, states, its = {}, {}, {}
    now = hessian._element_hessians
    try:
        for name, kernel in KERNELS.items():
            hessian._element_hessians = kernel  # read when the program is traced
            programs[name] = eqx.filter_jit(lambda *a: traced(*a))
            out = programs[name](*args)
            states[name], its[name] = np.asarray(out.X), int(out.iterations)
    finally:
        hessian._element_hessians = now
    times = {name: [] for name in KERNELS}
    for _ in range(repeat):
        for name, program in programs.items():
            t = time.perf_counter()
            jax.block_until_ready(program(*args).X)
            times[name].append(time.perf_counter() - t)
    a, b = states.values()
    return {name: {"best_ms": 1e3 * min(ts), "median_ms": 1e3 * float(np.median(ts)), "iterations": its[name]}
            for name, ts in times.items()}, float(np.max(np.abs(a - b)))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="32,256,2048")
    ap.add_argument("--loops", type=int, default=100)
    ap.add_argument("--repeat", type=int, default=30)
    args = ap.parse_args()
    rows = []
    print(f"{'N':>6} {'kernel':>34} {'per call [us]':>14}")
    for n in (int(v) for v in args.sizes.split(",")):
        rod = paper.paper_rod(n)
        rng = np.random.default_rng(0)
        X = rod.reference.nodes + 0.01 * jnp.asarray(rng.normal(size=rod.reference.nodes.shape))
        H = {name: np.asarray(k(rod, X)) for name, k in KERNELS.items()}
        a, b = H.values()
        gap = float(np.max(np.abs(a - b)) / np.max(np.abs(b)))
        for name, kernel in KERNELS.items():
            t = kernel_time(kernel, rod, X, max(1, args.loops * 32 // n))
            rows.append({"kind": "kernel", "N": n, "kernel": name, "us": 1e6 * t, "relative_gap": gap})
            print(f"{n:>6} {name:>34} {1e6 * t:>14.1f}")
        print(f"{'':>6} {'max |difference| / max |H|':>34} {gap:>14.1e}")
    print(f"\n{'P/(mu* A)':>10} {'kernel':>34} {'best [ms]':>10} {'median [ms]':>12} {'its':>4}")
    for load in (0.001, 0.01):
        res, gap = solve_times(load, args.repeat)
        for name, r in res.items():
            rows.append({"kind": "solve", "load": load, "kernel": name, **r, "max_state_gap": gap})
            print(f"{load:>10g} {name:>34} {r['best_ms']:>10.2f} {r['median_ms']:>12.2f} {r['iterations']:>4d}")
        print(f"{'':>10} {'max |X difference|':>34} {gap:>10.1e}")
    os.makedirs(os.path.join(HERE, "results"), exist_ok=True)
    with open(os.path.join(HERE, "results", "hessian.json"), "w") as f:
        json.dump({"machine": platform.platform(), "cpus": os.cpu_count(), "rows": rows}, f, indent=2)


if __name__ == "__main__":
    main()
