"""The benchmark suite: one entry point that runs every benchmark and summarises them.

    python benchmarks/run.py [--quick] [--only NAME[,NAME...]]

Each benchmark runs in its own process (its compile caches and peak memory stay its own),
prints its own table and writes ``benchmarks/results/<name>.json``; this script then prints
a summary table of the headline numbers and writes ``results/suite.json`` (wall time and
exit code per benchmark, the machine).  ``--quick`` picks sizes that finish in minutes on
2 cores; the full suite takes about an hour there.
"""

import argparse
import json
import os
import platform
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
RESULTS = os.path.join(HERE, "results")

# name -> (full arguments, quick arguments)
SUITE = {
    "energy": (["bench_energy.py"], ["bench_energy.py"]),
    "static": (["bench_static.py", "8", "32", "64"], ["bench_static.py", "8", "32"]),
    "newton": (["bench_newton.py"], ["bench_newton.py", "--quick", "--max-dense", "64"]),
    "sweep": (["bench_sweep.py", "32", "256", "0.015"], ["bench_sweep.py", "32", "64", "0.015"]),
    "sweep_1024": (["bench_sweep.py", "32", "1024", "0.015", "--skip-fsolve", "--out", "sweep_1024"],
                   ["bench_sweep.py", "32", "128", "0.015", "--skip-fsolve", "--out", "sweep_1024"]),
    "sweep_sharded": (["bench_sweep.py", "32", "256", "0.015", "--devices", "4"],
                      ["bench_sweep.py", "32", "64", "0.015", "--devices", "4"]),
    "dynamics": (["bench_dynamics.py"], ["bench_dynamics.py", "--quick"]),
    "implicit": (["bench_implicit.py"], ["bench_implicit.py", "--quick"]),
    "gradient": (["bench_gradient.py", "32", "256"], ["bench_gradient.py", "32"]),
    "hourglass": (["hourglass_study.py"], ["hourglass_study.py", "--quick"]),
    "curved": (["bench_curved.py"], ["bench_curved.py", "8", "16"]),
    "spatial": (["spatial_study.py"], ["spatial_study.py", "--quick"]),
    "compile": (["bench_compile.py"], ["bench_compile.py", "--sizes", "4,8"]),
    "figures_fast": (["bench_figures.py"], ["bench_figures.py"]),
    "scale": (["bench_scale.py"], ["bench_scale.py", "--quick"]),
    "pyelastica": (["bench_pyelastica.py"], ["bench_pyelastica.py", "--repeat", "3"]),
    "latency": (["bench_latency.py", "--big"], ["bench_latency.py"]),
}


def _load(name):
    try:
        with open(os.path.join(RESULTS, name + ".json")) as fh:
            return json.load(fh)
    except (OSError, ValueError):
        return None


def headline() -> list[tuple[str, str]]:
    """(benchmark, headline) pairs read back from the results files."""
    rows = []
    if (r := _load("static")) is not None:
        for x in r["rows"]:
            rows.append(("static", f"N = {x['N']}: fsolve / ours = {x['ratio_fsolve_over_ours']:.1f}"))
    if (r := _load("newton")) is not None:
        for x in r["rows"]:
            if x["N"] in (32, 128, 2048, 16384):
                rows.append(("newton", f"N = {x['N']} {x['kind']}: {1e3 * x['iteration_s']:.2f} ms / iteration"))
        if r.get("structured_exponent_N_ge_512") is not None:
            rows.append(("newton", f"structured exponent (N >= 512): {r['structured_exponent_N_ge_512']:.2f}"))
    for name in ("sweep", "sweep_1024"):
        if (r := _load(name)) is not None:
            line = f"{r['cases']} cases N = {r['N']}: loop / vmapped = {r['loop_over_vmapped']:.2f}"
            if r.get("fsolve_over_vmapped") is not None:
                line += f", fsolve / vmapped = {r['fsolve_over_vmapped']:.2f}"
            rows.append((name, line))
    if (r := _load("sweep_devices4")) is not None:
        rows.append(("sweep_sharded", f"{r['cases']} cases on {r['devices']} devices: "
                                      f"one device / sharded = {r['one_device_over_sharded']:.2f}"))
    if (r := _load("compile")) is not None:
        for x in r["rows"]:
            rows.append(("compile", f"N = {x['elements']}: _solve compiles in {x['xla_compile_s']:.1f} s "
                                    f"(+ {x['trace_lower_s']:.1f} s tracing)"))
    if (r := _load("figures_fast")) is not None:
        rows.append(("figures_fast", f"figures --fast --jobs 1, empty cache: {r['wall_s']:.0f} s, "
                                     f"{r['xla_compile_s']:.0f} s of it compiling"))
        if "default_jobs" in r:
            rows.append(("figures_fast", f"figures --fast (default --jobs), empty cache: "
                                         f"{r['default_jobs']['wall_s']:.0f} s"))
    if (r := _load("scale")) is not None:
        fits = ", ".join(f"{k} {v:.2f}" for k, v in r["exponents"].items() if v is not None)
        rows.append(("scale", f"fitted exponents (N >= 1024): {fits}"))
    if (r := _load("pyelastica")) is not None:
        for x in r["rows"]:
            if x["ratio"] is not None:
                rows.append(("pyelastica", f"P/(mu* A) = {x['ours']['load']}: PyElastica / ours = {x['ratio']:.1f}"))
    if (r := _load("latency")) is not None:
        for name, x in r["rows"].items():
            rows.append(("latency", f"{name}: {x['empty']['wall_s']:.1f} s empty cache, {x['warm']['wall_s']:.1f} s warm"))
    if (r := _load("gradient")) is not None:
        for x in r["rows"]:
            rows.append(("gradient", f"N = {x['N']}: gradient / forward = {x['ratio']:.2f}"))
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--only", default=",".join(SUITE), help=f"comma-separated subset of {list(SUITE)}")
    a = ap.parse_args()
    names = [n.strip() for n in a.only.split(",") if n.strip()]
    unknown = [n for n in names if n not in SUITE]
    if unknown:
        ap.error(f"--only: unknown benchmark(s) {unknown}; choose from {list(SUITE)}")
    runs = []
    for name in names:
        args = SUITE[name][1 if a.quick else 0]
        print(f"\n=== {name}: python benchmarks/{' '.join(args)}", flush=True)
        t = time.perf_counter()
        rc = subprocess.call([sys.executable, os.path.join(HERE, args[0])] + args[1:])
        runs.append({"name": name, "args": args, "wall_s": time.perf_counter() - t, "exit_code": rc})
    print("\n=== summary")
    print(f"{'benchmark':<14} {'wall [s]':>9} {'exit':>5}")
    for r in runs:
        print(f"{r['name']:<14} {r['wall_s']:>9.1f} {r['exit_code']:>5}")
    for name, line in headline():
        print(f"  {name:<13} {line}")
    os.makedirs(RESULTS, exist_ok=True)
    with open(os.path.join(RESULTS, "suite.json"), "w") as fh:
        json.dump({"machine": platform.platform(), "cpus": os.cpu_count(), "quick": a.quick, "runs": runs}, fh, indent=2)
    sys.exit(max((r["exit_code"] for r in runs), default=0))


if __name__ == "__main__":
    main()
