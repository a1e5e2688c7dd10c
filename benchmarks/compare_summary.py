"""Compare two ``summary.json`` files of ``cosserat-jax figures`` number by number.

Each number is compared to the accuracy it is computed to: ``1e-12`` relative for what
direct solves give (numbers below ``1e-20`` in magnitude, e.g. round-off tip components, by
``1e-20`` absolute); the bracket tolerance ``1e-6`` (relative) for located limit loads, folds
and critical loads, and for quantities found by a scalar search (`--search-tol`);
iteration counts within one; booleans, strings and list lengths identical.

Usage: python benchmarks/compare_summary.py OLD.json NEW.json [--out results/summary_diff.json]
Exit status 0 when every number agrees, 1 otherwise (the differences are printed).
"""

import argparse
import json
import math
import sys

# keys whose numbers are located by a search to a bracket (relative tolerance 1e-6)
LOCATED = ("limit_load", "fold", "branch_one_limit_paper_k", "curled_fold_cosserat", "critical_ratio",
           "limit_points")
# keys whose numbers come from a scalar search on equilibrium solves (the element-wise
# constructions of Figs. 4-5 solve their couple to 1e-12 / 1e-13 of the residual)
SEARCHED = ("element-wise",)


def _tolerance(path: str) -> tuple[float, float, str]:
    if any(k in path for k in LOCATED):
        return 1e-6, 0.0, "located"
    if path.endswith("iterations"):
        return 0.0, 1.0, "iterations"
    if any(k in path for k in SEARCHED):
        return 1e-10, 1e-20, "searched"
    return 1e-12, 1e-20, "direct"


def compare(old, new, path="", out=None):
    out = [] if out is None else out
    if isinstance(old, dict) and isinstance(new, dict):
        if set(old) != set(new):
            out.append((path, "keys", sorted(set(old) ^ set(new))))
        for k in sorted(set(old) & set(new)):
            compare(old[k], new[k], f"{path}/{k}", out)
    elif isinstance(old, list) and isinstance(new, list):
        if len(old) != len(new):
            out.append((path, "length", (len(old), len(new))))
        for i, (a, b) in enumerate(zip(old, new)):
            compare(a, b, f"{path}[{i}]", out)
    elif isinstance(old, bool) or isinstance(new, bool) or isinstance(old, str) or old is None or new is None:
        if old != new:
            out.append((path, "value", (old, new)))
    elif isinstance(old, (int, float)) and isinstance(new, (int, float)):
        rtol, atol, kind = _tolerance(path)
        if math.isnan(old) or math.isnan(new):
            if not (math.isnan(old) and math.isnan(new)):
                out.append((path, kind, (old, new)))
        elif abs(new - old) > max(atol, rtol * abs(old)):
            out.append((path, kind, (old, new, abs(new - old) / max(abs(old), 1e-300))))
    else:
        out.append((path, "type", (type(old).__name__, type(new).__name__)))
    return out


def max_relative(old, new, path=""):
    """Largest relative difference per kind (direct, searched, located) over the numbers."""
    worst = {}

    def walk(a, b, p):
        if isinstance(a, dict) and isinstance(b, dict):
            for k in set(a) & set(b):
                walk(a[k], b[k], f"{p}/{k}")
        elif isinstance(a, list) and isinstance(b, list):
            for i, (x, y) in enumerate(zip(a, b)):
                walk(x, y, f"{p}[{i}]")
        elif (isinstance(a, (int, float)) and not isinstance(a, bool) and isinstance(b, (int, float))
              and not isinstance(b, bool) and not (math.isnan(a) or math.isnan(b))):
            kind = _tolerance(p)[2]
            if abs(a) > 1e-20:
                r = abs(b - a) / abs(a)
                if r > worst.get(kind, (0.0, ""))[0]:
                    worst[kind] = (r, p)

    walk(old, new, path)
    return worst


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("old")
    ap.add_argument("new")
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    old, new = (json.load(open(p)) for p in (a.old, a.new))
    diffs = compare(old, new)
    worst = max_relative(old, new)
    print(f"{'kind':>12} | {'largest relative difference':>28} | where")
    for kind, (r, p) in sorted(worst.items()):
        print(f"{kind:>12} | {r:28.3e} | {p}")
    for d in diffs:
        print("DIFFERS", *d)
    print(f"{len(diffs)} numbers outside their tolerance")
    if a.out:
        with open(a.out, "w") as fh:
            json.dump({"differences": [list(map(str, d)) for d in diffs],
                       "largest_relative": {k: {"value": r, "where": p} for k, (r, p) in worst.items()}}, fh, indent=2)
    return 0 if not diffs else 1


if __name__ == "__main__":
    sys.exit(main())
