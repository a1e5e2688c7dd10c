"""Issue 27 benchmark: latency -- what a user waits for in a new process.

Each measurement is a fresh process with its own compilation cache directory
(``XDG_CACHE_HOME`` pointed at a temporary folder), run twice: first with the cache empty,
then warm (the same folder again); and twice more with the traced-program cache off
(``COSSERAT_JAX_NO_PROGRAM_CACHE=1``: XLA's compiled programs only, as before issue 27's
exported programs; columns ``off``), whose first run compiles anew (XLA's cache holds the
exported programs' compilations) and second is warm:

* ``import``: ``python -c "import cosserat_jax"``;
* ``first_solve``: import, then one `solve_equilibrium` of the paper's N = 32 cantilever at
  ``P/(mu* A) = 0.001`` (the time of the solve call alone is printed by the child);
* ``cli``: ``cosserat-jax cantilever --elements 32 --load 0.001 --angle 90 --json``;
* ``cli_big`` (``--big``): the same at N = 16384, load 0.01, with the child's peak RSS.

``--code DIR`` runs another checkout's package (e.g. a worktree of an earlier commit) in
the same run, for side-by-side numbers.

Usage: python benchmarks/bench_latency.py [--big] [--code DIR] [--out NAME]   (writes results/NAME.json)
"""

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))

FIRST_SOLVE = r"""
import time
t0 = time.perf_counter()
import cosserat_jax as cj
from cosserat_jax import paper
t1 = time.perf_counter()
rod = paper.paper_rod(32)
b = paper.cantilever_boundary(rod.reference, paper.load_unit(rod, 0.001), 90.0)
s = cj.solve_equilibrium(rod, b, load=1.0)
s.X.block_until_ready()
print(f"import {t1 - t0:.3f} solve {time.perf_counter() - t1:.3f}")
"""


def run(cmd, env):
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    t = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t
    rss = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return {"wall_s": wall, "rc": p.returncode, "stdout_tail": p.stdout[-300:], "stderr_tail": p.stderr[-300:],
            "peak_rss_bytes": rss * 1024 if rss > before else None}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--big", action="store_true", help="also the CLI at N = 16384")
    ap.add_argument("--code", default=None, help="a checkout whose cosserat_jax to run instead of this one")
    ap.add_argument("--out", default="latency")
    args = ap.parse_args()
    cases = {
        "import": [sys.executable, "-c", "import cosserat_jax"],
        "first_solve": [sys.executable, "-c", FIRST_SOLVE],
        "cli": [sys.executable, "-m", "cosserat_jax.cli", "cantilever", "--elements", "32", "--load", "0.001",
                "--angle", "90", "--json"],
    }
    if args.big:
        cases["cli_big"] = [sys.executable, "-m", "cosserat_jax.cli", "cantilever", "--elements", "16384",
                            "--load", "0.01", "--angle", "90", "--json"]
    rows = {}
    print(f"{'case':>12} {'empty cache [s]':>16} {'warm cache [s]':>15} {'off: empty [s]':>15} "
          f"{'off: warm [s]':>14} {'peak RSS [MB]':>14}")
    for name, cmd in cases.items():
        with tempfile.TemporaryDirectory() as cache:
            env = dict(os.environ, XDG_CACHE_HOME=cache)
            env.pop("JAX_COMPILATION_CACHE_DIR", None)
            if args.code:
                env["PYTHONPATH"] = os.path.abspath(args.code)
            empty = run(cmd, env)
            warm = run(cmd, env)
            env["COSSERAT_JAX_NO_PROGRAM_CACHE"] = "1"
            # XLA's cache holds the exported programs' compilations, not these: compiled anew
            compiled_empty = run(cmd, env)
            compiled = run(cmd, env)
        rows[name] = {"empty": empty, "warm": warm, "compiled_only_empty": compiled_empty, "compiled_only": compiled}
        rss = warm["peak_rss_bytes"] or empty["peak_rss_bytes"]
        print(f"{name:>12} {empty['wall_s']:>16.2f} {warm['wall_s']:>15.2f} {compiled_empty['wall_s']:>15.2f} "
              f"{compiled['wall_s']:>14.2f} "
              f"{(rss or 0) / 1e6:>14.0f}" + ("" if empty["rc"] == warm["rc"] == 0 else f"  rc {empty['rc']}/{warm['rc']}"),
              flush=True)
        if name == "first_solve":
            print(f"{'':>12} child: empty {empty['stdout_tail'].strip()} | warm {warm['stdout_tail'].strip()}"
                  f" | off: empty {compiled_empty['stdout_tail'].strip()} | off: warm {compiled['stdout_tail'].strip()}")
    os.makedirs(os.path.join(HERE, "results"), exist_ok=True)
    with open(os.path.join(HERE, "results", f"{args.out}.json"), "w") as f:
        json.dump({"machine": platform.platform(), "cpus": os.cpu_count(), "code": args.code or "this checkout",
                   "rows": rows}, f, indent=2)


if __name__ == "__main__":
    main()
