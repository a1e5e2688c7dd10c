"""The paper's canonical problems (Sections 8 and 10), each a function of its parameters.

Defaults follow Eqs. (89), (161), (162): ``L0 = 1 m``, ``H = W = 0.1 m``,
``mu* = 10 GPa``, ``nu* = 0.25``, ``k = 0.001``; the density (not given by the paper) is
7800 kg/m^3.
"""

import dataclasses

import jax.numpy as jnp
import numpy as np

from ._boundary import Boundary
from ._elastica import elastica, elastica_directors
from ._energy import Rod, make_rod
from ._geometry import straight_rod
from ._material import MooneyRivlin
from ._postprocess import (
    bending_stiffness,
    clamp_curvature,
    hourglass_indicator,
    nodal_stretches,
    section_angle,
)
from ._solution import RESULTS, StaticSolution
from ._static import solve_equilibrium
from ._validate import check_int_at_least, check_positive


def cantilever_boundary(reference, P, alpha_deg) -> Boundary:
    """The partial clamp of (156) in 3-D and the end force ``P (sin a e1 - cos a e3)``.

    Node 1: ``d0* = 0``; ``d1* . e2 = d1* . e3 = 0`` (``lambda_1`` free); ``d2* . e1 =
    d2* . e3 = 0`` (``lambda_2`` free).  Node N+1: the force, zero director couples.
    """
    a = np.deg2rad(alpha_deg)
    force = jnp.stack([P * jnp.sin(a), 0.0 * P, -P * jnp.cos(a)])
    return (
        Boundary.free(reference)
        .fix(0, "d0")
        .fix(0, "d1", [1, 2])
        .fix(0, "d2", [0, 2])
        .load(-1, "d0", force)
    )


def paper_rod(n_elements=32, slenderness=10.0, *, k=0.001, length=1.0, mu=1.0e10, nu=0.25,
              density=7800.0, inertia="paper") -> Rod:
    """Straight square-section rod of the paper: ``H = W = L0 / slenderness``."""
    check_int_at_least("elements", n_elements, 1)
    check_positive("slenderness", slenderness)
    H = length / slenderness
    ref = straight_rod(n_elements, length, H, H)
    return make_rod(ref, MooneyRivlin(mu, nu), k=k, inertia=inertia, density=density)


@dataclasses.dataclass(frozen=True)
class CantileverResult:
    """A cantilever state with the quantities of the CLI contract (SI units)."""

    rod: Rod
    boundary: Boundary
    solution: StaticSolution
    load: float
    procedure: str
    limit_load: float | None = None

    @property
    def tip(self):
        return np.asarray(self.solution.X[-1, 0])

    def to_json(self) -> dict:
        sol = self.solution
        X = sol.X
        eig = float(sol.min_eigenvalues[0])
        return {
            "tip": [float(v) for v in X[-1, 0]],
            "tip_angle": float(section_angle(X)[-1]),
            "kappa0": float(clamp_curvature(self.rod, X)),
            "stretch1_clamp": float(nodal_stretches(X)[0, 0]),
            "converged": bool(sol.converged),
            "iterations": int(sol.iterations),
            "residual": float(sol.residual),
            "stable": bool(eig > 0),
            "min_eigenvalue": eig,
            "hourglass": float(hourglass_indicator(X)),
            "limit_load": self.limit_load,
            "reason": sol.reason,
            "procedure": self.procedure,
            "load": self.load,
        }


def cantilever(
    n_elements: int = 32,
    load=0.01,
    angle_deg=90.0,
    *,
    slenderness=10.0,
    k=0.001,
    start: str = "zero",
    load_steps: int = 20,
    length=1.0,
    mu=1.0e10,
    nu=0.25,
) -> CantileverResult:
    """The cantilever of Section 10 under an end force at angle ``alpha`` (Fig. 6).

    Arguments:
        n_elements: N.
        load: ``P / (mu* A)`` (normalized force).
        angle_deg: ``alpha`` [deg] (90 vertical, 0 compression, 180 tension).
        slenderness: ``L0 / H`` (square section).
        k: hour-glass constant (121).
        start: ``"zero"`` -- adaptive continuation from zero load (branch I); or
            ``"elastica"`` -- the paper's procedure, Newton at the full load from the
            elastica centreline.
        load_steps: nominal increments for ``start="zero"``.
    """
    if start not in ("zero", "elastica"):
        raise ValueError(f"start must be 'zero' or 'elastica', got {start!r}")
    rod = paper_rod(n_elements, slenderness, k=k, length=length, mu=mu, nu=nu)
    A = rod.reference.area
    P = float(load) * float(mu) * float(A)
    boundary = cantilever_boundary(rod.reference, P, angle_deg)
    limit = None
    if start == "zero":
        sol, limit_factor = continue_with_stability(rod, boundary, 1.0, load_steps)
        if limit_factor is not None:
            limit = limit_factor * float(load)
    else:
        el = elastica(P, float(bending_stiffness(rod)), length, angle_deg, n_points=n_elements + 1)
        X0 = elastica_directors(el)
        sol = solve_equilibrium(rod, boundary, load=1.0, X0=X0, continuation=False, throw=False)
    return CantileverResult(rod, boundary, sol, float(load), start, limit)


def continue_with_stability(rod, boundary, target=1.0, steps=20, *, rtol=1e-6):
    """Natural continuation from zero load that stops where the path loses stability.

    The load factor is stepped in `steps` equal increments (each an adaptive
    `solve_equilibrium` from the previous state, one compilation for all).  When the lowest
    tangent eigenvalue changes sign between two accepted states -- a limit point or a
    bifurcation of the path -- the crossing is bracketed and bisected to `rtol` relative in
    the load factor, and the last stable state is returned with ``converged = False`` and
    `RESULTS.limit_point`.  When a Newton solve fails the same bisection locates the last
    load that can be reached.

    Returns:
        ``(solution, limit_factor)`` with ``limit_factor = None`` when the target was reached.
    """
    import equinox as eqx

    def solve(lam, X, lam0):
        return solve_equilibrium(rod, boundary, load=lam, X0=X, load_start=lam0, load_steps=1,
                                 throw=False)

    X, lam = rod.reference.nodes, 0.0
    prev = None
    for i in range(1, steps + 1):
        lam_i = target * i / steps
        sol = solve(lam_i, X, lam)
        ok = bool(sol.converged) and float(sol.min_eigenvalues[0]) > 0
        if ok:
            X, lam, prev = sol.X, lam_i, sol
            continue
        lo, hi, best = lam, lam_i, prev
        while hi - lo > rtol * abs(hi):
            mid = 0.5 * (lo + hi)
            s = solve(mid, X, lam)
            if bool(s.converged) and float(s.min_eigenvalues[0]) > 0:
                lo, best = mid, s
                X, lam = s.X, mid
            else:
                hi = mid
        if best is None:
            return sol, None
        limit_sol = eqx.tree_at(
            lambda q: (q.converged, q.result, q.target),
            best,
            (jnp.array(False), RESULTS.limit_point, jnp.asarray(target, jnp.float64)),
        )
        return limit_sol, 0.5 * (lo + hi)
    return prev, None


def uniaxial(n_elements=10, load=0.3, *, tension=True, k=0.001, slenderness=10.0):
    """Fig. 7: the cantilever under an axial end force ``P = load * E* A``.

    ``alpha = 180 deg`` in tension, ``0`` in compression.
    """
    rod = paper_rod(n_elements, slenderness, k=k)
    P = float(load) * float(rod.material.young) * float(rod.reference.area)
    boundary = cantilever_boundary(rod.reference, P, 180.0 if tension else 0.0)
    sol = solve_equilibrium(rod, boundary, load=1.0, load_steps=10, throw=False)
    return rod, boundary, sol
