"""The paper's canonical problems (Sections 8 and 10), each a function of its parameters.

Defaults follow Eqs. (89), (161), (162): ``L0 = 1 m``, ``H = W = 0.1 m``,
``mu* = 10 GPa``, ``nu* = 0.25``, ``k = 0.001``; the density (not given by the paper) is
7800 kg/m^3.
"""

import dataclasses
import functools
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._arrays import namespace
from ._boundary import Boundary
from ._elastica import elastica, elastica_directors
from ._elliptic import BeyondRange, branch_curves, centreline, curve_position, elastica_exact, mode_solutions
from ._energy import Rod, make_rod
from ._geometry import straight_rod
from ._material import MooneyRivlin
from ._padding import pad_problem
from ._postprocess import (
    bending_stiffness,
    clamp_curvature,
    hourglass_indicator,
    nodal_stretches,
    section_angle,
)
from ._solution import RESULTS, StaticSolution
from ._static import solve_equilibrium
from ._constants import HOURGLASS_CONTROL_K, torsion_function
from ._validate import check_int_at_least, check_positive


def _padded_state(rod: Rod, X):
    """A concrete state and its rod padded to the rod's size bucket (`pad_problem`): the
    jitted post-processing then compiles once per bucket, not per N (~1 s each).  The
    inert elements and held copies of the last node leave every quantity of the real
    nodes and elements unchanged (section couples, kinematics)."""
    padded, Xp, _ = pad_problem(rod, np.asarray(X))
    return padded, Xp


def _clamp_curvature_of(rod: Rod, X) -> float:
    """`clamp_curvature` of a concrete state (on its bucket's rod, `_padded_state`)."""
    return float(clamp_curvature(*_padded_state(rod, X)))


def _elastica_start(P, EI, length, angle_deg, n_points, kappa0_guess=None):
    """The elastica for a Newton start: in closed form (`elastica_exact`, no compilation),
    by shooting (`elastica`) at loads beyond the closed form's range."""
    try:
        return elastica_exact(P, EI, length, angle_deg, n_points=n_points, kappa0_guess=kappa0_guess)
    except BeyondRange:
        return elastica(P, EI, length, angle_deg, n_points=n_points, kappa0_guess=kappa0_guess)


def cantilever_boundary(reference, P, alpha_deg, *, planar: bool = False) -> Boundary:
    """The partial clamp of (156) in 3-D and the end force ``P (sin a e1 - cos a e3)``.

    Node 1: ``d0* = 0``; ``d1* . e2 = d1* . e3 = 0`` (``lambda_1`` free); ``d2* . e1 =
    d2* . e3 = 0`` (``lambda_2`` free).  Node N+1: the force, zero director couples.
    With ``planar=True`` every node is held in the planar kinematics (154) of the paper
    (``d0* . e2 = d1* . e2 = 0``, ``d2* || e2``): the 5(N+1) unknowns of Section 10.
    """
    a = np.deg2rad(alpha_deg)
    xp = namespace(P, alpha_deg)
    force = xp.stack([P * xp.sin(a), 0.0 * P, -P * xp.cos(a)])
    b = (
        Boundary.free(reference)
        .fix(0, "d0")
        .fix(0, "d1", [1, 2])
        .fix(0, "d2", [0, 2])
        .load(-1, "d0", force)
    )
    if planar:
        for node in range(1, reference.nodes.shape[0]):
            b = b.fix(node, "d0", [1]).fix(node, "d1", [1]).fix(node, "d2", [0, 2])
    return b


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
        X = np.asarray(sol.X)  # indexed here in NumPy: no per-shape dispatch compiles
        eig = float(np.asarray(sol.min_eigenvalues)[0])
        return {
            "tip": [float(v) for v in X[-1, 0]],
            "tip_angle": float(section_angle(X)[-1]),
            "kappa0": _clamp_curvature_of(self.rod, X),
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
    branch: str | None = None,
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
        branch: ``"II"`` or ``"III"`` (vertical force, Figs. 9-10): the state on that
            branch (`branch_segment`, the paper's end-moment protocol), solved from the
            nearest traced state; `start` is then ignored.  Below the branch's fold the
            result is not converged, with the reason.
    """
    if branch not in (None, "I", "II", "III"):
        raise ValueError(f"branch must be 'I', 'II' or 'III', got {branch!r}")
    if branch in ("II", "III"):
        return _cantilever_on_branch(n_elements, load, angle_deg, branch, slenderness, k, length, mu, nu)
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
        el = _elastica_start(P, float(bending_stiffness(rod)), length, angle_deg, n_elements + 1)
        X0 = elastica_directors(el)
        sol = solve_equilibrium(rod, boundary, load=1.0, X0=X0, continuation=False, throw=False)
    return CantileverResult(rod, boundary, sol, float(load), start, limit)


def _cantilever_on_branch(n_elements, load, angle_deg, branch, slenderness, k, length, mu, nu):
    if angle_deg != 90.0:
        raise ValueError("branches II and III are defined for the vertical force (angle 90)")
    if (length, mu, nu) != (1.0, 1.0e10, 0.25):
        raise ValueError("branches II and III are traced for the paper's rod (length 1, mu 1e10, nu 0.25)")
    rod = paper_rod(n_elements, slenderness, k=k)
    unit = float(rod.material.mu) * float(rod.reference.area)
    b = cantilever_boundary(rod.reference, unit, angle_deg)
    lam_seg, X_seg, _ = branch_segment(n_elements, branch, float(load), slenderness=slenderness, k=k)
    if lam_seg.size == 0:
        raise RuntimeError(f"branch {branch} could not be traced at N = {n_elements} (the end-moment "
                           "protocol did not complete)")
    if not lam_seg[0] * (1 - 1e-12) <= load <= lam_seg[-1] * (1 + 1e-12):
        # below the fold the branch does not exist: report the fold state, not converged
        sol = solve_equilibrium(rod, b, load=float(lam_seg[0]), X0=X_seg[0], continuation=False,
                                throw=False)
        sol = eqx.tree_at(lambda q: (q.converged, q.result, q.target), sol,
                          (jnp.array(False), RESULTS.limit_point, jnp.asarray(float(load), jnp.float64)))
        return CantileverResult(rod, b, sol, float(load),
                                f"branch {branch} exists only for P/(mu* A) >= {lam_seg[0]:.8g} (its fold)",
                                float(lam_seg[0]))
    i = int(np.clip(np.searchsorted(lam_seg, load, side="right") - 1, 0, lam_seg.size - 1))
    sol = solve_equilibrium(rod, b, load=float(load), X0=X_seg[i], load_start=float(lam_seg[i]),
                            load_steps=2, throw=False)
    return CantileverResult(rod, b, sol, float(load), f"branch {branch} (fold at P/(mu* A) = {lam_seg[0]:.8g})")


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


# ----------------------------------------------------------------------------- Figs. 4, 5

def _secant(f, x0, x1, tol, max_iter=80):
    """Root of an increasing scalar function with ``f(0) < 0``: bracket, then Illinois.

    Returns (x, f(x), converged).  A NaN (failed solve) shrinks the step towards the
    bracket's lower end.
    """
    lo, flo = 0.0, -np.inf
    hi, fhi = None, None
    x = x0
    for _ in range(max_iter):  # bracket the root by expanding from x0
        fx = f(x)
        if np.isnan(fx):
            x = 0.5 * (lo + x)
            continue
        if abs(fx) < tol:
            return x, fx, True
        if fx < 0:
            lo, flo = x, fx
            x = x1 if x < x1 else 2 * x
        else:
            hi, fhi = x, fx
            break
    if hi is None:
        return x, fx, False
    if not np.isfinite(flo):
        flo = f(lo)
    side = 0
    for _ in range(max_iter):  # Illinois (modified regula falsi)
        x = hi - fhi * (hi - lo) / (fhi - flo)
        fx = f(x)
        if np.isnan(fx):
            x = 0.5 * (lo + hi)
            fx = f(x)
        if abs(fx) < tol:
            return x, fx, True
        if fx < 0:
            lo, flo = x, fx
            if side == -1:
                fhi *= 0.5
            side = -1
        else:
            hi, fhi = x, fx
            if side == 1:
                flo *= 0.5
            side = 1
    return x, fx, abs(fx) < tol


def _single_element(slenderness, n_elements, length=1.0, k=0.001):
    """One element of length ``L0 / N`` of the paper's rod (``H = W = L0 / S``)."""
    H = length / slenderness
    ref = straight_rod(1, length / n_elements, H, H)
    return make_rod(ref, MooneyRivlin(), k=k)


@dataclasses.dataclass(frozen=True)
class RingTorsionResult:
    """Normalized moment/torque and strains of Figs. 4 and 5 (``eps_i = lambda_i - 1``)."""

    normalized: float
    eps1: float
    eps2: float
    eps3: float
    epsv: float
    closure_gap: float
    converged: bool
    solution: StaticSolution
    rod: Rod


def ring_element(n_elements: int, slenderness: float, *, k=0.001) -> RingTorsionResult:
    """Fig. 4, the paper's element-wise construction: one element under the couples (94).

    The element (length ``L0/N``) is posed in the frame of its chord, where (94) become dead
    couples ``+c e3`` on ``d1*_1`` and ``-c e3`` on ``d1*_2`` (``c = M / lambdabar_1``).  The
    library's Newton solver gives the equilibrium for each ``c``; a secant iteration on
    ``c`` makes the bending angle ``beta`` equal ``2 pi / N`` (102b).  The constraints
    (``d0*_1 = 0``, ``d0*_2`` on the ``e3`` axis, planar sections) remove rigid motions;
    their reactions vanish by symmetry.
    """
    check_int_at_least("elements", n_elements, 1)
    rod = _single_element(slenderness, n_elements, k=k)
    ref = rod.reference
    e3 = np.array([0.0, 0.0, 1.0])
    b = (Boundary.free(ref).fix(0, "d0").fix(1, "d0", [0, 1])
         .fix(0, "d1", [1]).fix(1, "d1", [1]).fix(0, "d2", [0, 2]).fix(1, "d2", [0, 2])
         .load(0, "d1", e3).load(1, "d1", -e3))
    target = 2 * np.pi / n_elements
    state = {"X": ref.nodes, "lam": 0.0, "sol": None}

    def beta_error(c):
        sol = solve_equilibrium(rod, b, load=c, X0=state["X"], load_start=state["lam"],
                                load_steps=4, throw=False)
        if not bool(sol.converged):
            return np.nan
        state.update(X=sol.X, lam=c, sol=sol)
        d1 = np.asarray(sol.X[0, 1])
        return 2 * np.arctan2(d1[2], d1[0]) - target

    E, I, L = float(rod.material.young), float(ref.height) ** 4 / 12, float(ref.elements.length[0])
    c0 = E * I * target / L  # linear estimate (98): M = V k1 beta
    c, err, ok = _secant(beta_error, 0.5 * c0, c0, 1e-13)
    sol = state["sol"]
    X = np.asarray(sol.X)
    dbar = 0.5 * (X[0, 1] + X[1, 1])
    lbar1 = float(np.linalg.norm(dbar))
    M = c * lbar1
    H = float(ref.height)
    Mbar = 6 * 1.0 * M / (E * H**4 * np.pi)  # (103) with L0 = 1, W = H
    lam3 = float(np.linalg.norm(X[1, 0] - X[0, 0])) / L
    J = float(rod_kinematics_J(rod, sol.X))
    # N identical elements with chord lam3 L and turning angle beta close by construction
    beta = 2 * np.arctan2(X[0, 1, 2], X[0, 1, 0])
    chords = np.exp(1j * beta * np.arange(n_elements)).sum() * lam3 * L
    return RingTorsionResult(Mbar, float(np.linalg.norm(X[0, 1])) - 1, float(np.linalg.norm(X[0, 2])) - 1,
                             lam3 - 1, J - 1, float(abs(chords)), bool(ok), sol, rod)


def rod_kinematics_J(rod: Rod, X):
    """Mean element ``J`` (the element-wise constructions are uniform)."""
    from ._kinematics import rod_kinematics

    padded, Xp = _padded_state(rod, X)
    return np.mean(np.asarray(rod_kinematics(Xp, padded.reference).J)[: rod.n_elements])


def torsion_element(n_elements: int, slenderness: float, *, k=0.001) -> RingTorsionResult:
    """Fig. 5, the element-wise construction: one element under the couples (110).

    Posed in the bisector frame ``(e1', e2')`` of (107), (110) are dead couples of size
    ``c = T / (2 lambdabar)``.  The directions of the four section vectors are held at the
    kinematics (106) (``d1*, d2*`` turned by ``-gamma/2`` at node 1 and ``+gamma/2`` at node
    2, ``gamma = 2 pi / N``), their lengths free; ``c`` is found by a bracketed secant
    iteration so that the reactions of those direction constraints vanish, i.e. the dead
    couples (110) alone hold the element in the twisted state.
    """
    check_int_at_least("elements", n_elements, 1)
    rod = _single_element(slenderness, n_elements, k=k)
    ref = rod.reference
    g = 2 * np.pi / n_elements

    def frame(phi):
        c_, s_ = np.cos(phi), np.sin(phi)
        return np.array([[c_, s_, 0.0], [-s_, c_, 0.0], [0.0, 0.0, 1.0]])

    A, B = frame(-g / 2), frame(g / 2)
    e1, e2 = np.eye(3)[0], np.eye(3)[1]
    b = Boundary.free(ref).fix(0, "d0").fix(1, "d0", [0, 1])
    for node, R in ((0, A), (1, B)):
        b = (b.with_frame(node, "d1", R).fix(node, "d1", [1, 2], 0.0, ramp=False)
             .with_frame(node, "d2", R).fix(node, "d2", [0, 2], 0.0, ramp=False))
    b = b.load(0, "d1", -e2).load(0, "d2", e1).load(1, "d1", e2).load(1, "d2", -e1)
    X0 = np.array(ref.nodes)
    X0[0, 1], X0[0, 2], X0[1, 1], X0[1, 2] = A[0], A[1], B[0], B[1]
    from ._energy import internal_forces

    mu = float(rod.material.mu)
    H, L = float(ref.height), float(ref.elements.length[0])
    gfun = float(torsion_function(1.0))
    scale = mu * H**4 / L  # torque scale [N m]
    state = {"X": X0, "lam": 0.0, "sol": None}

    def reaction(c):
        sol = solve_equilibrium(rod, b, load=c, X0=state["X"], load_start=state["lam"],
                                load_steps=1, throw=False)
        if not bool(sol.converged):
            return np.nan
        state.update(X=sol.X, lam=c, sol=sol)
        f = np.asarray(internal_forces(rod, sol.X))[0, 1] - c * np.asarray(b.loads[0, 1])
        return float(A[1] @ f) / scale

    sign = -1.0 if reaction(0.0) > 0 else 1.0
    c0 = 0.5 * mu * H**4 * gfun / 3 / L * g  # (113): T = V k3 gamma, c = T / 2
    c, err, ok = _secant(lambda c: sign * reaction(c), 0.5 * c0, c0, 1e-12)
    sol = state["sol"]
    X = np.asarray(sol.X)
    lbar = float(np.linalg.norm(0.5 * (X[0, 1] + X[1, 1])))
    T = 2 * c * lbar
    Tbar = T / (2 * mu * H**4 * gfun * np.pi / 3.0)  # (118), L0 = 1
    lam3 = float(np.linalg.norm(X[1, 0] - X[0, 0])) / L
    J = float(rod_kinematics_J(rod, sol.X))
    return RingTorsionResult(Tbar, float(np.linalg.norm(X[0, 1])) - 1, float(np.linalg.norm(X[0, 2])) - 1,
                             lam3 - 1, J - 1, 0.0, bool(ok), sol, rod)


def _chain(n_elements, slenderness, axis, k=0.001, load_steps=16):
    rod = paper_rod(n_elements, slenderness, k=k)
    ref = rod.reference
    omega = 2 * np.pi * np.asarray(axis, float)
    b = (Boundary.free(ref).fix(0, "d0").fix(0, "d1", [1, 2]).fix(0, "d2", [0, 2])
         .rotate(-1, omega).fix(-1, "d1", [1, 2]).fix(-1, "d2", [0, 2]))
    if axis[2] == 1.0:
        b = b.fix(-1, "d0", [0, 1])
    sol = solve_equilibrium(rod, b, load=1.0, load_steps=load_steps, throw=False)
    return rod, b, sol


def ring_chain(n_elements: int, slenderness: float, *, k=0.001) -> RingTorsionResult:
    """Fig. 4 for the connected chain: N elements, the end section turned by ``2 pi`` about
    ``e2`` with free section stretches, so the end couples carry only a moment (75).

    The chain deforms uniformly and closes into a ring; `closure_gap` is
    ``|d0*_{N+1} - d0*_1| / L0``.
    """
    from ._postprocess import section_couples, section_moments

    rod, b, sol = _chain(n_elements, slenderness, (0.0, 1.0, 0.0), k)
    X = sol.X
    padded, Xp = _padded_state(rod, X)
    m = np.asarray(section_moments(Xp, section_couples(padded, Xp)))[: n_elements + 1]
    E, H = float(rod.material.young), float(rod.reference.height)
    Mbar = 6 * abs(float(m[-1, 1])) / (E * H**4 * np.pi)
    Xn = np.asarray(X)
    L = 1.0 / n_elements
    lam3 = np.linalg.norm(Xn[1:, 0] - Xn[:-1, 0], axis=1) / L
    return RingTorsionResult(Mbar, float(np.mean(np.linalg.norm(Xn[:, 1], axis=1))) - 1,
                             float(np.mean(np.linalg.norm(Xn[:, 2], axis=1))) - 1,
                             float(np.mean(lam3)) - 1, float(rod_kinematics_J(rod, X)) - 1,
                             float(np.linalg.norm(Xn[-1, 0] - Xn[0, 0])), bool(sol.converged), sol, rod)


def torsion_chain(n_elements: int, slenderness: float, *, k=0.001) -> RingTorsionResult:
    """Fig. 5 for the connected chain: the end section turned by ``2 pi`` about ``e3`` with
    free section stretches (pure end torque), end centroid on the axis."""
    from ._postprocess import section_couples, section_moments

    rod, b, sol = _chain(n_elements, slenderness, (0.0, 0.0, 1.0), k)
    X = sol.X
    padded, Xp = _padded_state(rod, X)
    m = np.asarray(section_moments(Xp, section_couples(padded, Xp)))[: n_elements + 1]
    mu, H = float(rod.material.mu), float(rod.reference.height)
    Tbar = abs(float(m[-1, 2])) / (2 * mu * H**4 * float(torsion_function(1.0)) * np.pi / 3.0)
    Xn = np.asarray(X)
    L = 1.0 / n_elements
    lam3 = np.linalg.norm(Xn[1:, 0] - Xn[:-1, 0], axis=1) / L
    return RingTorsionResult(Tbar, float(np.mean(np.linalg.norm(Xn[:, 1], axis=1))) - 1,
                             float(np.mean(np.linalg.norm(Xn[:, 2], axis=1))) - 1,
                             float(np.mean(lam3)) - 1, float(rod_kinematics_J(rod, X)) - 1,
                             0.0, bool(sol.converged), sol, rod)


# ----------------------------------------------------------------------------- Fig. 12

def euler_load(rod: Rod, length=1.0):
    """``Pcr = pi^2 E* I* / (4 L0^2)`` (164) [N]."""
    return float(np.pi**2 * bending_stiffness(rod) / (4 * length**2))


def _agm(a, b):
    for _ in range(60):
        a, b = 0.5 * (a + b), np.sqrt(a * b)
    return a


def compressed_elastica_kappa0(q: float) -> float:
    """Exact clamp curvature ``kappa(0) L0`` of the buckled elastica (fixed-free, ``alpha=0``).

    ``sqrt(q) = K(k)`` with ``k = sin(theta_L / 2)`` and ``kappa(0) L0 = 2 k sqrt(q)``
    (``theta'^2 = 2 q (cos theta - cos theta_L)``); ``K`` by the arithmetic-geometric mean.
    Zero below the Euler load ``q = pi^2 / 4``.
    """
    if q <= np.pi**2 / 4:
        return 0.0
    K = lambda k: np.pi / (2 * _agm(1.0, np.sqrt(1 - k * k)))
    lo, hi = 0.0, 1.0 - 1e-16
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if K(mid) < np.sqrt(q):
            lo = mid
        else:
            hi = mid
    return 2 * 0.5 * (lo + hi) * np.sqrt(q)


def critical_load_ratio(n_elements=32, slenderness=10.0, *, k=0.001, rtol=1e-7) -> float:
    """Discrete critical load ``P / Pcr`` of the straight compressed cantilever: where the
    lowest tangent eigenvalue of the straight state crosses zero (bisection to `rtol`)."""
    rod = paper_rod(n_elements, slenderness, k=k)
    Pcr = euler_load(rod)
    b = cantilever_boundary(rod.reference, Pcr, 0.0)

    def lowest(r):
        sol = solve_equilibrium(rod, b, load=r, load_steps=4, throw=False)
        return float(sol.min_eigenvalues[0])

    lo, hi = 0.5, 1.5
    if not (lowest(lo) > 0 > lowest(hi)):
        raise RuntimeError("critical load not bracketed in P/Pcr in [0.5, 1.5]")
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        if lowest(mid) > 0:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def buckling(n_elements=32, load_ratio=1.5, *, slenderness=10.0, k=0.001) -> CantileverResult:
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
    sol = solve_equilibrium(rod, b, load=1.0, load_steps=4, throw=False)
    procedure = "straight"
    if bool(sol.converged) and float(sol.min_eigenvalues[0]) < 0:
        EI = float(bending_stiffness(rod))
        q = P / EI
        k0 = compressed_elastica_kappa0(q)
        if k0 > 0:
            el = _elastica_start(P, EI, 1.0, 0.0, n_elements + 1, kappa0_guess=k0)
            bent = solve_equilibrium(rod, b, load=1.0, X0=elastica_directors(el),
                                     continuation=False, throw=False)
            if bool(bent.converged):
                sol, procedure = bent, "elastica"
        if procedure == "straight":
            # imperfection: a lateral tip force eps P (eps = 2e-2) continued from zero load,
            # then eps reduced to 0 in steps, each a Newton solve from the previous state
            X, ok = None, True
            for eps in (2e-2, 1e-2, 5e-3, 2e-3, 1e-3, 0.0):
                bi = b.load(-1, "d0", jnp.array([eps * P, 0.0, 0.0]))
                imp = solve_equilibrium(rod, bi, load=1.0, X0=X, continuation=X is None,
                                        load_steps=20, throw=False)
                ok = ok and bool(imp.converged)
                X = imp.X
            if ok and float(imp.X[-1, 0, 0]) > 1e-6:
                sol, procedure = imp, "imperfection"
    return CantileverResult(rod, b, sol, float(load_ratio), procedure, None)


# ----------------------------------------------------------------------------- Figs. 8, 11

def branch_one(n_elements=32, loads=(0.001, 0.005, 0.01, 0.02, 0.05), *, angle_deg=90.0,
               slenderness=10.0, k=0.001, steps=8, rtol=1e-6):
    """Branch I by continuation from zero load through the given ``P / (mu* A)`` values.

    Each load is reached from the previous state (adaptive, `steps` nominal increments);
    the stability of every state is checked, and the first loss of stability is bracketed
    to `rtol` relative in load (a stable state below, none above): by probes from below
    along the secant of the squared lowest eigenvalue (`_fold_estimate`), with bisection
    as the safeguard.

    Returns:
        ``(states, limit_load)``: `states` maps each load below the limit to its
        `CantileverResult`; `limit_load` is ``None`` when all loads were reached.
    """
    rod = paper_rod(n_elements, slenderness, k=k)
    unit = float(rod.material.mu) * float(rod.reference.area)  # P for P/(mu* A) = 1
    b = cantilever_boundary(rod.reference, unit, angle_deg)

    def solve(p, X, p0, n_steps=steps, min_increment=1e-7):
        return solve_equilibrium(rod, b, load=p, X0=X, load_start=p0, load_steps=n_steps,
                                 min_increment=min_increment, throw=False)

    def good(s):
        return bool(s.converged) and float(s.min_eigenvalues[0]) > 0

    states, X, p_prev = {}, rod.reference.nodes, 0.0
    stable = []  # (load, lowest tangent eigenvalue) of the stable states reached
    for p in sorted(loads):
        s = solve(p, X, p_prev)
        if good(s):
            states[p] = CantileverResult(rod, b, s, p, "zero")
            X, p_prev = s.X, p
            stable.append((p, float(s.min_eigenvalues[0])))
            continue
        lo, hi = p_prev, p
        # the bracket's solves step no further than the continuation's nominal increment:
        # as the bracket shrinks they take one or two steps, not `steps`
        increment = (p - p_prev) / steps
        reach = math.inf  # the model's last predicted distance from `lo` to the fold
        while hi - lo > rtol * hi:
            tol = rtol * hi
            est = _fold_estimate(stable, 4.0 * tol)
            # A failed probe costs ~15 successful ones (below): the model's probes approach
            # the fold from below, 80 % of the predicted distance at a time, and a last
            # probe just above `lo` closes the bracket.  The secant of lambda^2 overshoots
            # (lambda^2 is concave in the load here); where the model fails or does not
            # halve its predicted distance per step, the bracket is bisected.
            if est is None or not lo < est < hi or est - lo > 0.5 * reach:
                x, reach = 0.5 * (lo + hi), math.inf
            elif est - lo > tol:
                x, reach = lo + 0.8 * (est - lo), est - lo
            else:
                x, reach = lo + 0.9 * tol, est - lo
            # Above the limit load there is no state to reach: the adaptive stepping halves
            # its increment until `min_increment` before it gives up, ~200 Newton iterations
            # at 1e-2 (~700 at 1e-7; a successful probe takes ~5); 1e-2 gives the same limit
            # loads as 1e-7 (N = 2..32, `figures` Fig. 11) at a third of the cost.
            sm = solve(x, X, lo, max(1, math.ceil((x - lo) / increment - 1e-9)), 1e-2)
            if good(sm):
                lo, X = x, sm.X
                stable.append((x, float(sm.min_eigenvalues[0])))
            else:
                hi = x
        return states, 0.5 * (lo + hi)
    return states, None


def _fold_estimate(stable, spacing):
    """The load where the lowest tangent eigenvalue of the branch's stable states reaches
    zero, extrapolated from the last state and the latest one at least `spacing` below it.

    At a fold (limit point) of a load-controlled branch the lowest eigenvalue vanishes like
    ``sqrt(P_c - P)``: its square is linear in the load near ``P_c``, so the secant of
    ``lambda^2`` converges on the fold.  ``None`` without two such states or where
    ``lambda`` does not decrease (no fold in sight).
    """
    if not stable:
        return None
    p2, l2 = stable[-1]
    earlier = [(p, lam) for p, lam in stable[:-1] if p <= p2 - spacing]
    if not earlier:
        return None
    p1, l1 = earlier[-1]
    if not l1 > l2 > 0:
        return None
    return p2 + l2 * l2 * (p2 - p1) / (l1 * l1 - l2 * l2)


def fig8_table(n_elements=32, loads=(0.001, 0.005, 0.01, 0.02, 0.05), *, k=0.001, rtol=1e-6):
    """Fig. 8 as a table: for each ``P / (mu* A)`` the branch-I state (continuation from
    zero; a limit point below the load is reported instead of a state), the paper's
    procedure (Newton from the elastica) and the elastica.  Rows of plain numbers."""
    states, limit = branch_one(n_elements, loads, k=k, rtol=rtol)
    rows = []
    for p in loads:
        paper = cantilever(n_elements, p, 90.0, k=k, start="elastica")
        rod = paper.rod
        el = _elastica_start(p * float(rod.material.mu) * float(rod.reference.area),
                             float(bending_stiffness(rod)), 1.0, 90.0, 101)
        zero = states.get(p)
        rows.append({
            "load": p,
            "zero": zero.to_json() if zero is not None else {"limit_load": limit},
            "elastica_start": paper.to_json(),
            "elastica": {"tip": [float(v) for v in el.tip], "tip_angle": float(el.tip_angle),
                         "kappa0": float(el.kappa0)},
            "centerline_zero": None if zero is None else np.asarray(zero.solution.X[:, 0]).tolist(),
            "centerline_elastica_start": np.asarray(paper.solution.X[:, 0]).tolist(),
        })
    return rows, limit


def fig11_table(n_values=(2, 4, 8, 16, 32, 64), loads=(0.001, 0.01), *, k=0.001, top=0.05,
                rtol=1e-6):
    """Fig. 11(a, b): tip position against N at the given ``P / (mu* A)``, each with the
    procedure that produced it (branch-I continuation when reachable, else Newton from the
    elastica) and its stability; plus the branch-I limit load per N (continuation to `top`)."""
    rows = []
    for n in n_values:
        states, limit = branch_one(n, tuple(loads) + (top,), k=k, rtol=rtol)
        entry = {"elements": n, "limit_load": limit, "states": {}}
        for p in loads:
            res = states.get(p)
            if res is None:
                res = cantilever(n, p, 90.0, k=k, start="elastica")
            j = res.to_json()
            entry["states"][str(p)] = {"tip": j["tip"], "procedure": res.procedure,
                                       "stable": j["stable"], "converged": j["converged"]}
        rows.append(entry)
    return rows


# ----------------------------------------------------------------------------- sweeps


def cantilever_sweep(n_elements=32, loads=(0.001, 0.01, 0.05), angle_deg=90.0, *, branch="I",
                     slenderness=10.0, k=0.001, load_steps=2) -> dict:
    """Equilibria of the cantilever at several ``P / (mu* A)`` on one branch (CLI ``sweep``).

    Branch I is traced by pseudo-arclength continuation from zero load up to the largest load
    or its first limit point (fold).  Branches II and III (vertical force) are the two sides
    of the curled curve through the fold near ``P/(mu* A) = 0.022`` (Figs. 9-10), reached by
    the paper's end-moment protocol (`branch_segment`).  Every requested load on the traced stretch is then solved
    in one vmapped call, each from the nearest path state on its side; loads where the branch
    does not exist have ``converged`` False and ``None`` entries.

    Returns:
        JSON-ready arrays ``{"load", "tip", "kappa0", "converged", "stable", "hourglass",
        "limit_points", "branch", "gap", "touching"}`` (``gap``/``touching``: `self_contact`).
    """
    if branch not in ("I", "II", "III"):
        raise ValueError(f"branch must be 'I', 'II' or 'III', got {branch!r}")
    if branch != "I" and angle_deg != 90.0:
        raise ValueError("branches II and III are defined for the vertical force (--angle 90)")
    loads = np.asarray(sorted(float(p) for p in loads))
    if loads.size == 0 or np.any(loads <= 0) or not np.all(np.isfinite(loads)):
        raise ValueError("loads must be finite and > 0")
    rod = paper_rod(n_elements, slenderness, k=k)
    unit = float(rod.material.mu) * float(rod.reference.area)
    b = cantilever_boundary(rod.reference, unit, angle_deg)
    lam_seg, X_seg, limits = branch_segment(n_elements, branch, float(loads[-1]), angle_deg=angle_deg,
                                            slenderness=slenderness, k=k)
    return _sweep_rows(rod, b, loads, branch, limits, lam_seg, X_seg, load_steps)


def branch_segment(n_elements=32, branch="I", top=0.05, *, angle_deg=90.0, slenderness=10.0, k=0.001):
    """States along one branch of the cantilever, in increasing load up to `top`.

    Branch I: pseudo-arclength continuation from zero load to `top` or its first fold.
    Branches II, III (vertical force): the curled curve of `cosserat_curled_branch`
    (the paper's end-moment protocol at ``max(top, 0.05)``) split at its fold; II is the side
    whose clamp curvature has the sense of branch I (``kappa0 > 0``), III the other.

    Returns:
        ``(lam (n,), X (n, N+1, 3, 3), limit_points)``, ``lam`` in ``P/(mu* A)`` and
        increasing; empty arrays when the branch could not be traced.
    """
    from ._continuation import continue_load

    if branch not in ("I", "II", "III"):
        raise ValueError(f"branch must be 'I', 'II' or 'III', got {branch!r}")
    rod = paper_rod(n_elements, slenderness, k=k)
    unit = float(rod.material.mu) * float(rod.reference.area)
    b = cantilever_boundary(rod.reference, unit, angle_deg)
    if branch == "I":
        return _up_to_first_fold(continue_load(rod, b, lam_stop=top, lam_scale=top, ds=0.02,
                                               stop_at_first_fold=True))
    lp, _ = cosserat_curled_branch(n_elements, max(top, 0.05), slenderness=slenderness, k=k)
    sides = curled_sides(lp)
    if sides is None:
        return np.zeros(0), np.zeros((0,) + rod.reference.nodes.shape), []
    return sides[branch] + (lp.limit_points[:1],)


def _up_to_first_fold(lp):
    """``(lam, X, limit_points)`` of a branch-I `LoadPath` up to its first fold (all of it
    without one)."""
    end = lp.path.folds[0].index + 1 if lp.limit_points else len(lp.lam)
    return lp.lam[:end], lp.X[:end], lp.limit_points


def curled_sides(lp):
    """Split a `cosserat_curled_branch` path at its fold: ``{"II": (lam, X), "III": (lam,
    X)}``, each in increasing load from the fold; II is the side whose clamp curvature has
    the sense of branch I (``kappa0 > 0``), III the other.  None without a fold."""
    if lp is None or not lp.path.folds:
        return None
    i = lp.path.folds[0].index + 1
    sides = [(lp.lam[:i][::-1], lp.X[:i][::-1], lp.kappa0[0]), (lp.lam[i:], lp.X[i:], lp.kappa0[-1])]
    out = {}
    for lam, X, k0 in sides:
        out["II" if k0 > 0 else "III"] = (lam, X)
    return out if len(out) == 2 else None


def _sweep_rows(rod, b, loads, branch, limits, lam_seg, X_seg, load_steps):
    """Solve `loads` from the states of a path stretch with increasing ``lam_seg``."""
    import jax

    from ._continuation import planar_stability
    from ._postprocess import self_contact

    n = loads.size
    out = {"load": loads.tolist(), "branch": branch, "limit_points": [float(v) for v in limits],
           "tip": [None] * n, "kappa0": [None] * n, "converged": [False] * n, "stable": [False] * n,
           "hourglass": [None] * n, "gap": [None] * n, "touching": [None] * n,
           "stable_in_plane": [False] * n}
    on, sols = solve_on_segment(rod, b, loads, lam_seg, X_seg, load_steps)
    if sols is None:
        return out
    k0 = np.asarray(jax.vmap(lambda x: clamp_curvature(rod, x))(sols.X))
    hg = np.asarray(jax.vmap(hourglass_indicator)(sols.X))
    touch, gap = (np.asarray(a) for a in jax.vmap(lambda x: self_contact(rod, x))(sols.X))
    for j, i in enumerate(np.flatnonzero(on)):
        ok = bool(sols.converged[j])
        out["converged"][i] = ok
        if ok:
            out["tip"][i] = [float(v) for v in sols.X[j, -1, 0]]
            out["kappa0"][i] = float(k0[j])
            out["stable"][i] = bool(sols.min_eigenvalues[j, 0] > 0)
            out["hourglass"][i] = float(hg[j])
            out["gap"][i] = float(gap[j])
            out["touching"][i] = bool(touch[j])
            st = planar_stability(rod, b, sols.X[j], loads[i])
            out["stable_in_plane"][i] = st["unstable_in_plane"] == 0
    return out


def solve_on_segment(rod, b, loads, lam_seg, X_seg, load_steps=2):
    """Solve the loads that lie on a traced path stretch (``lam_seg`` increasing, states
    ``X_seg``), each from the nearest path state below it, in one batched call.

    Returns:
        ``(on, solutions)``: the mask of `loads` on the stretch and the batched
        `StaticSolution` of those (None when no load is on it).
    """
    from ._continuation import SMALL_BATCH, _padded, solve_batch

    loads = np.asarray(loads, float)
    if lam_seg.size == 0:
        return np.zeros(loads.shape, bool), None
    on = (loads >= lam_seg[0] * (1 - 1e-12)) & (loads <= lam_seg[-1] * (1 + 1e-12))
    if not on.any():
        return on, None
    start = np.clip(np.searchsorted(lam_seg, loads[on], side="right") - 1, 0, lam_seg.size - 1)
    # a sweep of more than SMALL_BATCH loads is one mapped program: padded to all the loads
    # (copies of the last case), every stretch of it runs the same one, however many of the
    # loads lie on it (smaller batches run case by case through the shared single solve,
    # where padding would only add solves)
    m = start.size
    start = _padded(start, loads.size if loads.size > SMALL_BATCH else m)
    sols = solve_batch(rod, b, _padded(loads[on], start.size), X0=np.asarray(X_seg)[start],
                       load_start=np.asarray(lam_seg)[start], load_steps=load_steps)
    return on, (sols if start.size == m else jax.tree_util.tree_map(lambda a: a[:m], sols))


def elastica_branches(q_top, alpha_deg=90.0, *, k_max=40.0, max_points=400):
    """The elastica's equilibrium curves in ``(kappa0 L0, q = P L0^2/E*I*)`` up to `q_top`:
    branch I by continuation from zero load, and every other branch through a root of the
    shooting residual at `q_top`, continued downwards (through its fold, if it has one) and
    back up to `q_top`.  Returns ``{"I": Path, "curled": [Path, ...]}`` (`Path` of
    `pseudo_arclength`, ``u = [kappa0 L0]``, ``lam = q``)."""
    from ._continuation import pseudo_arclength
    from ._elastica import elastica_roots, end_moment_residual

    alpha = jnp.deg2rad(jnp.asarray(alpha_deg, jnp.float64))
    scale = float(q_top)
    one = pseudo_arclength(end_moment_residual, jnp.zeros(1), 0.0, alpha, lam_stop=q_top,
                           lam_scale=scale, ds=0.05, ds_max=0.1, max_points=max_points)
    k_one = float(one.u[-1, 0]) if one.completed else None
    curled = []
    for k0 in elastica_roots(q_top, alpha_deg, k_max=k_max):
        if k_one is not None and abs(k0 - k_one) < 1e-6 * max(1.0, abs(k0)):
            continue
        if any(np.min(np.abs(p.u[:, 0] - k0)) < 1e-6 * max(1.0, abs(k0)) for p in curled):
            continue  # already on a traced curve
        curled.append(pseudo_arclength(end_moment_residual, jnp.array([k0]), q_top, alpha,
                                       lam_stop=q_top * (1 + 1e-9), direction=-1.0, lam_scale=scale,
                                       ds=0.05, ds_max=0.1, max_points=max_points))
    return {"I": one, "curled": curled}


def curled_by_moment(n_elements=32, top=0.05, moment=-6.5, *, angle_deg=90.0, slenderness=10.0,
                     k=0.001):
    """The paper's protocol for branches II and III (Section 10): "the temporary application
    of a bending moment until the equilibrium position is assumed with only a vertical force".

    Three stages: (1) at zero force, an end moment ``M = moment * E* I* / L0`` about ``e2``
    (pure bending, ``kappa = M / E* I*``; fold-free, so `solve_equilibrium` with load
    stepping); (2) the force ``P/(mu* A) = top`` added with the moment held and (3) the moment
    removed at the full force, both by pseudo-arclength continuation (`continue_between`), so
    folds on the way are passed.  The default ``moment = -6.5`` (the rod curled back by about
    one turn) ends on branch III.  With the paper's ``k = 0.001`` the thick rod's curled
    states are polluted by hour-glass modes (N = 32: hour-glass indicator 0.96); with
    `HOURGLASS_CONTROL_K` they are clean (1.5e-4) -- docs/hourglass.md.

    Returns:
        ``(X, paths)``: the equilibrium under the force alone (None when a stage did not
        complete) and the `LoadPath`s of stages 2 and 3.
    """
    from ._continuation import continue_between

    rod = paper_rod(n_elements, slenderness, k=k)
    unit = float(rod.material.mu) * float(rod.reference.area)
    L = float(rod.reference.total_length)
    M = jnp.array([0.0, float(moment) * float(bending_stiffness(rod)) / L, 0.0])
    force_only = cantilever_boundary(rod.reference, top * unit, angle_deg)
    moment_only = cantilever_boundary(rod.reference, 0.0, angle_deg).moment(-1, M)
    both = force_only.moment(-1, M)
    bend = solve_equilibrium(rod, moment_only, load=1.0, load_steps=8, throw=False, check_tangent=False)
    if not bool(bend.converged):
        return None, []
    paths = [continue_between(rod, moment_only, both, X0=bend.X)]
    if paths[0].path.completed:
        paths.append(continue_between(rod, both, force_only, X0=paths[0].X[-1]))
    done = len(paths) == 2 and paths[-1].path.completed
    return (paths[-1].X[-1] if done else None), paths


@functools.lru_cache(maxsize=8)
def cosserat_curled_branch(n_elements=32, top=0.05, kappa0_l=None, *, start="moment", moment=-6.5,
                           angle_deg=90.0, slenderness=10.0, k=0.001, max_points=300):
    """Branches II and III of Figs. 9-10: a curled equilibrium at ``P/(mu* A) = top``, then
    pseudo-arclength continuation downwards through the fold and back up to `top`.

    The curled start is reached by ``start="moment"`` -- the paper's protocol,
    `curled_by_moment` with `moment` -- or ``start="elastica"``: Newton from a curled
    elastica solution (clamp curvature `kappa0_l` ``= kappa0 L0``, default the curled root of
    smallest magnitude), which converges at N = 8 but not at N = 32 (the thick Cosserat rod
    is too far from the elastica there).

    Returns:
        ``(LoadPath, start_X)``; the path's fold separates the two branches.  ``(None,
        start)`` when the start could not be reached (`start` is then the failed solution
        or None).  Results are cached per argument set (the protocol takes minutes at
        N = 32); treat them as read-only.
    """
    from ._continuation import continue_load

    if start not in ("moment", "elastica"):
        raise ValueError(f"start must be 'moment' or 'elastica', got {start!r}")
    rod = paper_rod(n_elements, slenderness, k=k)
    unit = float(rod.material.mu) * float(rod.reference.area)
    b = cantilever_boundary(rod.reference, unit, angle_deg)
    if start == "moment":
        X0, _ = curled_by_moment(n_elements, top, moment, angle_deg=angle_deg, slenderness=slenderness,
                                 k=k)
        if X0 is None:
            return None, None
    else:
        EI = float(bending_stiffness(rod))
        L = float(rod.reference.total_length)
        q = top * unit * L**2 / EI
        if kappa0_l is None:
            # the curled roots: every mode but branch I's (mode 0) and the straight state
            roots = [k0 for j, _, k0 in mode_solutions(q, angle_deg) if j > 0]
            if not roots:
                raise ValueError(f"no curled elastica solution at P/(mu* A) = {top}")
            kappa0_l = min(roots, key=abs)
        el = elastica_exact(top * unit, EI, L, angle_deg, n_points=n_elements + 1, kappa0_guess=kappa0_l / L)
        sol = solve_equilibrium(rod, b, load=top, X0=elastica_directors(el), continuation=False,
                                throw=False)
        if not bool(sol.converged):
            return None, sol
        X0 = sol.X
    path = continue_load(rod, b, X0=X0, lam0=top, lam_stop=top * (1 + 1e-9), direction=-1.0,
                         lam_scale=top, ds=0.02, ds_max=0.2, max_points=max_points)
    return path, X0


FIG9_LOADS = (0.02, 0.025, 0.03, 0.04, 0.05)


def fig9_states(n_elements=32, loads=FIG9_LOADS, *, k=HOURGLASS_CONTROL_K, slenderness=10.0):
    """Fig. 9: the equilibria of branches I, II and III at each vertical load, with the
    elastica's.

    Branch I by continuation from zero load, II and III by the end-moment protocol and the
    fold (`cosserat_curled_branch`), each load then solved from the nearest path state.  The
    default `k` is `HOURGLASS_CONTROL_K`: with the paper's k the thick rod's curled states at
    N = 32 are hour-glass modes (docs/hourglass.md).

    Returns:
        ``{"loads", "k", "elements", "I"/"II"/"III": {"X": [X or None per load], "stable",
        "stable_in_plane", "touching", "gap", "limit_points"}, "elastica": {"I"/"II"/"III":
        [(x3 (n,), x1 (n,)) or None per load]}, "fold": load, "paths": {"I": LoadPath,
        "curled": LoadPath}}`` (the paths: branch I up to its first fold or the top load, and
        the curled curve through its fold).
    """
    from ._continuation import continue_load, planar_stability
    from ._postprocess import self_contact

    rod = paper_rod(n_elements, slenderness, k=k)
    unit = float(rod.material.mu) * float(rod.reference.area)
    b = cantilever_boundary(rod.reference, unit, 90.0)
    loads = np.asarray(sorted(loads), float)
    top = float(loads[-1])
    # (closed form: no compilation)
    elastica_shapes = _elastica_branch_shapes(loads, unit, float(bending_stiffness(rod)),
                                              float(rod.reference.total_length))
    one = continue_load(rod, b, lam_stop=top, lam_scale=top, ds=0.05, ds_max=0.2, stop_at_first_fold=True)
    segs = {"I": _up_to_first_fold(one)}
    lp, _ = cosserat_curled_branch(n_elements, top, slenderness=slenderness, k=k)
    sides = curled_sides(lp)
    fold = float(lp.limit_points[0]) if sides is not None else None
    for br in ("II", "III"):
        segs[br] = sides[br] + (lp.limit_points[:1],) if sides is not None else (np.zeros(0), None, [])
    out = {"loads": loads.tolist(), "k": float(k), "elements": int(n_elements), "fold": fold,
           "paths": {"I": one, "curled": lp}}
    for br, (lam_seg, X_seg, limits) in segs.items():
        on, sols = solve_on_segment(rod, b, loads, lam_seg, X_seg)
        row = {"X": [None] * loads.size, "stable": [None] * loads.size,
               "stable_in_plane": [None] * loads.size, "touching": [None] * loads.size,
               "gap": [None] * loads.size, "limit_points": [float(v) for v in limits]}
        for j, i in enumerate(np.flatnonzero(on)):
            if not bool(sols.converged[j]):
                continue
            X = np.asarray(sols.X[j])
            st = planar_stability(rod, b, X, loads[i])
            touch, gap = self_contact(rod, X)
            row["X"][i] = X
            row["stable"][i] = bool(sols.min_eigenvalues[j, 0] > 0)
            row["stable_in_plane"][i] = st["unstable_in_plane"] == 0
            row["touching"][i], row["gap"][i] = bool(touch), float(gap)
        out[br] = row
    out["elastica"] = elastica_shapes
    return out


def _elastica_branch_shapes(loads, unit, EI, L):
    """Elastica centrelines ``(x3, x1)`` [m] on branches I, II, III at each ``P/(mu* A)``
    (None where the branch does not exist), in closed form (`_elliptic`): branch I is mode
    0; the first curled curve (modes 1 and 2) is split at its fold like `curled_sides`, the
    side that ends at ``kappa0 > 0`` at the top load being branch II."""
    q = np.asarray(loads) * unit * L**2 / EI
    curves = branch_curves(float(q[-1]) * (1 + 1e-12), 90.0)
    curled = next((c for c in curves["curled"] if c["folds"]), None)
    out = {b: [] for b in ("I", "II", "III")}
    s = np.linspace(0.0, 1.0, 101)
    shape = lambda qi, j, k: tuple(v * L for v in centreline(qi, 90.0, j, k, s)[1::-1])
    for qi in q:
        sols = mode_solutions(qi, 90.0, max_mode=2)
        out["I"].append(next((shape(qi, j, k) for j, k, _ in sols if j == 0), None))
        if curled is None:
            out["II"].append(None)
            out["III"].append(None)
            continue
        tau_fold = curled["folds"][0]["tau"]
        # the side of the fold holding the curve's end on mode 2 (tau > tau_fold) ends at kappa0 > 0
        side = {}
        for j, k, _ in sols:
            if j in (1, 2):
                side["II" if curve_position(j, k, 90.0) > tau_fold else "III"] = shape(qi, j, k)
        out["II"].append(side.get("II"))
        out["III"].append(side.get("III"))
    return out


def _resample(X, n_elements):
    """Nodal directors interpolated (linearly in the reference arclength) to another N."""
    X = np.asarray(X)
    s_old = np.linspace(0.0, 1.0, X.shape[0])
    s_new = np.linspace(0.0, 1.0, n_elements + 1)
    flat = X.reshape(X.shape[0], -1)
    return np.stack([np.interp(s_new, s_old, flat[:, c]) for c in range(flat.shape[1])], -1).reshape(
        n_elements + 1, 3, 3)


def fig11c_table(n_values=(8, 16, 32, 64), load=0.05, *, branch="II", k=HOURGLASS_CONTROL_K,
                 reference_n=32, slenderness=10.0):
    """Fig. 11(c): the branch-II state at the highest load against N, each with its
    stability (3-D and in-plane) and hour-glass indicator.

    The state at ``reference_n`` comes from `cosserat_curled_branch`; finer N start from it
    resampled to their nodes (Newton at the load); coarser N run the protocol themselves --
    from the restricted finer state Newton diverges and the Newton homotopy
    (`continue_homotopy`) lands on other equilibria (zero clamp curvature, measured at
    N = 8, 16).

    Returns:
        rows ``{"elements", "tip", "kappa0", "converged", "stable", "unstable_in_plane",
        "unstable_out_of_plane", "hourglass", "procedure"}``.
    """
    from ._continuation import planar_stability

    lp, _ = cosserat_curled_branch(reference_n, load, slenderness=slenderness, k=k)
    sides = curled_sides(lp)
    if sides is None:
        raise RuntimeError(f"branch {branch} could not be traced at N = {reference_n}")
    X_ref = sides[branch][1][-1]
    rows = []
    for n in n_values:
        rod = paper_rod(n, slenderness, k=k)
        unit = float(rod.material.mu) * float(rod.reference.area)
        b = cantilever_boundary(rod.reference, unit, 90.0)
        sol, procedure = None, ""
        if n >= reference_n:
            # prolongation: the finer rod's state is close to the resampled one
            sol = solve_equilibrium(rod, b, load=load, X0=_resample(X_ref, n), continuation=False,
                                    throw=False)
            procedure = f"Newton from the N = {reference_n} state"
        if sol is None or not bool(sol.converged):
            # coarser rods: their own protocol (Newton, or a homotopy, from the restricted
            # finer state lands on other equilibria -- measured at N = 8, 16)
            sides_n = curled_sides(cosserat_curled_branch(n, load, slenderness=slenderness, k=k)[0])
            if sides_n is not None:
                sol = solve_equilibrium(rod, b, load=load, X0=sides_n[branch][1][-1], continuation=False,
                                        throw=False)
                procedure = "end-moment protocol at this N"
        if sol is None:
            sol = solve_equilibrium(rod, b, load=load, X0=_resample(X_ref, n), continuation=False,
                                    throw=False)
            procedure = "not reached"
        st = planar_stability(rod, b, sol.X, load)
        rows.append({"elements": n, "tip": [float(v) for v in sol.X[-1, 0]],
                     "kappa0": _clamp_curvature_of(rod, sol.X), "converged": bool(sol.converged),
                     "stable": bool(sol.min_eigenvalues[0] > 0),
                     "unstable_in_plane": st["unstable_in_plane"],
                     "unstable_out_of_plane": st["unstable_out_of_plane"],
                     "hourglass": float(hourglass_indicator(sol.X)), "procedure": procedure})
    return rows


# ----------------------------------------------------------------------------- sensitivities

SENSITIVITY_PARAMETERS = ("load", "k", "k1", "k3", "mu", "nu", "height")


def cantilever_observables(params, *, n_elements=8, angle_deg=90.0, length=1.0, load_steps=10):
    """Tip position and ``kappa(0)`` of the cantilever as a differentiable function of
    ``params`` (a dict with the keys of `SENSITIVITY_PARAMETERS`).

    ``load`` is ``P/(mu* A)``; ``k`` the hour-glass constant (121); ``k1``, ``k3`` are
    *increments* [Pa] added to the constants (100), (116) of every element (so the
    derivative is per unit of the constant); ``mu`` [Pa], ``nu``, ``height`` [m] (square
    section) rebuild the rod and its constants.  The force is ``P = load * mu * H^2``.

    Returns:
        ``(tip (3,), kappa0, converged)``.
    """
    H = params["height"]
    ref = straight_rod(n_elements, length, H, H)
    rod = make_rod(ref, MooneyRivlin(params["mu"], params["nu"]), k=params["k"])
    k = rod.psi.k.at[:, 0].add(params["k1"]).at[:, 2].add(params["k3"])
    from ._constants import PaperPsi

    rod = eqx.tree_at(lambda r: r.psi, rod, PaperPsi(k))
    force = params["load"] * params["mu"] * H * H
    b = cantilever_boundary(ref, 1.0, angle_deg)
    sol = solve_equilibrium(rod, b, load=force, load_steps=load_steps, throw=False, check_tangent=False)
    return sol.X[-1, 0], clamp_curvature(rod, sol.X), sol.converged


def cantilever_sensitivity(n_elements=8, load=0.001, angle_deg=90.0, wrt=SENSITIVITY_PARAMETERS,
                           *, slenderness=10.0, k=0.001, mu=1.0e10, nu=0.25):
    """Derivatives of the tip position and ``kappa(0)`` by implicit differentiation.

    ``load`` and ``k`` as the `cantilever` command takes them; for ``mu``, ``nu``,
    ``height`` the tip force in newtons is held fixed.  Returns a JSON-ready dict
    ``{"tip", "kappa0", "converged", "d_tip": {name: [3]}, "d_kappa0": {name: value}}``.
    """
    import jax

    unknown = [w for w in wrt if w not in SENSITIVITY_PARAMETERS]
    if unknown:
        raise ValueError(f"--wrt: unknown parameter(s) {unknown}; allowed {list(SENSITIVITY_PARAMETERS)}")
    H = 1.0 / slenderness
    p0 = {"load": jnp.asarray(float(load)), "k": jnp.asarray(float(k)), "k1": jnp.asarray(0.0),
          "k3": jnp.asarray(0.0), "mu": jnp.asarray(float(mu)), "nu": jnp.asarray(float(nu)),
          "height": jnp.asarray(H)}
    P = float(load) * float(mu) * H * H

    def obs(p):
        force_scale = p["load"] / float(load)
        q = dict(p)
        # rewrite load so that force = (P * force_scale) regardless of mu, height
        q["load"] = P * force_scale / (p["mu"] * p["height"] ** 2)
        tip, k0, ok = cantilever_observables(q, n_elements=n_elements, angle_deg=angle_deg)
        return jnp.concatenate([tip, k0[None]]), ok

    (val, ok) = obs(p0)
    # forward mode over the requested parameters only (one tangent each)
    sub = {name: p0[name] for name in wrt}
    jac = jax.jacfwd(lambda q: obs({**p0, **q})[0])(sub)
    out = {"tip": [float(v) for v in val[:3]], "kappa0": float(val[3]), "converged": bool(ok),
           "d_tip": {}, "d_kappa0": {}}
    for name in wrt:
        d = np.asarray(jac[name])
        out["d_tip"][name] = [float(v) for v in d[:3]]
        out["d_kappa0"][name] = float(d[3])
    return out
