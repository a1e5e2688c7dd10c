"""Fig. 12: the cantilever under a compressive end force, against the buckled elastica."""

import numpy as np

from .._elastica import elastica_directors, mode_solutions
from .._misc.search import bisect_predicate
from .._misc.validate import check_positive
from .._model.paper_values import PAPER_K, PAPER_SLENDERNESS
from .._model.rod import Rod
from .._postprocess import bending_stiffness
from .._solver.load_stepping import DirectSolve, LoadStepping
from .._static import solve_equilibrium
from ._cantilever import CantileverResult
from ._rod import cantilever_boundary, elastica_start, paper_rod


def euler_load(rod: Rod, length=None) -> float:
    """``Pcr = pi^2 E* I* / (4 L0^2)`` (164) [N]; ``L0`` the rod's reference length by default."""
    L0 = float(np.sum(np.asarray(rod.reference.elements.length))) if length is None else float(length)
    return float(np.pi**2 * bending_stiffness(rod) / (4 * L0**2))


def compressed_elastica_kappa0(q: float) -> float:
    """Exact clamp curvature ``kappa(0) L0`` of the buckled elastica (fixed-free, ``alpha = 0``)
    at ``q = P L0^2 / E*I*``: the first mode of the closed form (`mode_solutions`), where
    ``sqrt(q) = K(k)``, ``k = sin(theta_L / 2)`` and ``kappa(0) L0 = 2 k sqrt(q)``.  Zero
    below the Euler load ``q = pi^2 / 4``."""
    first = [k0 for j, _, k0 in mode_solutions(q, 0.0, max_mode=0) if j == 0]
    return float(first[0]) if first else 0.0


def critical_load_ratio(n_elements=32, slenderness=PAPER_SLENDERNESS, *, k=PAPER_K, rtol=1e-7) -> float:
    """Discrete critical load ``P / Pcr`` of the straight compressed cantilever: where the
    lowest tangent eigenvalue of the straight state crosses zero (`bisect_predicate` to
    `rtol`)."""
    rod = paper_rod(n_elements, slenderness, k=k)
    Pcr = euler_load(rod)
    b = cantilever_boundary(rod.reference, Pcr, 0.0)
    stepping = LoadStepping(steps=4)

    def stable(r):
        sol = solve_equilibrium(rod, b, load=r, stepping=stepping, throw=False)
        return float(sol.min_eigenvalues[0]) > 0

    lo, hi = 0.5, 1.5
    if not (stable(lo) and not stable(hi)):
        raise RuntimeError("critical load not bracketed in P/Pcr in [0.5, 1.5]")
    lo, hi = bisect_predicate(stable, lo, hi, rtol=rtol)
    return 0.5 * (lo + hi)


def buckling(n_elements=32, load_ratio=1.5, *, slenderness=PAPER_SLENDERNESS, k=PAPER_K) -> CantileverResult:
    """Fig. 12: the cantilever under a compressive end force ``P = load_ratio * Pcr``.

    The straight state is followed from zero load; when it is unstable (above the discrete
    critical load) the bent state is found by the paper's procedure: Newton started from the
    buckled elastica (exact clamp curvature from `compressed_elastica_kappa0`).  Close to the
    critical load, where the elastica guess is too far off, a documented imperfection is
    used instead: a lateral tip force ``2e-2 P`` continued from zero load, then Newton on
    the perfect problem from that state (``procedure = "imperfection"``).  Each state
    carries its (in-plane) stability.  The problem is posed in the planar kinematics (154):
    for the square section the bent states in 3-D form a continuous family (the plane of
    bending can turn about ``e3``), whose neutral mode would make the 3-D tangent singular.
    """
    check_positive("load_ratio", load_ratio)
    rod = paper_rod(n_elements, slenderness, k=k)
    Pcr = euler_load(rod)
    P = float(load_ratio) * Pcr
    b = cantilever_boundary(rod.reference, P, 0.0, planar=True)
    sol = solve_equilibrium(rod, b, load=1.0, stepping=LoadStepping(steps=4), throw=False)
    procedure = "straight"
    if bool(sol.converged) and float(sol.min_eigenvalues[0]) < 0:
        EI = float(bending_stiffness(rod))
        L0 = float(np.sum(np.asarray(rod.reference.elements.length)))
        q = P * L0**2 / EI
        k0 = compressed_elastica_kappa0(q)
        if k0 > 0:
            el = elastica_start(P, EI, L0, 0.0, n_elements + 1, kappa0_guess=k0 / L0)
            bent = solve_equilibrium(rod, b, load=1.0, X0=elastica_directors(el), stepping=DirectSolve(),
                                     throw=False)
            if bool(bent.converged):
                sol, procedure = bent, "elastica"
        if procedure == "straight":
            # imperfection: a lateral tip force eps P (eps = 2e-2) continued from zero load,
            # then eps reduced to 0 in steps, each a Newton solve from the previous state
            X, ok = None, True
            for eps in (2e-2, 1e-2, 5e-3, 2e-3, 1e-3, 0.0):
                bi = b.load(-1, "d0", np.array([eps * P, 0.0, 0.0]))
                imp = solve_equilibrium(rod, bi, load=1.0, X0=X,
                                        stepping=LoadStepping(steps=20) if X is None else DirectSolve(), throw=False)
                ok = ok and bool(imp.converged)
                X = imp.X
            if ok and float(imp.X[-1, 0, 0]) > 1e-6:
                sol, procedure = imp, "imperfection"
    return CantileverResult(rod, b, sol, float(load_ratio), procedure, None)
