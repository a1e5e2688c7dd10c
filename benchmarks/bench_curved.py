"""Issue 7 benchmark: Newton iterations and time to solve the curved cantilever (the quarter
arc of docs/examples/quarter_arc.json: R = 2 m, 0.1 m square section, fully clamped, a 1e5 N
out-of-plane tip force, 10 nominal load steps) at N = 8, 16, 32.

Usage: python benchmarks/bench_curved.py [N ...]   (writes results/curved.json)
Compile time is reported apart (first call) from the run time (best of 3 calls).
"""

import copy
import json
import pathlib
import sys
import time

from cosserat_jax.io import parse_problem, solve_problem

HERE = pathlib.Path(__file__).parent
SPEC = json.loads((HERE.parent / "docs" / "examples" / "quarter_arc.json").read_text())


def main():
    ns = [int(v) for v in sys.argv[1:]] or [8, 16, 32]
    rows = []
    for n in ns:
        spec = copy.deepcopy(SPEC)
        spec["elements"] = n
        problem = parse_problem(spec)
        t = time.perf_counter()
        _, rep = solve_problem(problem)
        first = time.perf_counter() - t
        runs = []
        for _ in range(3):
            t = time.perf_counter()
            _, rep = solve_problem(problem)
            runs.append(time.perf_counter() - t)
        rows.append({"N": n, "converged": rep["converged"], "iterations": rep["iterations"],
                     "solve_s": min(runs), "compile_s": first - min(runs), "tip": rep["tip"]})
        print(f"N = {n:3d}: converged {rep['converged']}, {rep['iterations']:3d} Newton iterations, "
              f"{min(runs):.3f} s (compile {first - min(runs):.1f} s), tip z {rep['tip'][2]:.6f} m", flush=True)
    out = HERE / "results" / "curved.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps(rows, indent=1))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
