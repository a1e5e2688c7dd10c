"""Issue 4 benchmark: a 256-case load sweep on branch I, vmapped vs a Python loop vs fsolve.

Every case is the cantilever (N = 32 by default, vertical force) at one load between
P/(mu* A) = 1e-4 and 0.015 (below the branch-I limit 0.0184), each solved independently from
zero load by adaptive continuation.  Three ways:

* one vmapped, jitted call (`solve_batch`);
* a Python loop of the single jitted solve (same compiled program for every load);
* `scipy.optimize.fsolve` (finite-difference Jacobian, MINPACK) in a loop, natural
  continuation in the load from the previous solution (it fails from zero at these loads).

Usage: python benchmarks/bench_sweep.py [N] [COUNT] [TOP] [--devices K] [--skip-fsolve]
(writes results/sweep.json, or sweep_devicesK.json; TOP must lie below the branch-I limit of
that N: 0.0184 at N = 32, 0.0031 at N = 8).  ``--devices K`` re-runs itself with K forced
host devices (``XLA_FLAGS=--xla_force_host_platform_device_count=K``) and times the batch
sharded over them (`solve_batch(..., devices=None)`) against one device.
"""

import argparse
import json
import os
import subprocess
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
from scipy.optimize import fsolve

import cosserat_jax as cj
from cosserat_jax import paper
from cosserat_jax import solve_batch
from cosserat_jax._static import default_scales, residual, to_state, to_unknowns

_ap = argparse.ArgumentParser()
_ap.add_argument("N", nargs="?", type=int, default=32)
_ap.add_argument("COUNT", nargs="?", type=int, default=256)
_ap.add_argument("TOP", nargs="?", type=float, default=0.015)  # below the branch-I limit of N
_ap.add_argument("--devices", type=int, default=1)
_ap.add_argument("--skip-fsolve", action="store_true")
_ap.add_argument("--out", default="sweep", help="results file name (without .json)")
_ap.add_argument("--batch-size", default="auto",
                 help="solve_batch(batch_size=...): auto (default), none (one vmap) or an integer")
_ap.add_argument("--skip-loop", action="store_true")
ARGS = _ap.parse_args()
_choice = ARGS.batch_size.lower()
ARGS.batch_size = "auto" if _choice == "auto" else None if _choice == "none" else int(_choice)
N, COUNT, TOP = ARGS.N, ARGS.COUNT, ARGS.TOP
KW = {"load_steps": 4, "check_tangent": False}
FLAG = "--xla_force_host_platform_device_count"


def sharded():
    """Time the batch on all (forced) devices against the first device alone."""
    rod = paper.paper_rod(N)
    unit = paper.load_unit(rod)
    b = paper.cantilever_boundary(rod.reference, unit, 90.0)
    loads = jnp.linspace(1e-4, TOP, COUNT)
    out = {"N": N, "cases": COUNT, "devices": jax.device_count(), "cpus": os.cpu_count()}
    for name, devs in (("one_device", jax.devices()[:1]), ("sharded", None)):
        t = time.perf_counter()
        jax.block_until_ready(solve_batch(rod, b, loads, devices=devs, **KW).X)
        first = time.perf_counter() - t
        t = time.perf_counter()
        sol = solve_batch(rod, b, loads, devices=devs, **KW)
        jax.block_until_ready(sol.X)
        out[name + "_s"] = time.perf_counter() - t
        out[name + "_compile_s"] = first - out[name + "_s"]
        out[name + "_converged"] = int(np.sum(np.asarray(sol.converged)))
        out[name + "_X"] = sol.X
    out["max_state_difference"] = float(jnp.max(jnp.abs(out.pop("one_device_X") - out.pop("sharded_X"))))
    out["one_device_over_sharded"] = out["one_device_s"] / out["sharded_s"]
    print(f"{COUNT} load cases, N = {N}, {out['devices']} devices on {out['cpus']} cores")
    for name in ("one_device", "sharded"):
        print(f"  {name:11s}: {out[name + '_s']:8.2f} s (compile {out[name + '_compile_s']:.1f} s), "
              f"{out[name + '_converged']} converged")
    print(f"  one device / sharded = {out['one_device_over_sharded']:.2f}; "
          f"max state difference {out['max_state_difference']:.1e}")
    path = os.path.join(os.path.dirname(__file__), "results", f"sweep_devices{out['devices']}.json")
    with open(path, "w") as fh:
        json.dump(out, fh, indent=2)
    print(f"wrote {path}")


def main():
    if ARGS.devices > 1:
        if jax.device_count() < ARGS.devices:
            env = dict(os.environ)
            env["XLA_FLAGS"] = f"{env.get('XLA_FLAGS', '')} {FLAG}={ARGS.devices}".strip()
            sys.exit(subprocess.call([sys.executable] + sys.argv, env=env))
        return sharded()
    rod = paper.paper_rod(N)
    unit = paper.load_unit(rod)
    b = paper.cantilever_boundary(rod.reference, unit, 90.0)
    loads = jnp.linspace(1e-4, TOP, COUNT)

    t = time.perf_counter()
    batch = solve_batch(rod, b, loads, batch_size=ARGS.batch_size, **KW)
    jax.block_until_ready(batch.X)
    t_batch_first = time.perf_counter() - t
    t = time.perf_counter()
    batch = solve_batch(rod, b, loads, batch_size=ARGS.batch_size, **KW)
    jax.block_until_ready(batch.X)
    t_batch = time.perf_counter() - t

    single = lambda p: cj.solve_equilibrium(rod, b, load=p, throw=False, **KW)
    t = time.perf_counter()
    jax.block_until_ready(single(loads[0]).X)
    t_single_compile = time.perf_counter() - t
    t = time.perf_counter()
    loop = [single(p) for p in (loads[:1] if ARGS.skip_loop else loads)]
    jax.block_until_ready(loop[-1].X)
    t_loop = time.perf_counter() - t
    diff = max(float(jnp.max(jnp.abs(s.X - batch.X[i]))) for i, s in enumerate(loop))

    sc = default_scales(rod)
    res = jax.jit(residual)
    u = np.asarray(to_unknowns(b, sc, rod.reference.nodes, 0.0))
    res(jnp.asarray(u), (rod, b, loads[0], sc))
    t = time.perf_counter()
    fs_ok, fs_diff = 0, 0.0
    for i, p in enumerate([] if ARGS.skip_fsolve else loads):
        args = (rod, b, p, sc)
        u, info, ier, msg = fsolve(lambda v: np.asarray(res(jnp.asarray(v), args)), u, xtol=1e-12,
                                   full_output=True)
        fs_ok += int(ier == 1)
        fs_diff = max(fs_diff, float(jnp.max(jnp.abs(to_state(b, sc, jnp.asarray(u), p) - batch.X[i]))))
    t_fsolve = None if ARGS.skip_fsolve else time.perf_counter() - t

    out = {
        "N": N, "cases": COUNT, "batch_size": ARGS.batch_size, "machine": "2-core CPU, no GPU", "jax": jax.__version__,
        "vmapped_s": t_batch, "vmapped_compile_s": t_batch_first - t_batch,
        "loop_s": t_loop, "loop_compile_s": t_single_compile,
        "fsolve_s": t_fsolve, "loop_over_vmapped": t_loop / t_batch, "fsolve_over_vmapped": None if t_fsolve is None else t_fsolve / t_batch,
        "converged_vmapped": int(np.sum(np.asarray(batch.converged))),
        "converged_loop": int(sum(bool(s.converged) for s in loop)), "converged_fsolve": fs_ok,
        "max_state_difference_loop": diff, "max_state_difference_fsolve": fs_diff,
    }
    print(f"{COUNT} load cases, N = {N}")
    print(f"  vmapped, one call : {t_batch:8.2f} s (compile {out['vmapped_compile_s']:.1f} s), "
          f"{out['converged_vmapped']} converged")
    print(f"  loop of jit solves: {t_loop:8.2f} s (compile {t_single_compile:.1f} s), ratio {out['loop_over_vmapped']:.2f}")
    if t_fsolve is not None:
        print(f"  fsolve loop       : {t_fsolve:8.2f} s, ratio {out['fsolve_over_vmapped']:.2f}, {fs_ok} converged")
    print(f"  max |X_loop - X_vmapped| = {diff:.2e}, max |X_fsolve - X_vmapped| = {fs_diff:.2e}")
    path = os.path.join(os.path.dirname(__file__), "results", ARGS.out + ".json")
    with open(path, "w") as fh:
        json.dump(out, fh, indent=2)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
