"""Issue 10: cosserat-jax in the cosseratbench suite (cosseratbench 0.3, pip install -e ".[bench]").

Runs the suite's contact-free experiments (cantilever, catenary, pendulum, twist) at each
experiment's default resolution and twice it, for cosserat-jax and for the peers whose
backends import here (PyElastica, MuJoCo), through the suite's own `experiment.run`
(which warms up each solver first, so the wall time leaves one-off compilation out only
where the warm-up compiles the same program).

Usage: python benchmarks/bench_cosseratbench.py [experiment ...] [--solvers=a,b] [--single | --doubled-only]
                                                [--out=NAME] [--option=NAME=VALUE ...]
  --single: the default resolution only; --doubled-only: twice it only.
  --option: a solver option (a float, or true/false), e.g. --option=bulk_ratio=100 or
  --option=relax_sections=false for cosserat-jax; recorded in each row.
  Writes (merges into) results/NAME.json (default cosseratbench).  The peers need their backends: pip install "cosseratbench[pyelastica,mujoco]".
"""

import json
import pathlib
import sys
import time

from cosseratbench import registry
from cosseratbench.experiment import run

HERE = pathlib.Path(__file__).parent
EXPERIMENTS = ("cantilever", "catenary", "pendulum", "twist")


def _option_value(text):
    """A solver option's value from the command line: true/false, a float, else the text
    (e.g. --option=integrator=symplectic)."""
    low = text.lower()
    if low in ("true", "false"):
        return low == "true"
    try:
        return float(text)
    except ValueError:
        return text


def main():
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    names = args or list(EXPERIMENTS)
    solvers = ["cosserat-jax", "pyelastica", "mujoco"]
    for a in sys.argv[1:]:
        if a.startswith("--solvers="):
            solvers = a.split("=", 1)[1].split(",")
    single = "--single" in sys.argv
    doubled_only = "--doubled-only" in sys.argv
    out = next((a.split("=", 1)[1] for a in sys.argv[1:] if a.startswith("--out=")), "cosseratbench")
    options = {a.split("=", 2)[1]: _option_value(a.split("=", 2)[2]) for a in sys.argv[1:]
               if a.startswith("--option=")}
    out_path = HERE / "results" / f"{out}.json"
    rows = json.loads(out_path.read_text()) if out_path.exists() else []
    for solver_name in solvers:
        try:
            solver = registry.load_solver(solver_name, **options)
        except (ImportError, KeyError, ValueError) as e:  # a peer whose backend is not installed
            print(f"{solver_name}: not available ({type(e).__name__}: {e})", flush=True)
            continue
        for name in names:
            exp = registry.load_experiment(name)
            for n in _resolutions(exp.n_elements, single, doubled_only):
                t = time.perf_counter()
                r = run(exp, solver, n_elements=n, options=options)
                row = {"experiment": name, "solver": solver_name, "n_elements": n, "options": options,
                       "outcome": r.outcome, "metrics": r.metrics, "wall_time_s": r.wall_time,
                       "diverged_at": r.diverged_at,
                       "total_s": time.perf_counter() - t, "failure": r.failure,
                       "missing": list(r.missing or ())}
                key = (name, solver_name, n, options)
                rows = [q for q in rows if (q["experiment"], q["solver"], q["n_elements"], q.get("options", {})) != key]
                rows.append(row)
                metrics = ", ".join(f"{k} {v:.3g}" if v is not None else f"{k} -" for k, v in (r.metrics or {}).items())
                print(f"{name:10s} {solver_name:12s} N = {n:3d}: {r.outcome:10s} {metrics} "
                      f"(run {r.wall_time or float('nan'):.1f} s, total {row['total_s']:.1f} s) "
                      f"{r.failure or ''}{'; '.join(r.missing or ())}", flush=True)
                out_path.parent.mkdir(exist_ok=True)
                out_path.write_text(json.dumps(rows, indent=1, default=str))
        if solver_name == "cosserat-jax" and "twist" in names:
            rows = _twist_by_eigenvalue(rows, single, doubled_only, options)
            out_path.write_text(json.dumps(rows, indent=1, default=str))
    print(f"wrote {out_path}")


def _resolutions(n, single, doubled_only):
    """The suite's default resolution and twice it (``--single``: the default only,
    ``--doubled-only``: twice it only)."""
    return (n,) if single else (2 * n,) if doubled_only else (n, 2 * n)


def _twist_by_eigenvalue(rows, single, doubled_only, options):
    """The twist experiment's critical twist from the tangent's lowest eigenvalue (the
    suite's metric needs damped growth, which the static path has none of): the rod held
    at 1.00 of the reference's twist, `critical_drive` at the default resolution and twice it."""
    from cosseratbench.experiments import twist

    from cosserat_jax.contrib.cosseratbench import critical_drive

    exp = registry.load_experiment("twist")
    rod = twist.build(exp.values()["tension"]).rods[twist.LEVELS.index(1.0)]
    for n in _resolutions(exp.n_elements, single, doubled_only):
        t = time.perf_counter()
        r = critical_drive(rod, n, **{k: v for k, v in options.items() if k in ("bulk_ratio", "k")})
        row = {"experiment": "twist (tangent eigenvalue)", "solver": "cosserat-jax", "n_elements": n,
               "options": options, "outcome": "completed" if r["converged"] else "not converged",
               "metrics": {"critical_twist_error": abs(r["fraction"] - 1.0)}, "fraction": r["fraction"],
               "wall_time_s": time.perf_counter() - t}
        rows = [q for q in rows if (q["experiment"], q["n_elements"], q.get("options", {}))
                != (row["experiment"], n, options)]
        rows.append(row)
        print(f"twist by the tangent's eigenvalue, N = {n}: critical fraction {r['fraction']:.6f} "
              f"(error {abs(r['fraction'] - 1.0):.3g}, {row['wall_time_s']:.1f} s)", flush=True)
    return rows


if __name__ == "__main__":
    main()
