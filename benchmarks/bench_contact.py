"""Issue 28 benchmark: the cost of a Newton iteration with contact against N.

Two problems, each a Newton step of `BlockNewton` at an equilibrium in contact (the solve
is made first; the timed call is one more step from that state, after compilation):

* ``plane``: a heavy cantilever lying on a plane (tests/solvers/test_contact_statics.py's,
  N elements).  The barrier is per node, so its Hessian joins the block tridiagonal: the
  step is the contact-free one plus the barrier's blocks and the conservative advancement.
* ``pairs``: two cantilevers pressed together tip to tip (contact between rods, N elements
  each, joined by `join_rods`).  The step adds the pairs' coupling: the Hessians of the
  `Contact.coupled_pairs` (32) nearest pairs, solved by Woodbury on the block elimination
  (`CoupledFactor`: 384 block-tridiagonal solves).  The candidate pairs come from either
  broad phase: ``pairs-all`` (every pair, O(N^2)) or ``pairs-sweep`` (sweep and prune,
  `Contact.broad_phase="sweep"`, O(N log N), with the window
  `Contact.suggested_neighbours` of the legs: 32 up to 2 x 256, more for finer elements,
  whose padded spheres overlap more of their own leg's).

Also the wall time of the whole solve from the straight rods, and its Newton iterations
(up to ``--max-pairs`` elements per leg).  Above that, the step is timed at a constructed
state in contact (each leg bent as a linear cantilever until the tips are ``d_hat / 2`` apart),
up to ``--max-step`` per leg for the sweep and ``--max-all`` for all pairs (whose candidates
hold 2N^2 pairs).  "pair terms" is the contact part alone: the gradient of the barrier and
the Hessians of the coupled pairs.  Times are the best of `--repeat` calls.

Usage: python benchmarks/bench_contact.py [--max N] [--max-pairs N] [--max-step N] [--min-pairs N]
[--max-all N] [--repeat R] [--only plane|pairs] [--merge]   (writes results/contact_scaling.json;
--merge keeps its stored rows of the other cases)
"""

import argparse
import dataclasses
import json
import pathlib
import platform
import time

import jax
import jax.numpy as jnp
import numpy as np

import cosserat_jax as cj
from cosserat_jax._contact import pair_hessians
from cosserat_jax._static.scaling import masked_residual, masked_unknowns
from cosserat_jax._static.solve import choose_solver, solve_arguments

HERE = pathlib.Path(__file__).parent
H = 0.01


def plane_problem(n):
    ref = cj.straight_rod(n, 1.0, H, H)
    rod = cj.make_rod(ref, k=0.1)
    EI = float(cj.bending_stiffness(rod))
    g = 72 * 0.05 / 0.6**4 * EI / (float(rod.density) * H * H)
    contact = cj.Contact(obstacles=(cj.Plane([-(0.05 + H / 2), 0, 0], [1, 0, 0]),), d_hat=1e-4)
    return rod, cj.Boundary.free(ref).clamp(0).gravity([-g, 0, 0]).with_contact(contact)


def pairs_problem(n, ell=0.3, rho=0.01, broad_phase="all"):
    def leg(x):
        pts = np.stack([np.full(n + 1, x), np.zeros(n + 1), np.linspace(ell, 0, n + 1)], 1)
        return cj.sampled_rod(pts, np.tile([0, 1.0, 0], (n + 1, 1)), H, H)
    rods = [cj.make_rod(leg(0.0), k=0.1), cj.make_rod(leg(2 * rho), k=0.1)]
    F = 24 * float(cj.bending_stiffness(rods[0])) * rho / ell**2
    bcs = []
    for rod, f in zip(rods, (F, -F)):
        b = cj.Boundary.free(rod.reference).clamp(0)
        for i in range(n + 1):
            b = b.fix(i, "d0", "y")
        bcs.append(b.load(-1, "d0", [f, 0, 0]))
    system = cj.join_rods(rods, bcs, cj.Contact(d_hat=1e-4, broad_phase=broad_phase))
    contact = system.boundary.contact
    if broad_phase == "sweep":
        # the window two legs side by side need (fine elements: more than the default)
        contact = dataclasses.replace(contact, neighbours=contact.suggested_neighbours(system.rod))
    return system.rod, system.boundary.with_contact(contact)


def pressed_state(rod, n, ell=0.3, rho=0.01, d_hat=1e-4):
    """Both legs bent as linear cantilevers (tip deflection delta) towards each other, the
    tips d_hat / 2 apart: a state in contact without a solve."""
    delta = rho - H / 2 - d_hat / 4
    s = np.linspace(0, ell, n + 1)  # from the clamp
    w = delta * (3 * ell * s**2 - s**3) / (2 * ell**3)
    X = np.asarray(rod.reference.nodes).copy()
    X[: n + 1, 0, 0] += w
    X[-(n + 1):, 0, 0] -= w
    return jnp.asarray(X)


def pair_terms(rod, contact, X, repeat):
    """Best time [ms] of the contact part of a Newton step: the barrier's gradient and the
    coupled pairs' Hessians."""
    f = jax.jit(lambda X: (jax.grad(lambda Y: cj.contact_energy(rod, contact, Y))(X), pair_hessians(rod, contact, X)))
    jax.block_until_ready(f(X))
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        jax.block_until_ready(f(X))
        best = min(best, time.perf_counter() - t)
    return 1e3 * best


def timed_step(rod, b, X, repeat):
    """Best time [s] of one `BlockNewton` step from state X, after compilation."""
    solver = choose_solver(b, None, "hessian")
    b_all, free, X0, scales, solver, *_ = solve_arguments(rod, b, solver, X)
    args = (rod, b_all, jnp.asarray(1.0), scales, free)
    u = masked_unknowns(b_all, scales, X0, 1.0)
    fn = lambda y, a: (masked_residual(y, a), None)
    state = solver.init(fn, u, args, {}, jax.ShapeDtypeStruct(u.shape, u.dtype), None, frozenset())
    step = jax.jit(lambda y, s: solver.step(fn, y, args, {}, s, frozenset())[:2])
    jax.block_until_ready(step(u, state))
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        jax.block_until_ready(step(u, state))
        best = min(best, time.perf_counter() - t)
    return best


def measure_step_only(kind, n, repeat):
    rod, b = pairs_problem(n, broad_phase=kind.split("-")[1])
    X = pressed_state(rod, n)
    rep = cj.contact_report(rod, b.contact, X)
    assert not bool(cj.neighbour_overflow(rod, b.contact, X)), "the sweep's window overflowed"
    return {"problem": kind, "n_elements": n, "unknowns": 9 * (rod.n_elements + 1), "state": "constructed",
            "neighbours": b.contact.neighbours if b.contact.sweeps(rod) else None,
            "converged": None, "iterations": None, "solve_first_s": None, "solve_warm_s": None,
            "newton_step_ms": 1e3 * timed_step(rod, b, X, repeat),
            "pair_terms_ms": pair_terms(rod, b.contact, X, repeat),
            "min_gap": float(rep.min_gap), "active_contacts": int(rep.active_contacts)}


def measure(kind, n, repeat):
    rod, b = plane_problem(n) if kind == "plane" else pairs_problem(n, broad_phase=kind.split("-")[1])
    t = time.perf_counter()
    sol = cj.solve_equilibrium(rod, b, tangent="hessian", throw=False)
    first = time.perf_counter() - t
    t = time.perf_counter()
    sol = cj.solve_equilibrium(rod, b, tangent="hessian", throw=False)
    warm = time.perf_counter() - t
    best = timed_step(rod, b, sol.X, repeat)
    rep = cj.contact_report(rod, b.contact, sol.X)
    terms = pair_terms(rod, b.contact, sol.X, repeat) if kind != "plane" else None
    return {"problem": kind, "n_elements": n, "unknowns": 9 * (rod.n_elements + 1), "state": "equilibrium",
            "neighbours": b.contact.neighbours if b.contact.sweeps(rod) else None,
            "converged": bool(sol.converged), "iterations": int(sol.iterations),
            "solve_first_s": first, "solve_warm_s": warm, "newton_step_ms": 1e3 * best, "pair_terms_ms": terms,
            "min_gap": float(rep.min_gap), "active_contacts": int(rep.active_contacts)}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--max", type=int, default=4096)
    ap.add_argument("--max-pairs", type=int, default=256)
    ap.add_argument("--max-step", type=int, default=2048)
    ap.add_argument("--max-all", type=int, default=1024)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--only", choices=("plane", "pairs"), default=None)
    ap.add_argument("--min-pairs", type=int, default=16, help="smallest legs measured")
    ap.add_argument("--merge", action="store_true", help="keep the stored rows this run does not measure")
    a = ap.parse_args()
    rows = []
    print(f"{'problem':12s} {'N':>6s} {'unknowns':>9s} {'state':>11s} {'conv':>5s} {'its':>5s} {'step ms':>9s} "
          f"{'pairs ms':>9s} {'warm s':>8s} {'first s':>8s} {'min gap':>9s}", flush=True)
    cases = [("plane", n, measure) for n in (32, 128, 512, 2048, 4096) if n <= a.max and a.only != "pairs"]
    if a.only != "plane":
        for n in (m for m in (16, 64, 128, 256, 512, 1024, 2048, 4096) if m >= a.min_pairs):
            for kind in ("pairs-all", "pairs-sweep"):
                if n <= a.max_pairs:
                    cases.append((kind, n, measure))
                elif n <= (a.max_all if kind == "pairs-all" else a.max_step):
                    cases.append((kind, n, measure_step_only))
    fmt = lambda v, f: ("-" if v is None else format(v, f))
    out = HERE / "results" / "contact_scaling.json"
    if a.merge and out.exists():  # keep the rows this run does not measure
        done = {(k, n) for k, n, _ in cases}
        rows = [r for r in json.loads(out.read_text())["rows"] if (r["problem"], r["n_elements"]) not in done]
    for kind, n, how in cases:
        r = how(kind, n, a.repeat)
        rows.append(r)
        out.write_text(json.dumps({"machine": platform.processor() or platform.machine(), "rows": rows}, indent=1))
        print(f"{kind:12s} {n:6d} {r['unknowns']:9d} {r['state']:>11s} {fmt(r['converged'], ''):>5s} "
              f"{fmt(r['iterations'], 'd'):>5s} {r['newton_step_ms']:9.2f} {fmt(r['pair_terms_ms'], '9.2f'):>9s} "
              f"{fmt(r['solve_warm_s'], '8.2f'):>8s} {fmt(r['solve_first_s'], '8.2f'):>8s} {r['min_gap']:9.2e}",
              flush=True)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
