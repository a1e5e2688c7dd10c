"""Issue 26: the implicit integrators -- cost per step against N, step size against accuracy,
and a stiff steel wire.

Usage: python benchmarks/bench_implicit.py [scaling] [accuracy] [steel_wire] [triple_jump] [tsit5] [--quick]
  Prints the tables asked for (default the first four) and writes results/implicit.json
  (``tsit5``: the explicit rows of table 2 alone, which take minutes).

1. Time per implicit step (generalized-alpha, rho_inf = 0.8) of the paper's cantilever
   (L0/H = 100) released from its first mode at h = T1/80, N = 32 ... 4096: compile time
   (first run), wall time per step and Newton iterations per step of a second run;
   the fitted exponent of time per step against N over N >= 128.
2. Step against accuracy, the paper's rod at N = 16 released from its first mode for four
   first periods: first-frequency error (zero crossings of the tip, against the
   eigen-analysis), the largest energy change over the peak kinetic energy and the wall
   time, for
   generalized-alpha (rho_inf 1, 0.9, 0.5), the energy-momentum scheme, symplectic Euler
   (0.8 of its stability limit 2 / w_max: the only step it can take) and Tsit5 (rtol 1e-8).
3. A steel wire (E = 200 GPa, nu = 0.3, r = 1 mm, L = 0.5 m, N = 40, clamped) released from
   a 5 mm tip deflection (the static shape under a tip force), 25 s at h = 2 ms
   (2.5 s with --quick): wall time, steps, the energy behaviour, and the number of steps an
   explicit integrator would need at 2 / w_max.
"""

import json
import pathlib
import sys
import time

import jax.numpy as jnp
import numpy as np

import cosserat_jax as cj
from cosserat_jax.paper import cantilever_boundary, paper_rod

HERE = pathlib.Path(__file__).resolve().parent
QUICK = "--quick" in sys.argv


def _first_mode_start(rod, b, tip_fraction=1e-3):
    """First-mode start (tip 1e-3 L0) and (w1, w_max) from the eigen-analysis."""
    vib = cj.natural_frequencies(rod, b, rod.reference.nodes, 0.0, modes=1)
    w1 = float(np.sqrt(vib.omega2[0]))
    phi = vib.modes[0]
    c = tip_fraction * float(rod.reference.total_length) / float(jnp.linalg.norm(phi[-1, 0]))
    return rod.reference.nodes + c * phi, w1


def _period(ts, q):
    i = np.nonzero((q[:-1] < 0) & (q[1:] >= 0))[0]
    tc = ts[i] - q[i] * (ts[i + 1] - ts[i]) / (q[i + 1] - q[i])
    return float(np.mean(np.diff(tc)))


def scaling():
    sizes = [32, 128, 512] if QUICK else [32, 128, 512, 2048, 4096]
    rows = []
    for n in sizes:
        rod = paper_rod(n, 100.0)
        b = cantilever_boundary(rod.reference, 0.0, 90.0)
        X0, w1 = _first_mode_start(rod, b)
        h = 2 * np.pi / w1 / 80
        steps = 20
        kw = dict(t1=steps * h, X0=X0, dt0=h, solver=cj.GeneralizedAlpha(), n_save=2)
        t = time.perf_counter()
        cj.simulate(rod, b, **kw)
        first = time.perf_counter() - t
        t = time.perf_counter()
        tr = cj.simulate(rod, b, **kw)
        wall = time.perf_counter() - t
        rows.append(dict(n=n, compile_s=first - wall, step_ms=1e3 * wall / int(tr.steps),
                         newton_per_step=int(tr.newton_iterations) / int(tr.steps), steps=int(tr.steps)))
        print(f"N={n:5d}  compile {first - wall:6.1f} s  step {rows[-1]['step_ms']:8.2f} ms  "
              f"Newton/step {rows[-1]['newton_per_step']:.2f}", flush=True)
    big = [r for r in rows if r["n"] >= 128]
    slope = float(np.polyfit(np.log([r["n"] for r in big]), np.log([r["step_ms"] for r in big]), 1)[0])
    print(f"fitted exponent (N >= 128): {slope:.3f}")
    return dict(rows=rows, exponent=slope)


def accuracy(only=None):
    """The step-against-accuracy table; ``only``: the names of the cases to run."""
    rod = paper_rod(16, 100.0)
    b = cantilever_boundary(rod.reference, 0.0, 90.0)
    X0, w1 = _first_mode_start(rod, b)
    K, M = (np.asarray(a) for a in cj.free_matrices(rod, b, rod.reference.nodes, 0.0))
    w_max = float(np.sqrt(np.max(np.linalg.eigvals(np.linalg.solve(M, K)).real)))
    T1 = 2 * np.pi / w1
    span = 4 * T1
    cases = []
    for m in (20, 40, 80, 160):
        for rho in (1.0, 0.9, 0.5):
            cases.append((f"generalized-alpha rho {rho}", T1 / m, cj.GeneralizedAlpha(rho_inf=rho)))
        cases.append(("energy-momentum", T1 / m, cj.EnergyMomentum(tol=1e-10)))
    cases.append(("symplectic Euler (0.8 x 2/w_max)", 0.8 * 2 / w_max, "symplectic-euler"))
    cases.append(("tsit5 (rtol 1e-8)", None, "tsit5"))
    if only is not None:
        cases = [c for c in cases if c[0] in only]
    rows = []
    for name, h, solver in cases:
        # the implicit runs save at their steps (they end on the save times), the explicit
        # ones at 641 times (their steps are far finer)
        implicit = not isinstance(solver, str)
        n_save = round(span / h) + 1 if implicit else 641
        ts = jnp.linspace(0.0, span, n_save)
        kw = dict(t1=span, X0=X0, dt0=h, solver=solver, ts=ts, max_steps=10_000_000)
        once = solver == "tsit5"  # minutes a run: timed once, its ~10 s of compilation included
        if not once:
            cj.simulate(rod, b, **kw)  # compile
        t = time.perf_counter()
        tr = cj.simulate(rod, b, **kw)
        wall = time.perf_counter() - t
        q = np.asarray(tr.X[:n_save, -1, 0, 0] - rod.reference.nodes[-1, 0, 0])
        w = 2 * np.pi / _period(np.asarray(tr.ts[:n_save]), q)
        # energy change against the motion's energy (the peak kinetic energy): the total
        # itself carries the strain energy's round-off at the reference
        E = np.asarray(tr.total[:n_save])
        rows.append(dict(method=name, h=h, steps_per_period=None if h is None else T1 / h,
                         steps=int(tr.steps), frequency_error=w / w1 - 1,
                         energy_error=float(np.max(np.abs(E - E[0])) / np.max(np.asarray(tr.kinetic[:n_save]))),
                         wall_s=wall, compile_included=once))
        r = rows[-1]
        spp = "adaptive" if h is None else f"{T1 / h:9.1f}"
        print(f"{name:34s} T1/h {spp}  steps {r['steps']:8d}  freq err {r['frequency_error']:+.2e}  "
              f"energy {r['energy_error']:.1e}  wall {wall:7.2f} s", flush=True)
    return dict(w1=w1, w_max=w_max, rows=rows)


def tsit5():
    """The explicit rows of the accuracy table alone (Tsit5 takes minutes, so it is run once
    and its wall time includes compilation), with symplectic Euler in the same run."""
    return accuracy(only=("tsit5 (rtol 1e-8)", "symplectic Euler (0.8 x 2/w_max)"))


def steel_wire():
    E, nu, r, L, n = 200e9, 0.3, 1e-3, 0.5, 40
    ref = cj.straight_rod(n, L, section=cj.Section.circle(r))
    rod = cj.make_rod(ref, cj.MooneyRivlin(mu=E / (2 * (1 + nu)), nu=nu), k=cj.HOURGLASS_CONTROL_K, density=7800.0)
    b = cj.Boundary.free(rod.reference).fix(0, "d0").fix(0, "d1").fix(0, "d2")
    P = 3.0 * E * np.pi * r**4 / 4 * 5e-3 / L**3  # tip force of a 5 mm linear deflection
    static = cj.solve_equilibrium(rod, b.load(n, "d0", [P, 0.0, 0.0]), load=1.0)
    t1, h = (2.5 if QUICK else 25.0), 2e-3
    w_max = float(np.sqrt(np.max(np.asarray(cj.natural_frequencies(rod, b, rod.reference.nodes, 0.0).omega2))))
    t = time.perf_counter()
    tr = cj.simulate(rod, b, t1=t1, X0=static.X, dt0=h, solver=cj.GeneralizedAlpha(rho_inf=0.9), n_save=251)
    wall = time.perf_counter() - t
    E_ = np.asarray(tr.total[:251])
    out = dict(t1=t1, h=h, steps=int(tr.steps), newton_per_step=int(tr.newton_iterations) / int(tr.steps),
               wall_s=wall, energy_change=float((E_[-1] - E_[0]) / np.max(np.asarray(tr.kinetic[:251]))),
               w_max=w_max,
               explicit_steps=int(np.ceil(t1 * w_max / 2)))
    print(f"steel wire: {t1:g} s at h = {h:g} s: {out['steps']} steps, {out['newton_per_step']:.2f} Newton/step, "
          f"{wall:.1f} s wall (with compile), energy {out['energy_change']:+.2e}; explicit would need "
          f"{out['explicit_steps']:.3g} steps (w_max {w_max:.3g} rad/s)", flush=True)
    return out


def triple_jump():
    """First-frequency error of `TripleJump` on the accuracy case (four first periods)."""
    rod = paper_rod(16, 100.0)
    b = cantilever_boundary(rod.reference, 0.0, 90.0)
    X0, w1 = _first_mode_start(rod, b)
    T1 = 2 * np.pi / w1
    span = 4 * T1
    rows = []
    for m in (20, 30, 40, 60):
        h = T1 / m
        ts = jnp.linspace(0.0, span, round(span / h) + 1)
        t = time.perf_counter()
        tr = cj.simulate(rod, b, t1=span, X0=X0, dt0=h, solver=cj.TripleJump(), ts=ts)
        wall = time.perf_counter() - t
        s = np.asarray(tr.saved)
        err = T1 / _period(np.asarray(tr.ts)[s], np.asarray(tr.X)[s, -1, 0, 0]) - 1
        rows.append(dict(steps_per_period=m, steps=int(tr.steps), frequency_error=err,
                         newton_per_step=int(tr.newton_iterations) / int(tr.steps), wall_s=wall))
        print(f"triple jump T1/h = {m:3d}: {int(tr.steps)} steps, {rows[-1]['newton_per_step']:.2f} Newton/step, "
              f"first-frequency error {err:+.3e}, wall {wall:.2f} s (with compilation: the number of save times is a shape)", flush=True)
    return dict(rows=rows)


def main():
    parts = [a for a in sys.argv[1:] if not a.startswith("--")] or ["scaling", "accuracy", "steel_wire", "triple_jump"]
    table = {"scaling": scaling, "accuracy": accuracy, "steel_wire": steel_wire, "triple_jump": triple_jump,
             "tsit5": tsit5}
    out = dict(quick=QUICK, **{name: table[name]() for name in parts})
    path = HERE / "results" / "implicit.json"
    old = json.loads(path.read_text()) if path.exists() else {}
    path.write_text(json.dumps({**old, **out}, indent=1))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
