"""The cantilever of Section 10 (Fig. 6): one state under an end force, branch I from zero load
with its stability and limit load, and the states of a load sweep on one branch.
"""

import math

import equinox as eqx
import jax
import numpy as np
import optimistix as optx

from .._boundary import Boundary
from .._elastica import elastica_directors
from .._misc.search import bisect_predicate
from .._model.paper_values import PAPER_K, PAPER_LENGTH, PAPER_MU, PAPER_NU, PAPER_SLENDERNESS
from .._model.rod import Rod
from .._postprocess import (
    bending_stiffness,
    clamp_curvature,
    end_reactions,
    hourglass_indicator,
    nodal_stretches,
    section_angle,
    section_forces,
    self_contact,
)
from .._solution import RESULTS, StaticSolution
from .._solver.load_stepping import DirectSolve, LoadStepping
from .._stability import planar_stability
from .._static import solve_equilibrium
from ._branches import branch_segment, curled_elastica_guess, solve_on_segment
from ._rod import cantilever_boundary, clamp_curvature_of, elastica_start, load_unit, paper_rod


class CantileverResult(eqx.Module):
    """A cantilever state with the quantities of the CLI contract (SI units).

    Attributes:
        rod, boundary: the problem (the boundary's loads at load factor 1).
        solution: the `StaticSolution` of the state reported (for a limit point: the last
            stable state, which is itself converged at its own load).
        load: the requested ``P / (mu* A)``.
        procedure: how the state was reached (``"zero"``, ``"elastica"``, a branch's ...).
        limit_load: ``P / (mu* A)`` of the limit point met below `load` (else None).
        result: the outcome of the procedure: `RESULTS.limit_point` where a limit point
            stopped it below the requested load, else the solution's own code.
    """

    rod: Rod
    boundary: Boundary
    solution: StaticSolution
    load: float = eqx.field(static=True)
    procedure: str = eqx.field(static=True)
    limit_load: float | None = eqx.field(static=True, default=None)
    result: RESULTS | None = None

    def __post_init__(self):
        if self.result is None:
            self.result = self.solution.result

    @property
    def converged(self) -> bool:
        """The requested state was reached (converged, not stopped by a limit point)."""
        return bool(self.result == RESULTS.successful) and bool(self.solution.converged)

    @property
    def reason(self) -> str:
        return RESULTS[self.result]

    @property
    def tip(self):
        return np.asarray(self.solution.X[-1, 0])

    def to_json(self) -> dict:
        """The CLI contract (README), JSON values only: ``None`` where a number is not
        available (``min_eigenvalue`` and ``stable`` where the tangent was not analysed)."""
        sol = self.solution
        X = np.asarray(sol.X)  # indexed here in NumPy: no per-shape dispatch compiles
        eig = float(np.asarray(sol.min_eigenvalues)[0])
        known = np.isfinite(eig)
        load_factor = float(sol.load_factor)
        return {
            "tip": [float(v) for v in X[-1, 0]],
            "tip_angle": float(section_angle(X)[-1]),
            "kappa0": clamp_curvature_of(self.rod, X),
            "stretch1_clamp": float(nodal_stretches(X)[0, 0]),
            "converged": self.converged,
            "iterations": int(sol.iterations),
            "residual": float(sol.residual),
            "stable": bool(eig > 0) if known else None,
            "min_eigenvalue": eig if known else None,
            "negative_eigenvalues": int(sol.negative_eigenvalues) if int(sol.negative_eigenvalues) >= 0 else None,
            "hourglass": float(hourglass_indicator(X)),
            "limit_load": self.limit_load,
            "reason": self.reason,
            "procedure": self.procedure,
            "load": self.load,
            "reactions": end_reactions(self.rod, self.boundary, X, load_factor),
            "section_forces": section_forces(self.rod, X),
        }


def cantilever(
    n_elements: int = 32,
    load=0.01,
    angle_deg=90.0,
    *,
    slenderness=PAPER_SLENDERNESS,
    k=PAPER_K,
    start: str = "zero",
    load_steps: int = 20,
    length=PAPER_LENGTH,
    mu=PAPER_MU,
    nu=PAPER_NU,
    branch: str | None = None,
) -> CantileverResult:
    """The cantilever of Section 10 under an end force at angle ``alpha`` (Fig. 6).

    Arguments:
        n_elements: N.
        load: ``P / (mu* A)`` (normalized force).
        angle_deg: ``alpha`` [deg] (90 vertical, 0 compression, 180 tension).
        slenderness: ``L0 / H`` (square section).
        k: hour-glass constant (121).
        start: ``"zero"`` -- continuation from zero load (branch I) that stops where it
            loses stability (`continue_with_stability`); or ``"elastica"`` -- the paper's
            procedure, Newton at the full load from the elastica centreline.
        load_steps: load increments of ``start="zero"``.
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
    P = load_unit(rod, load)
    boundary = cantilever_boundary(rod.reference, P, angle_deg)
    if start == "zero":
        sol, limit_factor = continue_with_stability(rod, boundary, 1.0, load_steps)
        if limit_factor is not None:
            return CantileverResult(rod, boundary, sol, float(load), start, limit_factor * float(load),
                                    RESULTS.limit_point)
    else:
        el = elastica_start(P, float(bending_stiffness(rod)), length, angle_deg, n_elements + 1)
        sol = solve_equilibrium(rod, boundary, load=1.0, X0=elastica_directors(el), stepping=DirectSolve(),
                                throw=False)
    return CantileverResult(rod, boundary, sol, float(load), start)


def _cantilever_on_branch(n_elements, load, angle_deg, branch, slenderness, k, length, mu, nu):
    if angle_deg != 90.0:
        raise ValueError("branches II and III are defined for the vertical force (angle 90)")
    if (length, mu, nu) != (PAPER_LENGTH, PAPER_MU, PAPER_NU):
        raise ValueError(f"branches II and III are traced for the paper's rod (length {PAPER_LENGTH:g}, mu "
                         f"{PAPER_MU:g}, nu {PAPER_NU:g})")
    rod = paper_rod(n_elements, slenderness, k=k)
    b = cantilever_boundary(rod.reference, load_unit(rod), angle_deg)
    lam_seg, X_seg, _ = branch_segment(n_elements, branch, float(load), slenderness=slenderness, k=k)
    if lam_seg.size == 0:
        return _branch_from_elastica(rod, b, float(load), branch)
    if not lam_seg[0] * (1 - 1e-12) <= load <= lam_seg[-1] * (1 + 1e-12):
        # below the fold the branch does not exist: report the fold state, not converged
        sol = solve_equilibrium(rod, b, load=float(lam_seg[0]), X0=X_seg[0], stepping=DirectSolve(), throw=False)
        return CantileverResult(rod, b, sol, float(load),
                                f"branch {branch} exists only for P/(mu* A) >= {lam_seg[0]:.8g} (its fold)",
                                float(lam_seg[0]), RESULTS.limit_point)
    i = int(np.clip(np.searchsorted(lam_seg, load, side="right") - 1, 0, lam_seg.size - 1))
    sol = solve_equilibrium(rod, b, load=float(load), X0=X_seg[i], load_start=float(lam_seg[i]),
                            stepping=LoadStepping(steps=2), throw=False)
    return CantileverResult(rod, b, sol, float(load), f"branch {branch} (fold at P/(mu* A) = {lam_seg[0]:.8g})")


def _branch_from_elastica(rod, b, load, branch):
    """The paper's procedure where the end-moment protocol does not complete (e.g. at the
    paper's k, whose curled states are hour-glass modes): Newton at the load from the curled
    elastica on that branch (`curled_elastica_guess`)."""
    L, EI = float(rod.reference.total_length), float(bending_stiffness(rod))
    P = load_unit(rod, load)
    k0 = curled_elastica_guess(P * L**2 / EI, branch)
    procedure = "Newton from the curled elastica (the end-moment protocol did not complete)"
    if k0 is None:
        # below the elastica's fold the curled branches do not exist: no start to offer
        sol = solve_equilibrium(rod, b, load=load, stepping=DirectSolve(), throw=False)
        return CantileverResult(rod, b, sol, load, f"branch {branch}: no curled elastica at this load (below its "
                                "fold); the end-moment protocol did not complete", None, RESULTS.limit_point)
    el = elastica_start(P, EI, L, 90.0, rod.n_elements + 1, kappa0_guess=k0 / L)
    X0 = elastica_directors(el)
    sol = solve_equilibrium(rod, b, load=load, X0=X0, stepping=DirectSolve(), throw=False)
    if not bool(sol.converged):
        # The paper used fsolve (MINPACK's trust-region dogleg): from the same start, a
        # step that Newton takes out of the domain (J <= 0) is shortened instead.  Measured
        # at N = 32, k = 0.001, P/(mu* A) = 0.03: Newton fails on II and III, the dogleg
        # converges on III in 33 iterations and not on II.
        sol = solve_equilibrium(rod, b, load=load, X0=X0, solver=optx.Dogleg(rtol=1e-10, atol=1e-10),
                                stepping=DirectSolve(max_newton=300), throw=False)
        procedure = procedure.replace("Newton", "the trust-region dogleg (as fsolve; Newton did not converge)")
    return CantileverResult(rod, b, sol, load, procedure)


def _stable(s: StaticSolution) -> bool:
    """A converged state with a positive definite tangent; a converged state whose tangent
    was not analysed is an error (its stability is unknown, not lost)."""
    eig = float(s.min_eigenvalues[0])
    if bool(s.converged) and not np.isfinite(eig):
        raise RuntimeError("the stability of a converged state is unknown: the solve ran without its eigen-check")
    return bool(s.converged) and eig > 0


def continue_with_stability(rod, boundary, target=1.0, steps=20, *, rtol=1e-6):
    """Natural continuation from zero load that stops where the path loses stability.

    First one error-controlled solve to `target` (`LoadStepping()`); where it ends on a
    stable state that is the answer.  Otherwise the load factor is stepped in `steps` equal increments (each an adaptive
    `solve_equilibrium` from the previous state, one compilation for all).  When the lowest
    tangent eigenvalue changes sign between two accepted states -- a limit point or a
    bifurcation of the path -- the crossing is bracketed and bisected (`bisect_predicate`)
    to `rtol` relative in the load factor.  When a Newton solve fails the same bisection
    locates the last load that can be reached.

    Returns:
        ``(solution, limit_factor)``: the state at `target` and ``None`` when it was
        reached; else the last stable state (converged at its own load factor) and the load
        factor of the loss of stability.  A path that fails at its first increment returns
        that failed solution and ``None``.
    """
    # The error-controlled stepping never steps past a fold or bifurcation (an odd change
    # of the tangent's inertia): where it reaches the target on a stable state, that state
    # is the path's, in one solve with one eigen-check instead of `steps` of each.  Its
    # smallest increment is coarse: a fold below the target fails it quickly, and the
    # protocol below then locates the loss of stability.
    fast = solve_equilibrium(rod, boundary, load=target, stepping=LoadStepping(min_increment=1e-3, max_increments=40),
                             throw=False)
    if _stable(fast):
        return fast, None
    stepping = LoadStepping(steps=1)

    def solve(lam, X, lam0):
        return solve_equilibrium(rod, boundary, load=lam, X0=X, load_start=lam0, stepping=stepping, throw=False)

    X, lam = rod.reference.nodes, 0.0
    prev = None
    for i in range(1, steps + 1):
        lam_i = target * i / steps
        sol = solve(lam_i, X, lam)
        if _stable(sol):
            X, lam, prev = sol.X, lam_i, sol
            continue
        # warm starts: each probe from the last stable state found
        last = {"X": X, "lam": lam, "solution": prev}

        def stable_at(mid):
            s = solve(mid, last["X"], last["lam"])
            if _stable(s):
                last.update(X=s.X, lam=mid, solution=s)
                return True
            return False

        lo, hi = bisect_predicate(stable_at, lam, lam_i, rtol=rtol)
        if last["solution"] is None:
            return sol, None
        return last["solution"], 0.5 * (lo + hi)
    return prev, None


def branch_one(n_elements=32, loads=(0.001, 0.005, 0.01, 0.02, 0.05), *, angle_deg=90.0,
               slenderness=PAPER_SLENDERNESS, k=PAPER_K, steps=8, rtol=1e-6):
    """Branch I by continuation from zero load through the given ``P / (mu* A)`` values.

    Each load is reached from the previous state (adaptive, `steps` nominal increments);
    the stability of every state is checked, and the first loss of stability is bracketed
    to `rtol` relative in load (a stable state below, none above): by probes from below
    along the secant of the squared lowest eigenvalue (`fold_estimate`), with bisection
    as the safeguard.

    Returns:
        ``(states, limit_load)``: `states` maps each load below the limit to its
        `CantileverResult`; `limit_load` is ``None`` when all loads were reached.
    """
    rod = paper_rod(n_elements, slenderness, k=k)
    b = cantilever_boundary(rod.reference, load_unit(rod), angle_deg)

    def solve(p, X, p0, n_steps=steps, min_increment=1e-7):
        return solve_equilibrium(rod, b, load=p, X0=X, load_start=p0,
                                 stepping=LoadStepping(steps=n_steps, min_increment=min_increment), throw=False)

    states, X, p_prev = {}, rod.reference.nodes, 0.0
    stable = []  # (load, lowest tangent eigenvalue) of the stable states reached
    for p in sorted(loads):
        s = solve(p, X, p_prev)
        if _stable(s):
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
            est = fold_estimate(stable, 4.0 * tol)
            # A failed probe costs many successful ones (below): the model's probes
            # approach the fold from below, 80 % of the predicted distance at a time, and a
            # last probe just above `lo` closes the bracket.  The secant of lambda^2
            # overshoots (lambda^2 is concave in the load here); where the model fails or
            # does not halve its predicted distance per step, the bracket is bisected.
            if est is None or not lo < est < hi or est - lo > 0.5 * reach:
                x, reach = 0.5 * (lo + hi), math.inf
            elif est - lo > tol:
                x, reach = lo + 0.8 * (est - lo), est - lo
            else:
                x, reach = lo + 0.9 * tol, est - lo
            # Above the limit load there is no state to reach: the adaptive stepping halves
            # its increment until `min_increment` before it gives up; 1e-2 gives the same
            # limit loads as 1e-7 (N = 2..32, `figures` Fig. 11) at a fraction of the cost.
            sm = solve(x, X, lo, max(1, math.ceil((x - lo) / increment - 1e-9)), 1e-2)
            if _stable(sm):
                lo, X = x, sm.X
                stable.append((x, float(sm.min_eigenvalues[0])))
            else:
                hi = x
        return states, 0.5 * (lo + hi)
    return states, None


def fold_estimate(stable, spacing):
    """The load where the lowest tangent eigenvalue of the branch's stable states reaches
    zero, extrapolated from the last state and the latest one at least `spacing` below it.

    At a fold (limit point) of a load-controlled branch the lowest eigenvalue vanishes like
    ``sqrt(P_c - P)``: its square is linear in the load near ``P_c``, so the secant of
    ``lambda^2`` converges on the fold.  ``None`` without two such states or where
    ``lambda`` does not decrease (no fold in sight).

    Arguments:
        stable: ``[(load, lowest eigenvalue), ...]`` of stable states, in increasing load.
        spacing: the smallest load distance between the two states used.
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


def cantilever_sweep(n_elements=32, loads=(0.001, 0.01, 0.05), angle_deg=90.0, *, branch="I",
                     slenderness=PAPER_SLENDERNESS, k=PAPER_K, load_steps=2) -> dict:
    """Equilibria of the cantilever at several ``P / (mu* A)`` on one branch (CLI ``sweep``).

    Branch I is traced by pseudo-arclength continuation from zero load up to the largest load
    or its first limit point (fold).  Branches II and III (vertical force) are the two sides
    of the curled curve through the fold near ``P/(mu* A) = 0.022`` (Figs. 9-10), reached by
    the paper's end-moment protocol (`branch_segment`).  Every requested load on the traced
    stretch is then solved in one batched call, each from the nearest path state on its side;
    loads where the branch does not exist have ``converged`` False and ``None`` entries.

    Returns:
        JSON-ready arrays ``{"load", "tip", "kappa0", "converged", "stable", "hourglass",
        "limit_points", "branch", "gap", "touching", "stable_in_plane"}`` (``gap``/``touching``:
        `self_contact`; ``stable_in_plane``: `planar_stability`).
    """
    if branch not in ("I", "II", "III"):
        raise ValueError(f"branch must be 'I', 'II' or 'III', got {branch!r}")
    if branch != "I" and angle_deg != 90.0:
        raise ValueError("branches II and III are defined for the vertical force (--angle 90)")
    loads = np.asarray(sorted(float(p) for p in loads))
    if loads.size == 0 or np.any(loads <= 0) or not np.all(np.isfinite(loads)):
        raise ValueError("loads must be finite and > 0")
    rod = paper_rod(n_elements, slenderness, k=k)
    b = cantilever_boundary(rod.reference, load_unit(rod), angle_deg)
    lam_seg, X_seg, limits = branch_segment(n_elements, branch, float(loads[-1]), angle_deg=angle_deg,
                                            slenderness=slenderness, k=k)
    return _sweep_rows(rod, b, loads, branch, limits, lam_seg, X_seg, load_steps)


def _sweep_rows(rod, b, loads, branch, limits, lam_seg, X_seg, load_steps):
    """Solve `loads` from the states of a path stretch with increasing ``lam_seg``."""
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
