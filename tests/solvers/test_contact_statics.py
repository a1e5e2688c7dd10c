"""Equilibria in contact (issue 28): a heavy cantilever lying on a plane against the
elastica shot by scipy, two legs pressed together by self-contact against one leg on the
symmetry plane, Newton's iterates never leaving the feasible set, the obstacles' Hessian
blocks against the probes, and implicit gradients through an equilibrium in contact."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from helpers import HAIRPIN_H, hairpin, pressed_hairpin
from scipy.optimize import fsolve

import cosserat_jax as cj
from cosserat_jax._contact import contact_gaps
from cosserat_jax._solver.spectrum import coupled_count_below
from cosserat_jax._static.hessian import (coupled_dense_tangent, masked_pair_coupling, masked_probe_blocks,
                                          masked_tangent_blocks)
from cosserat_jax._static.scaling import masked_residual, masked_state, masked_unknowns
from cosserat_jax._static.solve import choose_solver, default_solver, solve_arguments

H = HAIRPIN_H  # square section, L / H = 100: shear and extension are ~1e-4 corrections
R_TUBE = H / 2
DROP = 0.05  # the clamp's centre line above the floor's resting level [m]


def heavy_elastica_on_floor(EI, q, h):
    """Inextensible elastica of a heavy rod clamped level at height ``h`` over a frictionless
    floor: from the touch-down point (``theta = M = 0``, reaction ``R``) to the clamp
    (``theta = 0``, ``y = h``), shot on ``(R, ell)``; ``M' = (R - q s) cos(theta)``.
    Returns the suspended length, ``R``, the clamp's vertical reaction and moment."""
    def shot(p):
        R, ell = p
        rhs = lambda s, y: [np.cos(y[2]), np.sin(y[2]), y[3] / EI, (R - q * s) * np.cos(y[2])]
        return solve_ivp(rhs, (0.0, ell), [0, 0, 0, 0], rtol=1e-12, atol=1e-14, dense_output=True)
    ell0 = (72 * EI * h / q) ** 0.25  # the linear beam's suspended length
    R, ell = fsolve(lambda p: shot(p).y[[2, 1], -1] - [0.0, h], [q * ell0 / 3, ell0], xtol=1e-13)
    sol = shot((R, ell))
    # height above the floor at arclength s from the clamp
    height = lambda s: np.where(s < ell, sol.sol(np.clip(ell - s, 0, ell))[1], 0.0)
    return dict(ell=ell, R=R, V0=q * ell - R, M0=sol.y[3, -1], height=height)


def heavy_rod_on_plane(n, d_hat=1e-4):
    ref = cj.straight_rod(n, 1.0, H, H)  # along e3; "up" is +x
    rod = cj.make_rod(ref, k=0.1)
    EI = float(cj.bending_stiffness(rod))
    q = 72 * DROP / 0.6**4 * EI  # the linear beam would touch down at 0.6 m
    g = q / (float(rod.density) * H * H)
    contact = cj.Contact(obstacles=(cj.Plane([-(DROP + R_TUBE), 0, 0], [1, 0, 0]),), d_hat=d_hat)
    b = cj.Boundary.free(ref).clamp(0).gravity([-g, 0, 0]).with_contact(contact)
    return rod, b, contact, EI, q


def test_heavy_cantilever_on_a_plane_matches_the_elastica():
    rod, b, contact, EI, q = heavy_rod_on_plane(32)
    sol = cj.solve_equilibrium(rod, b)
    rep = cj.contact_report(rod, contact, sol.X)
    assert bool(sol.converged) and float(rep.min_gap) > 0
    x = np.asarray(sol.X[:, 0])
    lying = x[-1, 0] + DROP  # the resting gap, where kappa |b'| balances the weight
    assert 0 < lying < 1e-4
    ref = heavy_elastica_on_floor(EI, q, DROP - lying)
    reaction = cj.end_reactions(rod, b, sol.X)[0]
    # Discretisation: 7e-3 at N = 16 in this comparison, second order -> ~2e-3 at N = 32
    # (measured 4e-4); shear and extension ~1e-4; the barrier's smearing of the touch-down
    # reaction over its d_hat = 1e-4 band, ~5e-5 (measured with d_hat = 1e-5).
    assert reaction["force"][0] == pytest.approx(ref["V0"], rel=2e-3)
    # (the clamp's moment on the rod turns it up, +y; the shooting's M is the internal one)
    assert reaction["moment"][1] == pytest.approx(-ref["M0"], rel=2e-3)
    floor = float(rep.contact_force[0])
    assert floor == pytest.approx(q - ref["V0"], rel=2e-3)  # the part of the weight the floor carries
    # the balance itself is exact: clamp + floor + weight = 0 (round-off and the 1e-10 residual)
    assert reaction["force"][0] + floor == pytest.approx(q, rel=1e-9)
    # the shape: the nodes' heights above the resting level against the elastica's (the
    # same discretisation error, 2e-3 of the drop), and those past touch-down lie on the floor
    s = np.linspace(0, 1, 33)
    np.testing.assert_allclose(x[:, 0] + DROP - lying, ref["height"](s), atol=2e-3 * DROP)
    assert np.all(np.abs(x[s > ref["ell"] + 0.05, 0] + DROP) < 1e-4)
    assert int(rep.active_contacts) >= np.sum(s > ref["ell"] + 0.05)


def test_newton_iterates_stay_feasible_where_plain_newton_would_not():
    rod, b, contact, _, _ = heavy_rod_on_plane(8)
    solver = choose_solver(b, None, "dense")
    b_all, free, X0, scales, solver, *_ = solve_arguments(rod, b, solver)
    args = (rod, b_all, jnp.asarray(1.0), scales, free)
    fn = lambda u, a: (masked_residual(u, a), None)
    gap = jax.jit(lambda u: jnp.min(contact_gaps(rod, contact, masked_state(b_all, scales, free, u, 1.0)[:, 0],
                                                 exact=True).obstacle[0][0]))
    u = masked_unknowns(b_all, scales, X0, 1.0)
    # the full load at once from the straight rod: plain Newton's first step drops the rod
    # through the floor (the linear beam sags 5x the clamp's height)
    plain = default_solver(tangent="dense")
    st = plain.init(fn, u, args, {}, jax.ShapeDtypeStruct(u.shape, u.dtype), None, frozenset())
    y, st, _ = plain.step(fn, u, args, {}, st, frozenset())
    assert float(gap(y - st.diff)) < 0
    st = solver.init(fn, u, args, {}, jax.ShapeDtypeStruct(u.shape, u.dtype), None, frozenset())
    step = jax.jit(lambda y, st: solver.step(fn, y, args, {}, st, frozenset())[:2])
    y = u
    for _ in range(200):
        y, st = step(y, st)
        assert float(gap(y)) > 0 and float(gap(y - st.diff)) > 0  # every iterate and the next
        if float(jnp.max(jnp.abs(st.f))) < 1e-10:
            break
    assert float(jnp.max(jnp.abs(st.f))) < 1e-10
    # the same equilibrium as the load-stepped solve
    sol = cj.solve_equilibrium(rod, b)
    X = masked_state(b_all, scales, free, y - st.diff, 1.0)[:9]
    np.testing.assert_allclose(np.asarray(X), np.asarray(sol.X), atol=1e-9)


def test_legs_pressed_together_by_self_contact_equal_one_leg_on_the_symmetry_plane():
    nl, nc, ell, rho = 12, 8, 0.3, 0.01
    pts = hairpin(nl, nc, ell, rho)
    d1 = np.tile([0, 1.0, 0], (len(pts), 1))
    rod, b, contact, F = pressed_hairpin(nl, nc, ell, rho)
    EI = float(cj.bending_stiffness(rod))
    d_hat = float(contact.d_hat)
    sol = cj.solve_equilibrium(rod, b)
    rep = cj.contact_report(rod, contact, sol.X)
    assert bool(sol.converged) and int(sol.negative_eigenvalues) == 0 and float(rep.min_gap) > 0
    # the mirror image: the right leg against the plane x = rho
    leg = pts[nl + nc:]
    rod2 = cj.make_rod(cj.sampled_rod(leg, d1[: len(leg)], H, H), k=0.1)
    plane = cj.Contact(obstacles=(cj.Plane([rho, 0, 0], [1, 0, 0]),), d_hat=d_hat)
    b2 = cj.Boundary.free(rod2.reference).clamp(0)
    for i in range(rod2.n_elements + 1):
        b2 = b2.fix(i, "d0", "y")
    b2 = b2.load(-1, "d0", [-F, 0, 0]).with_contact(plane)
    sol2 = cj.solve_equilibrium(rod2, b2)
    rep2 = cj.contact_report(rod2, plane, sol2.X)
    x, x2 = np.asarray(sol.X[:, 0]), np.asarray(sol2.X[:, 0])
    # symmetric, and the legs' tips pressed together
    np.testing.assert_allclose(x[: nl + 1, 0], 2 * rho - x[nl + nc:][::-1, 0], atol=1e-10)
    assert x[-1, 0] - x[0, 0] - 2 * R_TUBE == pytest.approx(float(rep.min_gap), abs=1e-12)
    # Each model's equilibrium gap lies in (0, d_hat) (their barriers weigh the contact
    # differently): the shapes agree to d_hat, the contact forces to the tip stiffness
    # 3 EI / ell^3 times d_hat
    assert np.max(np.abs(x[nl + nc:] - x2)) < d_hat
    assert float(rep.rod_contact_force) == pytest.approx(float(rep2.contact_force[0]),
                                                         abs=3 * EI / ell**3 * d_hat)
    # the leg carries the linear beam's tip force for its tip's swing rho - r (rotations
    # ~2 %: nonlinear corrections ~1e-4) and the contact the rest
    carried = 3 * EI * (rho - R_TUBE) / ell**3
    assert float(rep.rod_contact_force) == pytest.approx(F - carried, rel=1e-2)


def test_the_swept_broad_phase_finds_the_all_pairs_equilibrium():
    rod, b, contact, _ = pressed_hairpin()
    ref = cj.solve_equilibrium(rod, b)
    # sweep and prune with a window of 16 per element: the bend's eight short elements all
    # lie within each other's spheres, and with the legs' top ends they need 12
    swept = dataclasses.replace(contact, broad_phase="sweep", neighbours=16)
    sol = cj.solve_equilibrium(rod, b.with_contact(swept))
    assert bool(ref.converged) and bool(sol.converged) and not bool(cj.neighbour_overflow(rod, swept, sol.X))
    # the same iterates up to the order of summation: round-off of the scaled Newton solve
    np.testing.assert_allclose(np.asarray(sol.X), np.asarray(ref.X), atol=1e-12)
    assert int(sol.iterations) == int(ref.iterations)
    rep, rep_ref = cj.contact_report(rod, swept, sol.X), cj.contact_report(rod, contact, ref.X)
    assert float(rep.min_gap) == pytest.approx(float(rep_ref.min_gap), rel=1e-9) and float(rep.min_gap) > 0
    assert float(rep.rod_contact_force) == pytest.approx(float(rep_ref.rod_contact_force), rel=1e-9)
    # a window of 8 cannot hold the bend: refused before solving
    narrow = dataclasses.replace(contact, broad_phase="sweep", neighbours=8)
    assert bool(cj.neighbour_overflow(rod, narrow, rod.reference.nodes))
    with pytest.raises(ValueError, match="neighbours=8 is too few for the start state"):
        cj.solve_equilibrium(rod, b.with_contact(narrow))


def test_more_pairs_inside_d_hat_than_the_tangent_couples_is_reported():
    # The block tangent couples the Contact.coupled_pairs nearest element pairs; with a
    # d_hat of 3 mm the pressed legs have 7 pairs inside it (counted here from the pairs'
    # gaps, independently of the flag).  Coupling 4 of them, the eigen-check cannot certify
    # the state: not converged, with the reason; unchecked, the same equilibrium.
    rod, b, contact, _ = pressed_hairpin()
    wide = dataclasses.replace(contact, d_hat=jnp.asarray(3e-3))
    ref = cj.solve_equilibrium(rod, b.with_contact(wide))
    assert isinstance(choose_solver(b, None), cj.BlockNewton)  # 192 free unknowns: the coupled tangent
    g = contact_gaps(rod, wide, ref.X[:, 0]).pairs[0]
    live = int(jnp.sum(g < 3e-3))
    assert live == 7 and not bool(cj.coupling_overflow(rod, wide, ref.X))  # 32 coupled
    few = dataclasses.replace(wide, coupled_pairs=4)
    assert bool(cj.coupling_overflow(rod, few, ref.X))
    assert not bool(cj.coupling_overflow(rod, dataclasses.replace(wide, coupled_pairs=live), ref.X))
    sol = cj.solve_equilibrium(rod, b.with_contact(few), throw=False)
    assert not bool(sol.converged) and sol.reason == cj.RESULTS[cj.RESULTS.coupling_overflow]
    with pytest.raises(Exception, match="Contact.coupled_pairs"):
        cj.solve_equilibrium(rod, b.with_contact(few))
    unchecked = cj.solve_equilibrium(rod, b.with_contact(few), check=None)
    assert bool(unchecked.converged) and unchecked.reason == ""
    # the same equilibrium: Newton's tolerance (1e-10 on the scaled residual, O(1) tangent)
    np.testing.assert_allclose(np.asarray(unchecked.X), np.asarray(ref.X), rtol=0, atol=1e-9)
    assert int(cj.contact_report(rod, few, ref.X).active_pairs) == live
    # continued from there, the bordered corrector's tangent couples 4 of the 7: a warning
    with pytest.warns(UserWarning, match="more than Contact.coupled_pairs=4"):
        path = cj.continue_load(rod, b.with_contact(few), X0=ref.X, lam0=1.0, lam_stop=1.01)
    assert np.all(path.contact.active_pairs >= 5) and np.all(path.contact.min_gap > 0)


def test_the_coupled_inertia_of_a_contact_tangent_is_the_dense_one():
    rod, b, contact, _ = pressed_hairpin()
    ref = cj.solve_equilibrium(rod, b)
    # the tangent at the equilibrium in contact: its blocks and the pairs' coupling
    b_all, free, _, scales, *_ = solve_arguments(rod, b, choose_solver(b, None, "hessian"))
    args = (rod, b_all, jnp.asarray(1.0), scales, free)
    u = masked_unknowns(b_all, scales, ref.X, 1.0)
    blocks = masked_tangent_blocks(u, args)
    index, Hc = masked_pair_coupling(u, args)
    assert float(jnp.max(jnp.abs(Hc))) > 0  # the pressed pairs couple
    K = np.asarray(coupled_dense_tangent(blocks, index, Hc))
    sel = np.asarray(free)
    w = np.linalg.eigvalsh(K[np.ix_(sel, sel)])
    free_nb = free.reshape(-1, 9)
    count = jax.jit(coupled_count_below)
    # Sylvester counts at zero and at shifts between eigenvalues (the two legs' modes come
    # in near-equal pairs: only gaps >> the round-off of the elimination, 1e-9 of the scale)
    gaps = np.flatnonzero(np.diff(w) > 1e-9 * np.max(np.abs(w)))[:40:5]
    assert len(gaps) >= 6
    for sigma in [0.0] + list(0.5 * (w[gaps] + w[gaps + 1])):
        assert int(count(blocks, free_nb, index, Hc, sigma)) == int(np.sum(w < sigma))
    # the solve's check by it: the count of the dense check, and the lowest eigenvalues of
    # this dense tangent by shift-invert with Woodbury's solves (subspace iteration to a
    # residual of 1e-11 of the scale: the eigenvalues to about that)
    sol = cj.solve_equilibrium(rod, b, check=cj.TangentCheck(method="coupled"))
    assert bool(sol.converged) and int(sol.negative_eigenvalues) == int(ref.negative_eigenvalues) == 0
    lowest = np.asarray(sol.min_eigenvalues)
    np.testing.assert_allclose(lowest, w[: lowest.size], rtol=1e-6, atol=1e-10 * np.max(np.abs(w)))
    np.testing.assert_allclose(lowest, np.asarray(ref.min_eigenvalues), rtol=1e-6, atol=1e-10 * np.max(np.abs(w)))
    with pytest.raises(ValueError, match="method='coupled'. is for element-pair contact"):
        cj.solve_equilibrium(rod, b.with_contact(None), check=cj.TangentCheck(method="coupled"))


def test_obstacle_hessian_blocks_equal_the_probes_in_contact():
    ref = cj.straight_rod(8, 1.0, 0.02, 0.02)
    rod = cj.make_rod(ref)
    # a state touching all three (within d_hat = 0.01): sagged towards the plane and curved
    X = ref.nodes.at[:, 0, 0].add(-0.02 * jnp.sin(jnp.linspace(0, jnp.pi, 9)))
    # (the finite cylinder beyond the tip, its end at x = 0.01: the tip by its rim)
    obstacles = (cj.Plane([-0.035, 0, 0], [1, 0, 0]), cj.Sphere([0.0, 0.04, 0.5], 0.026),
                 cj.Cylinder([0.024, 0.0, 0.9], [0, 1, 0], 0.015),
                 cj.Cylinder([0.03, 0.0, 1.04], [1, 0, 0], 0.025, length=0.04))
    contact = cj.Contact(obstacles=obstacles, d_hat=0.01)
    gaps = contact_gaps(rod, contact, X[:, 0], exact=True)
    assert all(float(jnp.min(g)) < 0.01 for g, _ in gaps.obstacle)  # every one is active
    b = cj.Boundary.free(ref).clamp(0).with_contact(contact)
    b_all, free, _, scales, *_ = solve_arguments(rod, b, choose_solver(b, None, "dense"))
    args = (rod, b_all, jnp.asarray(1.0), scales, free)
    u = masked_unknowns(b_all, scales, X, 1.0)
    K1, K2 = masked_tangent_blocks(u, args), masked_probe_blocks(u, args)
    scale = float(jnp.max(jnp.abs(K1.diag)))
    for a, c in ((K1.diag, K2.diag), (K1.upper, K2.upper)):
        # two exact derivatives of one potential: round-off of the largest block entry
        np.testing.assert_allclose(np.asarray(a), np.asarray(c), atol=1e-12 * scale)
    assert float(jnp.max(jnp.abs(K1.diag[:, :3, :3] - masked_tangent_blocks(
        u, (rod, b_all.with_contact(None), 1.0, scales, free)).diag[:, :3, :3]))) > 1e-6 * scale


def test_load_continuation_onto_a_plane_stays_feasible_and_meets_the_solve():
    rod, b, contact, *_ = heavy_rod_on_plane(8)
    lp = cj.continue_load(rod, b, lam_stop=1.0)
    assert lp.completed and lp.contact is not None
    # every point checked, none with a non-positive gap; the rod did come down on the plane
    assert np.all(lp.contact.min_gap > 0) and lp.contact.active_contacts[-1] > 0
    assert lp.contact.active_contacts[0] == 0 and np.all(np.diff(lp.contact.contact_force[:, 0]) >= -1e-12)
    sol = cj.solve_equilibrium(rod, b)
    # two converged solves of one equilibrium: the corrector's and Newton's tolerances
    np.testing.assert_allclose(lp.X[-1], np.asarray(sol.X), atol=1e-8)


def test_implicit_gradient_through_an_equilibrium_in_contact():
    rod, b, *_ = heavy_rod_on_plane(8)

    def height(scale):
        # a node hanging between the clamp and the touch-down point, under gravity x scale
        bs = b.gravity(b.body_force * scale)
        return cj.solve_equilibrium(rod, bs).X[3, 0, 0]

    g = float(jax.grad(height)(jnp.asarray(1.0)))
    h = 1e-4
    fd = (float(height(1.0 + h)) - float(height(1.0 - h))) / (2 * h)
    # central differences: O(h^2) ~ 1e-8 relative; the Newton tolerance (1e-10) over h ~ 1e-6
    assert g == pytest.approx(fd, rel=1e-5)
    assert g < 0  # heavier hangs lower
