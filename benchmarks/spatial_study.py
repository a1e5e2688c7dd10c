"""Issue 7 study: Greenhill's twisted rod and the helical spring (cosserat_jax.spatial).

* critical end twist / Greenhill's clamped value 8.9868 E I / (G J) at N = 8, 16, 32, 64
  (L = 1 m, 10 mm square section, end free to slide: no axial force);
* the buckled branch from the bifurcation (N = 16), followed down to 0.8 phi_greenhill;
* the spring's small-load compliance / Timoshenko's formula at N = 32, 64, 128
  (R = 0.1 m, pitch 0.05 m, 2 turns, 10 mm square wire) and its large-load response
  (dead force + fixed-axis moment, up to 1000 times the force of the deflection 1e-3 R,
  where the wire end has moved ~1 R and the load line has left the axis with it).

Usage: python benchmarks/spatial_study.py [--quick]
Writes results/spatial.json and results/spatial.png.
"""

import json
import pathlib
import sys
import time

import numpy as np

from cosserat_jax import paper as S
from cosserat_jax.figures.plotting import plot_rod_3d, plt

HERE = pathlib.Path(__file__).parent


def main():
    quick = "--quick" in sys.argv
    out = {"twist": [], "spring": []}
    for n in ((8, 16) if quick else (8, 16, 32, 64)):
        t = time.perf_counter()
        r = S.critical_twist(n)
        r.update(N=n, seconds=time.perf_counter() - t)
        out["twist"].append(r)
        print(f"twist N = {n:3d}: phi_c = {r['phi_c']:.6f} rad, / Greenhill = {r['ratio']:.6f} "
              f"({r['seconds']:.1f} s)", flush=True)
    t = time.perf_counter()
    pb = S.twisted_postbuckling(8 if quick else 16, 0.8)
    b = pb["buckled"]
    g = pb["problem"].phi_greenhill
    out["postbuckling"] = {
        "N": pb["problem"].rod.reference.n_elements, "bifurcation_ratio": pb["bifurcation"].lam / g,
        "phi_ratio": (b.lam / g).tolist(), "lateral_deflection": S.lateral_deflection(b.X).tolist(),
        "end_shortening": (1.0 - b.X[:, -1, 0, 2]).tolist(), "negative_eigenvalues":
        np.sum(b.eigenvalues < 0, axis=1).tolist(), "seconds": time.perf_counter() - t}
    print(f"buckled branch: {len(b.lam)} points from {pb['bifurcation'].lam / g:.4f} to {b.lam[-1] / g:.4f} "
          f"phi_greenhill, deflection up to {S.lateral_deflection(b.X)[-1]:.4f} m "
          f"({out['postbuckling']['seconds']:.1f} s)", flush=True)
    for n in ((32, 64) if quick else (32, 64, 128)):
        t = time.perf_counter()
        r = S.spring_stiffness_ratio(S.helical_spring(n))
        r.update(N=n, seconds=time.perf_counter() - t)
        out["spring"].append(r)
        print(f"spring N = {n:3d}: compliance / classical = {r['ratio']:.5f} ({r['seconds']:.1f} s)", flush=True)
    spring = S.helical_spring(64)
    factors = [1, 10, 100, 300, 1000] if not quick else [1, 100]
    resp = S.spring_response(spring, factors)
    resp["linear"] = [spring.compliance_classical * f for f in resp["force"]]
    out["spring_response"] = resp
    for f, d, lin in zip(resp["force"], resp["tip_axial_displacement"], resp["linear"]):
        print(f"  P = {f:9.3f} N: wire-end axial displacement {d:.6f} m (linear {lin:.6f} m)", flush=True)

    fig = plt.figure(figsize=(11, 4.5))
    a = fig.add_subplot(1, 3, 1)
    a.plot(out["postbuckling"]["lateral_deflection"], out["postbuckling"]["phi_ratio"])
    a.set_xlabel("largest distance from the axis [m]")
    a.set_ylabel(r"$\phi / \phi_{Greenhill}$")
    a.set_title("twisted rod: buckled branch (unstable)")
    ax = fig.add_subplot(1, 3, 2, projection="3d")
    plot_rod_3d(b.X[-1], 0.01, 0.01, ax=ax, frames=False)
    ax.set_title(rf"buckled at $\phi$ = {b.lam[-1] / g:.2f} $\phi_G$")
    c = fig.add_subplot(1, 3, 3)
    c.plot(resp["force"], resp["tip_axial_displacement"], "o-", label="cosserat-jax, N = 64")
    c.plot(resp["force"], resp["linear"], "--", label="classical (linear)")
    c.set_xlabel("P [N]")
    c.set_ylabel("axial displacement of the wire end [m]")
    c.legend()
    fig.tight_layout()
    (HERE / "results").mkdir(exist_ok=True)
    fig.savefig(HERE / "results" / "spatial.png", dpi=110)
    path = HERE / "results" / "spatial.json"
    path.write_text(json.dumps(out, indent=1))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
