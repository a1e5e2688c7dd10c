"""Issue 2 benchmark: strain energy and energy + gradient after jit, per element.

Usage: python benchmarks/bench_energy.py   (prints a table, writes results/energy.json)
"""

import json
import os
import platform
import time

import equinox as eqx
import jax
import numpy as np

import cosserat_jax as cj


def timeit(fn, *args, repeat=20):
    jax.block_until_ready(fn(*args))  # compile + warm up
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - t)
    return best


def main():
    rows = []
    energy = eqx.filter_jit(cj.strain_energy)
    vg = eqx.filter_jit(jax.value_and_grad(cj.strain_energy, argnums=1))
    for N in (32, 512, 8192):
        rod = cj.make_rod(cj.straight_rod(N))
        rng = np.random.default_rng(0)
        X = rod.reference.nodes + 1e-3 * rng.normal(size=rod.reference.nodes.shape)
        t_e = timeit(energy, rod, X)
        t_g = timeit(vg, rod, X)
        rows.append({"N": N, "energy_us_per_element": 1e6 * t_e / N,
                     "energy_grad_us_per_element": 1e6 * t_g / N,
                     "energy_s": t_e, "energy_grad_s": t_g})
    print(f"{'N':>6} {'energy [us/elem]':>18} {'energy+grad [us/elem]':>22}")
    for r in rows:
        print(f"{r['N']:>6} {r['energy_us_per_element']:>18.3f} {r['energy_grad_us_per_element']:>22.3f}")
    out = {"machine": platform.platform(), "cpus": os.cpu_count(), "jax": jax.__version__,
           "device": str(jax.devices()[0]), "rows": rows}
    os.makedirs(os.path.join(os.path.dirname(__file__), "results"), exist_ok=True)
    with open(os.path.join(os.path.dirname(__file__), "results", "energy.json"), "w") as fh:
        json.dump(out, fh, indent=2)


if __name__ == "__main__":
    main()
