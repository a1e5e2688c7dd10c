"""Issue 27 benchmark: the paper's cantilever (N = 32, end force at 90 degrees) from the
straight rod, one load after compilation, against PyElastica's damped relaxation to the
same state, side by side in one run.

cosserat-jax: `solve_equilibrium(rod, boundary, load=1.0)` with its defaults (error-
controlled load stepping, Newton with the element-Hessian tangent, the O(N) eigen-check),
best of `--repeat` calls after the first (compiling) one.  The answer is the exact
discrete equilibrium (residual ~1e-13).

PyElastica (1.0, installed by this script into its own environment under
``~/.cache/cosserat-jax/peers/pyelastica``, or ``--python`` to use another interpreter;
never a dependency of cosserat-jax): a `CosseratRod` of 32 elements with the paper's rod
(L = 1 m, square section H = 0.1 m: the circular section of equal area with its bending
and torsion stiffness scaled to the square's), clamped at one end, the end force applied
at once, `AnalyticalLinearDamper` with the uniform constant twice the first bending
frequency (critical for the first mode; the deprecated single ``damping_constant`` damps
rotations by the mass-to-inertia ratio more and relaxes ~30x slower), `PositionVerlet` at dt = 0.3 dx / c, run until the tip moves less than
1e-8 m over 1000 steps.  Its time is the wall time of the stepping loop (set-up and the first 10 steps, which
compile its numba kernels, excluded).

The two models differ (a Cosserat point per element with the paper's constitutive law
against PyElastica's discrete Cosserat rod with its shear factor 4/3), so their tips
differ by a few per cent; the ratio compares the time each takes to its own equilibrium.

Usage: python benchmarks/bench_pyelastica.py [--loads 0.001,0.01] [--repeat 5] [--python PY]
       (writes results/pyelastica.json)
"""

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
RESULTS = os.path.join(HERE, "results")
PEER_ENV = os.path.join(os.path.expanduser("~"), ".cache", "cosserat-jax", "peers", "pyelastica")

PEER_SCRIPT = r'''
import json, sys, time
import numpy as np
import elastica as ea

n, L, H, E, G, rho, loads = json.loads(sys.argv[1])
A = H * H
r = H / np.sqrt(np.pi)  # the circle of the square's area
out = []
for load in loads:
    P = load * G * A  # P / (mu* A), mu* = G
    class Sim(ea.BaseSystemCollection, ea.Constraints, ea.Forcing, ea.Damping):
        pass
    sim = Sim()
    rod = ea.CosseratRod.straight_rod(n, np.zeros(3), np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]),
                                      L, r, rho, youngs_modulus=E, shear_modulus=G)
    # the square section's I = H^4 / 12 and St-Venant J = 0.1406 H^4 instead of the circle's
    I_circ, J_circ = np.pi * r**4 / 4, np.pi * r**4 / 2
    rod.bend_matrix[0, 0, :] *= (H**4 / 12) / I_circ
    rod.bend_matrix[1, 1, :] *= (H**4 / 12) / I_circ
    rod.bend_matrix[2, 2, :] *= (0.1406 * H**4) / J_circ
    sim.append(rod)
    sim.constrain(rod).using(ea.OneEndFixedBC, constrained_position_idx=(0,), constrained_director_idx=(0,))
    sim.add_forcing_to(rod).using(ea.EndpointForces, np.zeros(3), np.array([P, 0.0, 0.0]), ramp_up_time=1e-12)
    c = np.sqrt(E / rho)
    dx = L / n
    dt = 0.3 * dx / c
    omega1 = 1.8751**2 / L**2 * np.sqrt(E * H**4 / 12 / (rho * A))
    sim.dampen(rod).using(ea.AnalyticalLinearDamper, uniform_damping_constant=2.0 * omega1, time_step=dt)
    sim.finalize()
    stepper = ea.PositionVerlet()
    if hasattr(stepper, "step"):  # PyElastica >= 0.3.3
        step = lambda t: stepper.step(sim, t, dt)
    else:
        from elastica.timestepper import extend_stepper_interface
        do_step, stages = extend_stepper_interface(stepper, sim)
        step = lambda t: do_step(stepper, stages, sim, t, dt)
    t_sim, steps, window = 0.0, 0, 1000
    # the first steps compile PyElastica's numba kernels (~20 s): run them outside the clock
    for _ in range(10):
        t_sim = step(t_sim)
    steps = 10
    prev = rod.position_collection[:, -1].copy()
    t0 = time.perf_counter()
    while steps < 5_000_000:
        for _ in range(window):
            t_sim = step(t_sim)
        steps += window
        tip = rod.position_collection[:, -1].copy()
        if np.max(np.abs(tip - prev)) < 1e-8:
            break
        prev = tip
    wall = time.perf_counter() - t0
    out.append({"load": load, "wall_s": wall, "steps": steps, "dt": dt, "sim_time_s": t_sim,
                "tip": [float(v) for v in rod.position_collection[:, -1]]})
print(json.dumps(out))
'''


def peer_python(given: str | None) -> str | None:
    """An interpreter with PyElastica: the given one, or the peer environment (created here)."""
    if given:
        return given
    py = os.path.join(PEER_ENV, "bin", "python")
    if not os.path.exists(py):
        try:
            subprocess.run([sys.executable, "-m", "venv", PEER_ENV], check=True)
            subprocess.run([py, "-m", "pip", "install", "-q", "pyelastica"], check=True)
        except (subprocess.CalledProcessError, OSError) as e:
            print(f"PyElastica skipped: could not install it ({e})")
            return None
    return py


def ours(loads, repeat):
    import jax

    import cosserat_jax as cj
    from cosserat_jax import paper

    rod = paper.paper_rod(32)
    rows = []
    for load in loads:
        b = paper.cantilever_boundary(rod.reference, paper.load_unit(rod, load), 90.0)
        t = time.perf_counter()
        s = cj.solve_equilibrium(rod, b, load=1.0)
        jax.block_until_ready(s.X)
        first = time.perf_counter() - t
        times = []
        for _ in range(repeat):
            t = time.perf_counter()
            s = cj.solve_equilibrium(rod, b, load=1.0)
            jax.block_until_ready(s.X)
            times.append(time.perf_counter() - t)
        rows.append({"load": load, "wall_s": min(times), "first_call_s": first, "iterations": int(s.iterations),
                     "load_steps": int(s.load_steps), "residual": float(s.residual),
                     "stable": int(s.negative_eigenvalues) == 0, "tip": [float(v) for v in s.X[-1, 0]]})
    return rows


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--loads", default="0.001,0.01")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--python", default=None, help="an interpreter with pyelastica installed")
    args = ap.parse_args()
    loads = [float(v) for v in args.loads.split(",")]
    mine = ours(loads, args.repeat)
    py = peer_python(args.python)
    peer, version = None, None
    if py is not None:
        from cosserat_jax import paper

        rod = paper.paper_rod(32)
        mu, nu = float(rod.material.mu), float(rod.material.nu)
        spec = [32, 1.0, 0.1, 2 * mu * (1 + nu), mu, float(rod.density) if hasattr(rod, "density") else 7800.0,
                loads]
        with tempfile.NamedTemporaryFile("w", suffix=".py", delete=False) as f:
            f.write(PEER_SCRIPT)
        run = subprocess.run([py, f.name, json.dumps(spec)], capture_output=True, text=True)
        os.unlink(f.name)
        if run.returncode == 0:
            peer = json.loads(run.stdout.strip().splitlines()[-1])
            version = subprocess.run([py, "-c", "import importlib.metadata as m; print(m.version('pyelastica'))"],
                                     capture_output=True, text=True).stdout.strip()
        else:
            print("PyElastica failed:", run.stderr[-2000:])
    print(f"{'P/(mu* A)':>10} {'ours [ms]':>10} {'its':>4} {'PyElastica [s]':>15} {'steps':>8} {'ratio':>7} "
          f"{'tip x ours':>11} {'tip x PyE':>10}")
    rows = []
    for i, m in enumerate(mine):
        p = peer[i] if peer else None
        ratio = p["wall_s"] / m["wall_s"] if p else None
        rows.append({"ours": m, "pyelastica": p, "ratio": ratio})
        print(f"{m['load']:>10g} {m['wall_s'] * 1e3:>10.1f} {m['iterations']:>4d} "
              f"{(p['wall_s'] if p else float('nan')):>15.3f} {(p['steps'] if p else 0):>8d} "
              f"{(ratio or float('nan')):>7.1f} {m['tip'][0]:>11.4f} {(p['tip'][0] if p else float('nan')):>10.4f}")
    os.makedirs(RESULTS, exist_ok=True)
    with open(os.path.join(RESULTS, "pyelastica.json"), "w") as f:
        json.dump({"machine": platform.platform(), "cpus": os.cpu_count(), "pyelastica": version,
                   "rows": rows}, f, indent=2)


if __name__ == "__main__":
    main()
