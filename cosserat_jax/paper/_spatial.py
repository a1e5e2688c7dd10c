"""Three-dimensional checks with classical answers: torsional buckling of a twisted
straight rod (Greenhill) and a helical spring under an axial load.

The paper's examples are all planar; these two problems exercise torsion-bending coupling,
3-D end conditions and curved references against closed forms (issue 7).
"""

import equinox as eqx
import numpy as np

from .._boundary import Boundary
from .._contact import Contact
from .._continuation import continue_load, switch_branch
from .._misc.search import root_of_increasing
from .._misc.validate import check_int_at_least, check_nonnegative, check_positive
from .._model.energy import strain_energy
from .._model.geometry import helix_rod, straight_rod
from .._model.material import MooneyRivlin
from .._model.paper_values import HOURGLASS_CONTROL_K, PAPER_MU, PAPER_NU
from .._model.rod import Rod, make_rod
from .._postprocess import bending_stiffness, end_reactions
from .._solver.arclength import PseudoArclength
from .._solver.load_stepping import LoadStepping
from .._static import solve_equilibrium

__all__ = [
    "GREENHILL_CLAMPED",
    "HelicalSpring",
    "TwistedRod",
    "critical_twist",
    "end_torque",
    "helical_spring",
    "helical_spring_compliance",
    "lateral_deflection",
    "plectoneme",
    "section_stiffnesses",
    "spring_response",
    "spring_stiffness_ratio",
    "twisted_postbuckling",
    "twisted_rod",
]

GREENHILL_CLAMPED = 2 * 4.493409457909064
"""Twice the first positive root of ``tan x = x``: Greenhill's clamped-clamped constant, ``T_cr = GREENHILL_CLAMPED E I / L`` (zero axial force, isotropic section)."""


def section_stiffnesses(rod: Rod):
    """``(E I1, G J)`` of the rod's section [N m^2] (``J`` the Saint-Venant constant that
    (116) builds into ``k3``)."""
    return float(bending_stiffness(rod)), float(rod.material.shear * rod.reference.section.J)


class TwistedRod(eqx.Module):
    """A straight square rod along ``e3``, clamped at ``x3 = 0``; the far end is turned about
    ``e3`` by the load factor [rad] with its section directors held, its centroid held on
    the axis and free to slide along it, pulled by a tension held at every twist (none:
    Greenhill's case).

    Attributes:
        rod, boundary: the problem; the load factor is the end twist ``phi`` [rad].
        phi_greenhill: the classical critical twist without tension,
            ``GREENHILL_CLAMPED E I / (G J)`` [rad] (``T_cr L / (G J)``, independent of the
            length).
        tension: the end's axial force ``T`` [N] (a held load: `Boundary.load` with
            ``ramp=False``).
    """

    rod: Rod
    boundary: Boundary
    phi_greenhill: float
    tension: float = 0.0


def twisted_rod(n_elements=16, length=1.0, side=0.01, *, k=HOURGLASS_CONTROL_K, mu=PAPER_MU, nu=PAPER_NU,
                gauge=False, tension=0.0) -> TwistedRod:
    """Greenhill's problem: a straight rod twisted by its clamped ends.

    Arguments:
        n_elements: N >= 2.
        length, side: rod length ``L`` and square section side ``H = W`` [m].
        k: hour-glass constant (default `HOURGLASS_CONTROL_K`).
        mu, nu: Mooney-Rivlin ``mu*`` [Pa] and ``nu*``.
        gauge: also hold the middle node's ``x2`` at 0.  A square section buckles equally in
            every direction, so the buckled states form a family turned about the axis (a
            double zero eigenvalue at the bifurcation); the gauge picks one member so that
            `switch_branch` can follow it.  It leaves the critical twist unchanged.
        tension: the axial force on the sliding end in units of ``E I / L^2`` (>= 0), held
            while the twist grows; it raises the critical end torque above Greenhill's
            ``8.99 E I / L`` towards ``2 sqrt(E I T)`` for a long rod.
    """
    check_int_at_least("n_elements", n_elements, 2)
    check_positive("side", side)
    check_nonnegative("tension", tension)
    ref = straight_rod(n_elements, length, side, side)
    rod = make_rod(ref, MooneyRivlin(mu, nu), k=k)
    b = (Boundary.free(ref).clamp(0).fix(-1, "d0", [0, 1]).fix(-1, "d1").fix(-1, "d2")
         .rotate(-1, [0.0, 0.0, 1.0]))
    if gauge:
        b = b.fix(n_elements // 2, "d0", [1])
    EI, GJ = section_stiffnesses(rod)
    T = float(tension) * EI / length**2
    if T > 0:
        b = b.load(-1, "d0", [0.0, 0.0, T], ramp=False)
    return TwistedRod(rod, b, GREENHILL_CLAMPED * EI / GJ, T)


def end_torque(tr: TwistedRod, X, phi) -> float:
    """The twisting moment [N m] that turns the end of a `TwistedRod` at the state ``X``
    (the support's moment on the rod about ``e3`` at the twisted end).  Against the twist
    it stiffens with the twist per element: ``M L / (G J phi) = 1.038`` at 0.31 rad per element
    and 1.0021 at 0.08 (measured, N = 16 and 64 at 5 rad)."""
    return end_reactions(tr.rod, tr.boundary, X, phi)[-1]["moment"][2]


def critical_twist(n_elements=16, length=1.0, side=0.01, *, k=HOURGLASS_CONTROL_K, tol=1e-14,
                   tension=0.0) -> dict:
    """End twist at which the straight twisted rod loses stability (`twisted_rod`, its
    `tension` in units of ``E I / L^2``).

    The lowest tangent eigenvalue along the straight, uniformly twisted path is driven to
    zero by regula falsi; each evaluation is a Newton solve continued from the nearest
    state already found.

    Returns:
        ``{"phi_c", "phi_greenhill", "ratio", "converged", "torque_c"}`` (twists in rad;
        ``ratio = phi_c / phi_greenhill``; ``torque_c`` the end torque there [N m],
        `end_torque`).
    """
    tr = twisted_rod(n_elements, length, side, k=k, tension=tension)
    known = [(0.0, tr.rod.reference.nodes)]

    def minus_lowest(phi):
        phi0, X0 = min(known, key=lambda p: abs(p[0] - phi))
        steps = max(2, int(np.ceil(40 * abs(phi - phi0) / tr.phi_greenhill)))
        sol = solve_equilibrium(tr.rod, tr.boundary, load=phi, X0=X0, load_start=phi0,
                                stepping=LoadStepping(steps=steps), throw=False)
        if not bool(sol.converged) and float(sol.residual) > 1e-9:
            return float("nan")
        known.append((phi, sol.X))
        return -float(sol.min_eigenvalues[0])

    # (the critical torque lies between Greenhill's, M_G, and sqrt(M_G^2 + 4 E I T))
    EI, GJ = section_stiffnesses(tr.rod)
    high = 1.1 * np.hypot(tr.phi_greenhill, 2.0 * np.sqrt(EI * tr.tension) * length / GJ)
    phi, _, ok = root_of_increasing(minus_lowest, 0.9 * tr.phi_greenhill, high, tol)
    _, X = min(known, key=lambda p: abs(p[0] - phi))
    return {"phi_c": phi, "phi_greenhill": tr.phi_greenhill, "ratio": phi / tr.phi_greenhill,
            "converged": bool(ok), "torque_c": end_torque(tr, X, phi)}


def twisted_postbuckling(n_elements=16, stop_ratio=0.8, *, length=1.0, side=0.01, k=HOURGLASS_CONTROL_K,
                         max_points=200) -> dict:
    """The straight twisted path to its bifurcation, and the buckled branch from it.

    With the end free to slide (no tension) the branch is subcritical: the twist falls as
    the rod coils up and shortens, and its states are unstable under twist control.

    Arguments:
        stop_ratio: follow the buckled branch until ``phi = stop_ratio * phi_greenhill``.

    Returns:
        ``{"problem": TwistedRod (gauged), "straight": LoadPath, "bifurcation": SpecialPoint,
        "buckled": LoadPath}``.
    """
    tr = twisted_rod(n_elements, length, side, k=k, gauge=True)
    straight = continue_load(tr.rod, tr.boundary, lam_stop=1.1 * tr.phi_greenhill, lam_scale=tr.phi_greenhill,
                             solver=PseudoArclength(ds=0.05, ds_max=0.2))
    if not straight.path.bifurcations:
        raise RuntimeError(f"no bifurcation found on the straight path up to 1.1 phi_greenhill "
                           f"({straight.path.reason or 'completed'})")
    bif = straight.path.bifurcations[0]
    buckled = switch_branch(tr.rod, tr.boundary, bif, lam_stop=stop_ratio * tr.phi_greenhill,
                            lam_scale=tr.phi_greenhill, solver=PseudoArclength(ds=0.01, ds_max=0.2, max_points=max_points))
    return {"problem": tr, "straight": straight, "bifurcation": bif, "buckled": buckled}


def plectoneme(n_elements=32, tension=36.0, *, length=1.0, side=0.01, k=HOURGLASS_CONTROL_K,
               coupled_pairs=16, max_points=600, ds_max=0.3) -> dict:
    """A twisted rod under end tension buckling into a loop that rests on itself: the
    straight path to its bifurcation, then the buckled branch with self-contact.

    The problem is `twisted_rod` (gauged) with the tension held (in ``E I / L^2``) and
    ``Contact(self_contact=True)``.  The straight path runs from ``0.9 phi_greenhill`` (below
    the critical twist, which tension raises) to ``1.1 hypot(phi_greenhill, 2 sqrt(E I T) L / (G J))``
    (above it), where it locates the bifurcation.  The buckled branch (`switch_branch`)
    first unwinds: under twist control it is unstable, and the twist falls while the rod
    writhes into a loop.  Where the loop closes on itself the contact stops the writhe, the
    path turns (a fold) onto a stable stretch, and further twist is stored as twist of the
    looped rod until the torque levels off and the end shortens again (the plectoneme
    grows; at N = 32, T L^2 / (E I) = 36 from about 16 rad, some 3000 points:
    benchmarks/bench_plectoneme.py).  Each continuation corrector solves by block
    elimination with the element pairs' coupling (`Contact.coupled_pairs` nearest pairs).

    Arguments:
        n_elements: N; tension: ``T L^2 / (E I)`` (> 0).
        length, side, k: as `twisted_rod`.
        coupled_pairs: the pairs in the corrector's tangent (`Contact`): at least the number
            of pairs inside ``d_hat`` along the path (`LoadPath.contact.active_contacts`).
        max_points, ds_max: the buckled branch's point budget and largest step.

    Returns:
        ``{"problem": TwistedRod, "contact": Contact, "straight": LoadPath, "bifurcation":
        SpecialPoint, "branch": LoadPath, "torque": (points,) end torque [N m] along the
        branch (`end_torque`)}``; ``branch.lam`` is the end twist [rad].
    """
    check_positive("tension", tension)
    tr = twisted_rod(n_elements, length, side, k=k, gauge=True, tension=tension)
    contact = Contact(self_contact=True, coupled_pairs=coupled_pairs)
    b = tr.boundary.with_contact(contact)
    EI, GJ = section_stiffnesses(tr.rod)
    start = 0.9 * tr.phi_greenhill
    stop = 1.1 * np.hypot(tr.phi_greenhill, 2.0 * np.sqrt(EI * tr.tension) * length / GJ)
    X0 = solve_equilibrium(tr.rod, b, load=start).X
    straight = continue_load(tr.rod, b, X0=X0, lam0=start, lam_stop=stop, lam_scale=tr.phi_greenhill,
                             solver=PseudoArclength(ds=0.05, ds_max=1.0))
    if not straight.path.bifurcations:
        raise RuntimeError(f"no bifurcation on the straight path up to {stop:.4g} rad "
                           f"({straight.path.reason or 'completed'})")
    bif = straight.path.bifurcations[0]
    branch = switch_branch(tr.rod, b, bif, lam_stop=stop, lam_scale=tr.phi_greenhill,
                           solver=PseudoArclength(ds=0.01, ds_max=ds_max, max_points=max_points))
    torque = np.array([end_torque(tr, X, phi) for X, phi in zip(branch.X, branch.lam)])
    return {"problem": tr, "contact": contact, "straight": straight, "bifurcation": bif, "branch": branch,
            "torque": torque}


def lateral_deflection(X) -> np.ndarray:
    """Largest distance of the centroids from the ``e3`` axis, per state [m]: (..., N+1, 3, 3) -> (...)."""
    X = np.asarray(X)
    return np.max(np.linalg.norm(X[..., 0, :2], axis=-1), axis=-1)


class HelicalSpring(eqx.Module):
    """A helical spring about ``e3`` (`helix_rod`), clamped at its first node and loaded at
    the last by a force ``P e3`` whose line of action is the axis.

    The load is applied at the wire's end as the dead force ``P e3`` plus the moment
    ``r x P e3`` (``r`` from the wire end to the axis) about its fixed axis: statically the
    force on the axis through a rigid end plate.

    Attributes:
        rod, boundary: the problem at load factor 1 (force ``P`` [N]).
        force: ``P`` [N].
        compliance_classical: ``delta / P`` of the classical formula [m/N] (see
            `helical_spring_compliance`).
    """

    rod: Rod
    boundary: Boundary
    force: float
    compliance_classical: float


def helical_spring_compliance(EI, GJ, radius, pitch, turns, GA=None) -> float:
    """Axial compliance ``delta / P`` [m/N] of a helical spring of slender wire.

    Every section carries the axial force ``P`` at the arm ``R``: a moment ``P R`` about the
    axis's normal plane, i.e. the twist ``P R cos(alpha)`` and bending ``P R sin(alpha)``
    (``alpha`` the pitch angle, ``tan(alpha) = pitch / (2 pi R)``).  Castigliano over the
    wire length ``l = 2 pi R n / cos(alpha)`` gives (Timoshenko, Strength of Materials II):

        delta / P = R^2 l (cos^2(alpha) / (G J) + sin^2(alpha) / (E I))  [+ l cos^2(alpha) / (G A)]

    which for a close-coiled spring is ``2 pi R^3 n / (G J)``, i.e. ``G d^4 / (8 D^3 n)`` for
    a round wire.  The bracketed direct-shear term (passed ``GA``) is a correction of
    relative size ``J / (A R^2)``; the formula neglects the wire's curvature (error of
    order ``(H / R)^2``) and axial strain.
    """
    alpha = np.arctan(pitch / (2 * np.pi * radius))
    c, s = np.cos(alpha), np.sin(alpha)
    wire = 2 * np.pi * radius * turns / c
    out = radius**2 * wire * (c**2 / GJ + s**2 / EI)
    if GA is not None:
        out += wire * c**2 / GA
    return float(out)


def helical_spring(n_elements=64, radius=0.1, pitch=0.05, turns=2.0, wire=0.01, *, force=None,
                   k=HOURGLASS_CONTROL_K, mu=PAPER_MU, nu=PAPER_NU) -> HelicalSpring:
    """Build the `HelicalSpring` problem.

    Arguments:
        n_elements: N (about 30 per turn resolve the coil to 0.3 %).
        radius, pitch, turns: coil radius [m], rise per turn [m], number of turns.
        wire: side of the square wire [m].
        force: ``P`` [N]; default the force of the classical deflection ``1e-3 R``.
    """
    check_positive("wire", wire)
    ref = helix_rod(n_elements, radius=radius, pitch=pitch, turns=turns, height=wire, width=wire)
    rod = make_rod(ref, MooneyRivlin(mu, nu), k=k)
    EI, GJ = section_stiffnesses(rod)
    comp = helical_spring_compliance(EI, GJ, radius, pitch, turns)
    P = 1e-3 * radius / comp if force is None else float(force)
    tip = np.asarray(ref.nodes[-1, 0])
    F = np.array([0.0, 0.0, P])
    M = np.cross(np.array([0.0, 0.0, tip[2]]) - tip, F)
    b = Boundary.free(ref).clamp(0).load(-1, "d0", F).moment(-1, M)
    return HelicalSpring(rod, b, P, comp)


def spring_stiffness_ratio(spring: HelicalSpring) -> dict:
    """Small-load compliance of the model against the classical formula.

    The deflection of the load point on the axis is ``delta = 2 U / P``: in the linear
    regime the work of the force and moment, ``P delta``, is twice the strain energy
    ``U`` (Clapeyron), which avoids extracting the end rotation.

    Returns:
        ``{"compliance", "compliance_classical", "ratio", "iterations"}`` ([m/N]).
    """
    sol = solve_equilibrium(spring.rod, spring.boundary, stepping=LoadStepping(steps=1))
    U = float(strain_energy(spring.rod, sol.X))
    comp = 2 * U / spring.force**2
    return {"compliance": comp, "compliance_classical": spring.compliance_classical,
            "ratio": comp / spring.compliance_classical, "iterations": int(sol.iterations)}


def spring_response(spring: HelicalSpring, factors, load_steps=10) -> dict:
    """Large-load response: the wire end's axial displacement [m] at load factors ``factors``
    of ``spring.force`` (each continued from the previous state)."""
    X, lam0, rows = spring.rod.reference.nodes, 0.0, []
    z0 = float(spring.rod.reference.nodes[-1, 0, 2])
    for f in factors:
        sol = solve_equilibrium(spring.rod, spring.boundary, load=float(f), X0=X, load_start=lam0,
                                stepping=LoadStepping(steps=load_steps))
        X, lam0 = sol.X, float(f)
        rows.append(float(sol.X[-1, 0, 2]) - z0)
    return {"force": [float(f) * spring.force for f in factors], "tip_axial_displacement": rows}
