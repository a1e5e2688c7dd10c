"""Dynamics benchmark (issue 5): cost per step, batched rods, stable step, energy drift.

    python benchmarks/bench_dynamics.py [--quick]

Prints tables and writes ``benchmarks/results/dynamics.json``.  Problem: the paper's
cantilever (L0 = 1 m, H = W = 0.1 m, mu* = 10 GPa, nu* = 0.25, 7800 kg/m^3), released from
the static deflection under P/(mu* A) = 0.001.  Compile times are reported apart from run
times.  PyElastica is not installable on this machine (no package index entry), so the
side-by-side with it is not run.
"""

import json
import os
import sys
import time

import diffrax
import jax
import jax.numpy as jnp
import numpy as np

import cosserat_jax as cj
from cosserat_jax import paper
from cosserat_jax.paper import cantilever_boundary, paper_rod

QUICK = "--quick" in sys.argv
OUT = os.path.join(os.path.dirname(__file__), "results", "dynamics.json")


def setup(n):
    rod = paper_rod(n, 10.0)
    P = paper.load_unit(rod, 0.001)
    b = cantilever_boundary(rod.reference, P, 90.0)
    X0 = cj.solve_equilibrium(rod, b, load=1.0).X
    vib = cj.natural_frequencies(rod, b, rod.reference.nodes, 0.0)
    w = np.sqrt(np.maximum(np.asarray(vib.omega2), 0.0))
    return rod, b, X0, float(vib.frequencies_hz[0]), float(w.max())


def timed(fn):
    t = time.perf_counter()
    out = fn()
    jax.block_until_ready(out.ts)
    return out, time.perf_counter() - t


def steps_per_second(n, steps):
    rod, b, X0, f1, wmax = setup(n)
    dt = 1.0 / wmax  # inside the symplectic Euler limit 2 / omega_max
    row = {"N": n, "f1_hz": f1, "omega_max": wmax}
    for name, solver, kw in (
        ("semi-implicit Euler", diffrax.SemiImplicitEuler(), {"dt0": dt}),
        ("Tsit5 (rtol 1e-6)", diffrax.Tsit5(), {"rtol": 1e-6, "atol": 1e-9}),
    ):
        run = lambda: cj.simulate(rod, b, t1=steps * dt, X0=X0, load=0.0, solver=solver, n_save=11, **kw)
        _, t_first = timed(run)
        tr, t_run = timed(run)
        row[name] = {"steps": int(tr.steps), "steps_per_s": int(tr.steps) / t_run,
                     "compile_s": t_first - t_run}
    return row


def batched(n, batch, steps):
    rod, b, X0, f1, wmax = setup(n)
    dt = 1.0 / wmax
    amp = jnp.linspace(0.5, 1.5, batch)
    X_ref = rod.reference.nodes

    def one(a):
        return cj.simulate(rod, b, t1=steps * dt, X0=X_ref + a * (X0 - X_ref), load=0.0,
                           solver=diffrax.SemiImplicitEuler(), dt0=dt, n_save=11, throw=False)

    f = jax.jit(jax.vmap(one))
    t = time.perf_counter()
    jax.block_until_ready(f(amp).ts)
    t_first = time.perf_counter() - t
    t = time.perf_counter()
    tr = f(amp)
    jax.block_until_ready(tr.ts)
    t_run = time.perf_counter() - t
    total = int(np.sum(np.asarray(tr.steps)))
    return {"N": n, "batch": batch, "rod_steps_per_s": total / t_run, "compile_s": t_first - t_run,
            "all_completed": bool(np.all(np.asarray(tr.completed)))}


def largest_stable_step(n, steps=400):
    """Bisect the largest constant Tsit5 step that keeps the released cantilever bounded."""
    rod, b, X0, f1, wmax = setup(n)
    E = float(rod.material.young)
    c = np.sqrt(E / float(rod.density))
    L = float(rod.reference.elements.length[0])

    def stable(dt):
        tr = cj.simulate(rod, b, t1=steps * dt, X0=X0, load=0.0, solver=diffrax.Tsit5(), dt0=dt,
                         stepsize_controller=diffrax.ConstantStepSize(), n_save=11, throw=False)
        if not bool(tr.completed):
            return False
        tot = np.asarray(tr.total)
        return bool(np.all(np.abs(tot - tot[0]) < 0.01 * abs(tot[0])))

    lo, hi = 0.1 / wmax, 10.0 / wmax
    for _ in range(12):
        mid = np.sqrt(lo * hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return {"N": n, "dt_max_s": lo, "axial_wave_limit_s": L / c, "ratio_to_axial": lo / (L / c),
            "omega_max_times_dt": lo * wmax}


def energy_drift(n, periods=2.0):
    rod, b, X0, f1, wmax = setup(n)
    T = 1.0 / f1
    rows = []
    for frac in (1.0, 0.5, 0.25):
        dt = frac / wmax
        tr = cj.simulate(rod, b, t1=periods * T, X0=X0, load=0.0, solver=diffrax.SemiImplicitEuler(),
                         dt0=dt, n_save=201)
        tot = np.asarray(tr.total)
        rows.append({"solver": "semi-implicit Euler", "dt_s": dt, "steps": int(tr.steps),
                     "drift": float(np.max(np.abs(tot - tot[0])) / tot[0])})
    for rtol in (1e-6, 1e-8, 1e-10):
        tr = cj.simulate(rod, b, t1=periods * T, X0=X0, load=0.0, rtol=rtol, atol=rtol * 1e-3, n_save=201)
        tot = np.asarray(tr.total)
        rows.append({"solver": f"Tsit5 rtol {rtol:g}", "dt_s": periods * T / int(tr.steps),
                     "steps": int(tr.steps), "drift": float(np.max(np.abs(tot - tot[0])) / tot[0])})
    return rows


def main():
    results = {"machine": "2-core CPU, no GPU", "jax": jax.__version__}
    ns = (32, 128) if QUICK else (32, 128, 512)
    results["steps_per_second"] = [steps_per_second(n, 500 if QUICK else 2000) for n in ns]
    print("\nsteps per second (single rod, after jit)")
    print(f"{'N':>5} {'SIE steps/s':>12} {'Tsit5 steps/s':>14} {'compile SIE [s]':>16}")
    for r in results["steps_per_second"]:
        print(f"{r['N']:>5} {r['semi-implicit Euler']['steps_per_s']:>12.0f} "
              f"{r['Tsit5 (rtol 1e-6)']['steps_per_s']:>14.0f} {r['semi-implicit Euler']['compile_s']:>16.1f}")
    results["batched"] = batched(32, 64, 200 if QUICK else 1000)
    b = results["batched"]
    print(f"\nvmapped batch of {b['batch']} rods, N = {b['N']}: {b['rod_steps_per_s']:.0f} rod-steps/s "
          f"(compile {b['compile_s']:.1f} s)")
    results["stable_step"] = [largest_stable_step(n) for n in ((8,) if QUICK else (8, 32))]
    print("\nlargest stable constant step of Tsit5 vs the axial wave limit L/sqrt(E*/rho)")
    for r in results["stable_step"]:
        print(f"N = {r['N']:>3}: dt_max = {r['dt_max_s']:.3e} s, L/c = {r['axial_wave_limit_s']:.3e} s, "
              f"ratio {r['ratio_to_axial']:.3f}, omega_max dt = {r['omega_max_times_dt']:.2f}")
    results["energy_drift"] = energy_drift(8)
    print("\nenergy drift max|E-E0|/E0 over 2 periods, N = 8")
    for r in results["energy_drift"]:
        print(f"{r['solver']:>22}: dt = {r['dt_s']:.3e} s, steps {r['steps']:>7}, drift {r['drift']:.3e}")
    os.makedirs(os.path.dirname(OUT), exist_ok=True)
    with open(OUT, "w") as fh:
        json.dump(results, fh, indent=2)
    print(f"\nwrote {OUT}")


if __name__ == "__main__":
    main()
