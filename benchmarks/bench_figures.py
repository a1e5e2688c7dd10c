"""Wall time of `cosserat-jax figures --fast` from an empty compilation cache, per figure.

Runs the CLI in a subprocess with the persistent cache off (``COSSERAT_JAX_NO_CACHE=1``) and
JAX's compile log on, twice: with ``--jobs 1`` (the figures one after the other in one
process), split at the CLI's progress lines into per-figure wall time, XLA compilations and
the seconds they took; then as a user runs it (default ``--jobs``: one worker process per
core), for the wall time only (the workers' lines interleave); and last exactly as a user
runs it on a fresh machine: default ``--jobs`` with the CLI's persistent compilation cache
on, in an empty directory (the workers pass compiled programs on through it).  The issue's
target for ``--fast`` is one minute on 2 cores.

Usage: python benchmarks/bench_figures.py [--full] [--keep DIR] [--out results/figures_fast.json]
"""

import argparse
import json
import os
import platform
import re
import subprocess
import sys
import tempfile
import time

_PROGRESS = re.compile(r"^\[\s*([\d.]+) s\] (.*)$")
_COMPILE = re.compile(r"Finished XLA compilation of (\S+) in ([\d.eE+-]+) sec")


def run(full: bool, keep: str | None = None, jobs: int | None = 1, cache: bool = False):
    env = dict(os.environ, COSSERAT_JAX_NO_CACHE="1", JAX_LOG_COMPILES="1")
    with tempfile.TemporaryDirectory() as tmp, tempfile.TemporaryDirectory() as cache_home:
        if cache:  # the CLI's default cache, under an empty XDG_CACHE_HOME
            env.pop("COSSERAT_JAX_NO_CACHE")
            env.pop("JAX_COMPILATION_CACHE_DIR", None)
            env["XDG_CACHE_HOME"] = cache_home
        out = keep or tmp
        cmd = [sys.executable, "-m", "cosserat_jax.cli", "figures", "--out", out] + ([] if full else ["--fast"])
        cmd += [] if jobs is None else ["--jobs", str(jobs)]
        t = time.perf_counter()
        # one pipe for progress (stdout) and the compile log (stderr): the lines keep the
        # order they were written in, so each compilation falls in the stage that ran it
        proc = subprocess.run(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        wall = time.perf_counter() - t
    if proc.returncode != 0:
        raise SystemExit(f"figures failed ({proc.returncode}):\n{proc.stdout[-2000:]}")
    stages, compiles = [], []
    for line in proc.stdout.splitlines():
        m = _PROGRESS.match(line)
        if m and not m.group(2).startswith(" "):
            stages.append({"stage": m.group(2).split(":")[0], "start_s": float(m.group(1)),
                           "xla_compilations": 0, "xla_compile_s": 0.0})
            continue
        m = _COMPILE.search(line)
        if m:
            compiles.append((m.group(1), float(m.group(2))))
            if stages:
                stages[-1]["xla_compilations"] += 1
                stages[-1]["xla_compile_s"] += float(m.group(2))
    total = stages[-1]["start_s"] if stages else float("nan")  # the CLI's own clock
    for s, nxt in zip(stages, stages[1:]):
        s["wall_s"] = nxt["start_s"] - s["start_s"]
    stages = stages[:-1]  # the last mark is "wrote the figures"
    big = {}
    for name, sec in compiles:
        if sec > 0.5:
            b = big.setdefault(name, [0, 0.0])
            b[0] += 1
            b[1] += sec
    return {
        "command": ("XDG_CACHE_HOME=EMPTY_DIR" if cache else "COSSERAT_JAX_NO_CACHE=1")
                   + " cosserat-jax figures --out DIR" + ("" if full else " --fast")
                   + ("" if jobs is None else f" --jobs {jobs}"),
        "wall_s": wall,
        "cli_clock_s": total,
        "stages": stages,
        "xla_compilations": len(compiles),
        "xla_compile_s": sum(s for _, s in compiles),
        "programs_over_half_a_second": {k: {"count": v[0], "seconds": v[1]}
                                        for k, v in sorted(big.items(), key=lambda kv: -kv[1][1])},
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--full", action="store_true", help="the full run instead of --fast")
    ap.add_argument("--out", default=None)
    ap.add_argument("--keep", default=None, metavar="DIR", help="write the figures to DIR (kept)")
    a = ap.parse_args()
    name = "figures_full.json" if a.full else "figures_fast.json"
    out = a.out or os.path.join(os.path.dirname(__file__), "results", name)
    r = run(a.full, a.keep)
    par = run(a.full, None, jobs=None)
    fresh = run(a.full, None, jobs=None, cache=True)
    print(f"{'stage':<50} {'wall s':>8} {'compiles':>9} {'compile s':>10}")
    for s in r["stages"]:
        print(f"{s['stage'][:50]:<50} {s['wall_s']:>8.1f} {s['xla_compilations']:>9} {s['xla_compile_s']:>10.1f}")
    print(f"{'total (process, imports included)':<50} {r['wall_s']:>8.1f}")
    print(f"XLA compilations: {r['xla_compilations']}, {r['xla_compile_s']:.1f} s in all")
    print(f"{'program (> 0.5 s to compile)':<40} {'count':>6} {'seconds':>8}")
    for k, v in r["programs_over_half_a_second"].items():
        print(f"{k[:40]:<40} {v['count']:>6} {v['seconds']:>8.1f}")
    print(f"default --jobs (one worker per core): {par['wall_s']:.1f} s (process), "
          f"{par['cli_clock_s']:.1f} s (CLI's clock), {par['xla_compilations']} XLA compilations, "
          f"{par['xla_compile_s']:.1f} s compiling (summed over the workers)")
    print(f"as on a fresh machine (default --jobs, the CLI's persistent cache on and empty): "
          f"{fresh['wall_s']:.1f} s (process), {fresh['cli_clock_s']:.1f} s (CLI's clock), "
          f"{fresh['xla_compilations']} XLA compilations")
    r.update(machine=platform.processor() or platform.machine(), cpus=os.cpu_count(),
             default_jobs={k: par[k] for k in ("command", "wall_s", "cli_clock_s", "xla_compilations",
                                                "xla_compile_s", "programs_over_half_a_second")},
             fresh_machine={k: fresh[k] for k in ("command", "wall_s", "cli_clock_s", "xla_compilations",
                                                   "xla_compile_s")})
    with open(out, "w") as fh:
        json.dump(r, fh, indent=1)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
