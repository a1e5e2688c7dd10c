"""Figs. 4 and 5: pure bending into a ring and pure torsion by 2 pi -- the paper's
element-wise constructions (one element under the couples (94), (110)) and the connected
chains (docs/ring_torsion.md: the two differ, NOTES.md).
"""

import equinox as eqx
import numpy as np

from .._boundary import Boundary
from .._misc.search import root_of_increasing
from .._misc.validate import check_int_at_least
from .._model.energy import internal_forces
from .._model.geometry import straight_rod
from .._model.kinematics import rod_kinematics
from .._model.material import MooneyRivlin
from .._model.paper_values import PAPER_K, PAPER_LENGTH
from .._model.rod import Rod, make_rod
from .._postprocess import section_couples, section_moments
from .._solution import RESULTS, StaticSolution
from .._solver.load_stepping import LoadStepping
from .._static import solve_equilibrium
from ._rod import on_bucket, paper_rod


class RingTorsionResult(eqx.Module):
    """Normalized moment (103) or torque (118) and the strains (84) of Figs. 4 and 5.

    Attributes:
        normalized: ``M_bar`` (103) or ``T_bar`` (118).
        eps1, eps2, eps3, epsv: the section, axial and volumetric strains (84).
        closure_gap: how far the chain's (or the N identical elements') ends are from
            closing the ring [m] (0 for torsion).
        converged: the equilibrium and the scalar search around it converged.
        solution: the equilibrium (`StaticSolution`).
        rod: the model it was solved for.
        result: `RESULTS.successful`, the solution's code, or `RESULTS.search_failed`.
    """

    normalized: float
    eps1: float
    eps2: float
    eps3: float
    epsv: float
    closure_gap: float
    converged: bool
    solution: StaticSolution
    rod: Rod
    result: RESULTS

    @property
    def reason(self) -> str:
        return RESULTS[self.result]


def _outcome(sol: StaticSolution, search_ok: bool) -> tuple[bool, RESULTS]:
    if not bool(sol.converged):
        return False, sol.result
    return (True, RESULTS.successful) if search_ok else (False, RESULTS.search_failed)


def _single_element(slenderness, n_elements, length=PAPER_LENGTH, k=PAPER_K):
    """One element of length ``L0 / N`` of the paper's rod (``H = W = L0 / S``)."""
    H = length / slenderness
    ref = straight_rod(1, length / n_elements, H, H)
    return make_rod(ref, MooneyRivlin(), k=k)


def _warm_solver(rod: Rod, boundary: Boundary, X0, steps: int):
    """``(solve, state)``: ``solve(c)`` is the equilibrium at load factor ``c`` continued from
    the last one it found (``state["X"]`` at ``state["lam"]``, from `X0` at 0), or None where
    it did not converge; ``state["sol"]`` is the last equilibrium found."""
    state = {"X": X0, "lam": 0.0, "sol": None}
    stepping = LoadStepping(steps=steps)

    def solve(c):
        sol = solve_equilibrium(rod, boundary, load=c, X0=state["X"], load_start=state["lam"], stepping=stepping,
                                throw=False)
        if not bool(sol.converged):
            return None
        state.update(X=sol.X, lam=c, sol=sol)
        return sol

    return solve, state


def mean_element_jacobian(rod: Rod, X) -> float:
    """Mean element ``J`` of a state (the element-wise constructions are uniform)."""
    padded, Xp = on_bucket(rod, X)
    return float(np.mean(np.asarray(rod_kinematics(Xp, padded.reference).J)[: rod.n_elements]))


def ring_element(n_elements: int, slenderness: float, *, k=PAPER_K, length=PAPER_LENGTH) -> RingTorsionResult:
    """Fig. 4, the paper's element-wise construction: one element under the couples (94).

    The element (length ``L0/N``) is posed in the frame of its chord, where (94) become dead
    couples ``+c e3`` on ``d1*_1`` and ``-c e3`` on ``d1*_2`` (``c = M / lambdabar_1``).  The
    library's Newton solver gives the equilibrium for each ``c``; a scalar search on ``c``
    (`root_of_increasing`) makes the bending angle ``beta`` equal ``2 pi / N`` (102b).  The
    constraints (``d0*_1 = 0``, ``d0*_2`` on the ``e3`` axis, planar sections) remove rigid
    motions; their reactions vanish by symmetry.
    """
    check_int_at_least("elements", n_elements, 1)
    rod = _single_element(slenderness, n_elements, length, k=k)
    ref = rod.reference
    e3 = np.array([0.0, 0.0, 1.0])
    b = (Boundary.free(ref).fix(0, "d0").fix(1, "d0", [0, 1])
         .fix(0, "d1", [1]).fix(1, "d1", [1]).fix(0, "d2", [0, 2]).fix(1, "d2", [0, 2])
         .load(0, "d1", e3).load(1, "d1", -e3))
    target = 2 * np.pi / n_elements
    solve, state = _warm_solver(rod, b, ref.nodes, 4)

    def beta_error(c):
        sol = solve(c)
        if sol is None:
            return np.nan
        d1 = np.asarray(sol.X[0, 1])
        return 2 * np.arctan2(d1[2], d1[0]) - target

    E, I1, L = float(rod.material.young), float(ref.section.I1), float(ref.elements.length[0])
    c0 = E * I1 * target / L  # linear estimate (98): M = V k1 beta
    c, err, ok = root_of_increasing(beta_error, 0.5 * c0, c0, 1e-13)
    sol = state["sol"]
    X = np.asarray(sol.X)
    dbar = 0.5 * (X[0, 1] + X[1, 1])
    lbar1 = float(np.linalg.norm(dbar))
    M = c * lbar1
    Mbar = M * length / (2 * np.pi * E * I1)  # (103): 6 L0 M / (E H^3 W pi), E I1 = E H^3 W / 12
    lam3 = float(np.linalg.norm(X[1, 0] - X[0, 0])) / L
    J = mean_element_jacobian(rod, sol.X)
    # N identical elements with chord lam3 L and turning angle beta close by construction
    beta = 2 * np.arctan2(X[0, 1, 2], X[0, 1, 0])
    chords = np.exp(1j * beta * np.arange(n_elements)).sum() * lam3 * L
    converged, result = _outcome(sol, ok)
    return RingTorsionResult(Mbar, float(np.linalg.norm(X[0, 1])) - 1, float(np.linalg.norm(X[0, 2])) - 1,
                             lam3 - 1, J - 1, float(abs(chords)), converged, sol, rod, result)


def _torque_normalizer(rod: Rod, length) -> float:
    """The denominator of (118): ``2 pi mu* I_p / L0`` [N m] (``I_p`` the Saint-Venant
    constant of the section, ``H^4 g(1) / 3`` for the square of the paper)."""
    return 2 * np.pi * float(rod.material.mu) * float(rod.reference.section.J) / length


def torsion_element(n_elements: int, slenderness: float, *, k=PAPER_K, length=PAPER_LENGTH) -> RingTorsionResult:
    """Fig. 5, the element-wise construction: one element under the couples (110).

    Posed in the bisector frame ``(e1', e2')`` of (107), (110) are dead couples of size
    ``c = T / (2 lambdabar)``.  The directions of the four section vectors are held at the
    kinematics (106) (``d1*, d2*`` turned by ``-gamma/2`` at node 1 and ``+gamma/2`` at node
    2, ``gamma = 2 pi / N``), their lengths free; ``c`` is found by a bracketed scalar search
    (`root_of_increasing`) so that the reactions of those direction constraints vanish, i.e.
    the dead couples (110) alone hold the element in the twisted state.
    """
    check_int_at_least("elements", n_elements, 1)
    rod = _single_element(slenderness, n_elements, length, k=k)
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

    mu = float(rod.material.mu)
    area, J_sv, L = float(ref.area), float(ref.section.J), float(ref.elements.length[0])
    scale = mu * area**2 / L  # torque scale [N m]
    solve, state = _warm_solver(rod, b, X0, 1)

    def reaction(c):
        sol = solve(c)
        if sol is None:
            return np.nan
        f = np.asarray(internal_forces(rod, sol.X))[0, 1] - c * np.asarray(b.loads[0, 1])
        return float(A[1] @ f) / scale

    sign = -1.0 if reaction(0.0) > 0 else 1.0
    c0 = 0.5 * mu * J_sv / L * g  # (113): T = V k3 gamma = (mu I_p / L) gamma, c = T / 2
    c, err, ok = root_of_increasing(lambda c: sign * reaction(c), 0.5 * c0, c0, 1e-12)
    sol = state["sol"]
    X = np.asarray(sol.X)
    lbar = float(np.linalg.norm(0.5 * (X[0, 1] + X[1, 1])))
    T = 2 * c * lbar
    Tbar = T / _torque_normalizer(rod, length)  # (118)
    lam3 = float(np.linalg.norm(X[1, 0] - X[0, 0])) / L
    J = mean_element_jacobian(rod, sol.X)
    converged, result = _outcome(sol, ok)
    return RingTorsionResult(Tbar, float(np.linalg.norm(X[0, 1])) - 1, float(np.linalg.norm(X[0, 2])) - 1,
                             lam3 - 1, J - 1, 0.0, converged, sol, rod, result)


def _chain(n_elements, slenderness, axis, k=PAPER_K, load_steps=16):
    """The connected chain with its end section turned by ``2 pi`` about `axis` (the section
    stretches free), continued from the straight rod."""
    rod = paper_rod(n_elements, slenderness, k=k)
    ref = rod.reference
    omega = 2 * np.pi * np.asarray(axis, float)
    b = (Boundary.free(ref).fix(0, "d0").fix(0, "d1", [1, 2]).fix(0, "d2", [0, 2])
         .rotate(-1, omega).fix(-1, "d1", [1, 2]).fix(-1, "d2", [0, 2]))
    if axis[2] == 1.0:
        b = b.fix(-1, "d0", [0, 1])
    sol = solve_equilibrium(rod, b, load=1.0, stepping=LoadStepping(steps=load_steps), throw=False)
    return rod, b, sol


def _chain_strains(rod: Rod, X):
    """Mean section stretches minus one, mean axial strain and ``J - 1`` of a chain state."""
    Xn = np.asarray(X)
    L = np.asarray(rod.reference.elements.length)
    lam3 = np.linalg.norm(Xn[1:, 0] - Xn[:-1, 0], axis=1) / L
    return (float(np.mean(np.linalg.norm(Xn[:, 1], axis=1))) - 1, float(np.mean(np.linalg.norm(Xn[:, 2], axis=1))) - 1,
            float(np.mean(lam3)) - 1, mean_element_jacobian(rod, X) - 1)


def _end_moment(rod: Rod, X) -> np.ndarray:
    """The moment ``m*`` (144) on the chain's last section [N m]."""
    padded, Xp = on_bucket(rod, X)
    return np.asarray(section_moments(Xp, section_couples(padded, Xp)))[rod.n_elements]


def ring_chain(n_elements: int, slenderness: float, *, k=PAPER_K) -> RingTorsionResult:
    """Fig. 4 for the connected chain: N elements, the end section turned by ``2 pi`` about
    ``e2`` with free section stretches, so the end couples carry only a moment (75).

    The chain deforms uniformly and closes into a ring; `closure_gap` is
    ``|d0*_{N+1} - d0*_1|`` [m].
    """
    rod, b, sol = _chain(n_elements, slenderness, (0.0, 1.0, 0.0), k)
    X = sol.X
    E, I1 = float(rod.material.young), float(rod.reference.section.I1)
    L0 = float(rod.reference.total_length)
    Mbar = abs(float(_end_moment(rod, X)[1])) * L0 / (2 * np.pi * E * I1)  # (103)
    Xn = np.asarray(X)
    converged, result = _outcome(sol, True)
    return RingTorsionResult(Mbar, *_chain_strains(rod, X), float(np.linalg.norm(Xn[-1, 0] - Xn[0, 0])),
                             converged, sol, rod, result)


def torsion_chain(n_elements: int, slenderness: float, *, k=PAPER_K) -> RingTorsionResult:
    """Fig. 5 for the connected chain: the end section turned by ``2 pi`` about ``e3`` with
    free section stretches (pure end torque), end centroid on the axis."""
    rod, b, sol = _chain(n_elements, slenderness, (0.0, 0.0, 1.0), k)
    X = sol.X
    Tbar = abs(float(_end_moment(rod, X)[2])) / _torque_normalizer(rod, float(rod.reference.total_length))  # (118)
    converged, result = _outcome(sol, True)
    return RingTorsionResult(Tbar, *_chain_strains(rod, X), 0.0, converged, sol, rod, result)
