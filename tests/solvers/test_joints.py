"""Joints between rod ends (issue 28): a welded chain is one rod, a pinned hinge carries
no moment, an angled welded frame turns rigidly, contact leaves out the elements that
meet at a joint, and the refusals name what they refuse."""

import equinox as eqx
import numpy as np
import pytest

import cosserat_jax as cj
from cosserat_jax._contact import _contact_pairs, check_feasible

H = 0.01
N = 6  # elements per rod


def _segment(start, end, d1, n=N):
    pts = np.linspace(start, end, n + 1)
    return cj.make_rod(cj.sampled_rod(pts, np.tile(d1, (n + 1, 1)), H, H), k=0.1)


def test_a_welded_chain_is_one_rod():
    one = cj.make_rod(cj.straight_rod(2 * N, 1.0, H, H), k=0.1)
    EI = float(cj.bending_stiffness(one))
    force = [2.0 * EI, 0.0, -0.5 * EI]  # a large deflection: the tip turns by ~1 rad
    ref = cj.solve_equilibrium(one, cj.Boundary.free(one.reference).clamp(0).load(-1, "d0", force))
    rods = [_segment([0, 0, 0], [0, 0, 0.5], [1.0, 0, 0]), _segment([0, 0, 0.5], [0, 0, 1.0], [1.0, 0, 0])]
    bcs = [cj.Boundary.free(rods[0].reference).clamp(0), cj.Boundary.free(rods[1].reference).load(-1, "d0", force)]
    system = cj.join_rods(rods, bcs, joints=[cj.Joint("welded", (0, "end"), (1, "start"))])
    sol = cj.solve_equilibrium(system.rod, system.boundary)
    assert bool(ref.converged) and bool(sol.converged) and int(sol.negative_eigenvalues) == 0
    a, b = (np.asarray(x) for x in system.split(sol.X))
    np.testing.assert_array_equal(a[-1], b[0])  # the joint: one section
    # the same unknowns and the same energy, summed in another order: round-off
    np.testing.assert_allclose(np.concatenate([a, b[1:]]), np.asarray(ref.X), atol=1e-12)
    # the clamp's reaction balances the load on the other rod
    react = np.asarray(cj.section_forces(system.rod, sol.X)["force"])[0]
    np.testing.assert_allclose(react, force, rtol=1e-8, atol=1e-10 * EI)
    # continuation in the load takes the joint too (the dense corrector): it ends on the
    # same equilibrium, to the corrector's and Newton's tolerances
    path = cj.continue_load(system.rod, system.boundary, lam_stop=1.0)
    assert path.completed
    np.testing.assert_allclose(path.X[-1], np.asarray(sol.X), atol=1e-8)


def test_a_pinned_hinge_carries_half_a_midspan_load_and_no_moment():
    # rod 0 clamped at z = 0; rod 1 pinned to its end and resting at z = 2a on a roller
    # (x, y held; free along z; d1's y held against spinning): a load P at rod 1's middle
    # puts P/2 on each end of rod 1, so rod 0 is a cantilever under P/2 at its tip
    a = 0.5
    rods = [_segment([0, 0, 0], [0, 0, a], [1.0, 0, 0]), _segment([0, 0, a], [0, 0, 2 * a], [1.0, 0, 0])]
    EI = float(cj.bending_stiffness(rods[0]))
    P = 2 * 3 * EI * 1e-3 * a / a**3  # the hinge moves 1e-3 a
    b0 = cj.Boundary.free(rods[0].reference).clamp(0)
    b1 = (cj.Boundary.free(rods[1].reference).load(N // 2, "d0", [P, 0, 0])
          .fix(-1, "d0", ["x", "y"]).fix(-1, "d1", "y"))
    system = cj.join_rods(rods, [b0, b1], joints=[cj.Joint("pinned", (0, "end"), (1, "start"))])
    sol = cj.solve_equilibrium(system.rod, system.boundary)
    assert bool(sol.converged) and int(sol.negative_eigenvalues) == 0
    x0, x1 = (np.asarray(x) for x in system.split(sol.X))
    np.testing.assert_array_equal(x0[-1, 0], x1[0, 0])
    alone = cj.solve_equilibrium(rods[0], b0.load(-1, "d0", [P / 2, 0, 0]))
    # rod 1 tilts by ~1e-3 rad: its end forces differ from P/2 by O(1e-6) relative, so
    # rod 0's deflection (1e-3 a) agrees to ~1e-9 m
    np.testing.assert_allclose(x0[:, 0], np.asarray(alone.X)[:, 0], atol=1e-8)
    assert abs(x0[-1, 0, 0]) > 0.9e-3 * a
    # the sections meeting at the hinge turn apart (pinned), and carry no moment
    m = np.asarray(cj.section_forces(system.rod, sol.X)["moment"])
    assert np.max(np.abs(m[N])) < 1e-9 * np.max(np.abs(m[0]))
    assert np.linalg.norm(np.cross(x0[-1, 1], x1[0, 1])) > 1e-4


def test_an_angled_welded_frame_turns_rigidly_with_its_clamp():
    # an L: rod 0 up z, rod 1 along x from its top, sections at right angles; the clamp
    # turned a quarter turn about y carries the whole frame with it, strain free
    rods = [_segment([0, 0, 0], [0, 0, 0.5], [1.0, 0, 0]), _segment([0, 0, 0.5], [0.5, 0, 0.5], [0, 0, -1.0])]
    b0 = cj.Boundary.free(rods[0].reference).clamp(0).rotate(0, [0, np.pi / 2, 0], directors=("d0", "d1", "d2"))
    system = cj.join_rods(rods, [b0, cj.Boundary.free(rods[1].reference)],
                          joints=[cj.Joint("welded", (1, "start"), (0, "end"))])
    sol = cj.solve_equilibrium(system.rod, system.boundary)
    assert bool(sol.converged)
    Q = np.array([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]])  # a quarter turn about y
    X0 = np.asarray(system.rod.reference.nodes)
    # zero strain is an exact equilibrium: Newton reaches it to round-off
    np.testing.assert_allclose(np.asarray(sol.X), X0 @ Q.T, atol=1e-10)
    # strains at the Newton tolerance (~1e-8) leave an energy ~ E V eps^2 ~ 1e-16 E V
    EV = float(system.rod.material.young) * H * H * 1.0
    assert float(cj.strain_energy(system.rod, sol.X)) < 1e-14 * EV


def test_contact_leaves_out_the_elements_that_meet_at_a_joint():
    rods = [_segment([0, 0, 0], [0, 0, 0.5], [1.0, 0, 0]), _segment([0, 0, 0.5], [0.05, 0, 0.5], [0, 0, -1.0])]
    bcs = [cj.Boundary.free(r.reference) for r in rods]
    apart = cj.join_rods(rods, bcs, cj.Contact())
    with pytest.raises(ValueError, match=f"elements {N - 1} and {N + 1} interpenetrate"):  # at the corner
        check_feasible(apart.rod, apart.boundary.contact, apart.rod.reference.nodes)
    system = cj.join_rods(rods, bcs, cj.Contact(), joints=[cj.Joint("pinned", (0, "end"), (1, "start"))])
    contact = system.boundary.contact
    check_feasible(system.rod, contact, system.rod.reference.nodes)
    i, j, on = (np.asarray(v) for v in _contact_pairs(system.rod, contact, system.rod.reference.nodes[:, 0]))
    checked = {(int(a), int(b)) for a, b, c in zip(i, j, on) if c}
    # rod 1 (elements N+1 to 2N) is 0.05 m long, 10 tube radii: pairs whose arclengths to
    # the corner add up to less than exclude = 4 r = 0.02 m are left out, the rest checked
    assert (N - 1, N + 1) not in checked and (N - 1, N + 2) not in checked
    assert (N - 1, 2 * N) in checked and (0, N + 1) in checked
    assert all(b > N >= a for a, b in checked)  # across the rods only (no self-contact asked)


def test_vibration_of_joined_rods_in_their_reduced_coordinates():
    # welded, two collinear halves are one cantilever; pinned between two clamped halves,
    # the hinge's mirror symmetry splits the spectrum into the half rod's with its free end's
    # centroid held along the axis (symmetric modes) and held across it (antisymmetric)
    halves = [_segment([0, 0, 0], [0, 0, 0.5], [1.0, 0, 0]), _segment([0, 0, 0.5], [0, 0, 1.0], [1.0, 0, 0])]
    free = [cj.Boundary.free(r.reference) for r in halves]
    one = cj.make_rod(cj.straight_rod(2 * N, 1.0, H, H), k=0.1)
    b_one = cj.Boundary.free(one.reference).clamp(0)
    welded = cj.join_rods(halves, [free[0].clamp(0), free[1]], joints=[cj.Joint("welded", (0, "end"), (1, "start"))])
    vib = cj.natural_frequencies(welded.rod, welded.boundary, welded.rod.reference.nodes)
    ref = cj.natural_frequencies(one, b_one, one.reference.nodes)
    w2, w2_ref = np.asarray(vib.omega2), np.asarray(ref.omega2)
    # dense symmetric eigen-solves of one matrix pencil assembled in two orders: round-off
    # of eps x the largest eigenvalue in every eigenvalue (measured 5e-16 of it)
    scale = np.max(np.abs(w2_ref))
    assert w2.shape == w2_ref.shape
    np.testing.assert_allclose(w2, w2_ref, rtol=0, atol=1e-12 * scale)
    # the modes carry the followers: the joint is one section, and each is a mode of the
    # single rod (its pencil's residual at round-off of the largest term)
    K, M = (np.asarray(a) for a in eqx.filter_jit(cj.free_matrices)(one, b_one, one.reference.nodes))
    for k in range(6):
        a, b = (np.asarray(x) for x in welded.split(vib.modes[k]))
        np.testing.assert_allclose(a[-1], b[0], atol=1e-14 * np.max(np.abs(a)))
        v = np.concatenate([a, b[1:]]).reshape(-1)[np.asarray(b_one.free_index)]
        r = K @ v - w2[k] * (M @ v)
        assert np.linalg.norm(r) < 1e-9 * np.linalg.norm(K) * np.linalg.norm(v)
    pinned = cj.join_rods(halves, [free[0].clamp(0), free[1].clamp(-1)],
                          joints=[cj.Joint("pinned", (0, "end"), (1, "start"))])
    w2 = np.asarray(cj.natural_frequencies(pinned.rod, pinned.boundary, pinned.rod.reference.nodes).omega2)
    half, b_half = halves[0], free[0].clamp(0)
    split = np.sort(np.concatenate([np.asarray(cj.natural_frequencies(half, b_half.fix(-1, "d0", held),
                                                                      half.reference.nodes).omega2)
                                    for held in ("z", ["x", "y"])]))
    assert w2.shape == split.shape
    np.testing.assert_allclose(w2, split, rtol=0, atol=1e-12 * np.max(np.abs(w2)))
    assert w2[0] > 10 * w2_ref[0]  # held at both ends: stiffer than the cantilever


def test_joints_refuse_what_they_cannot_do():
    rods = [_segment([0, 0, 0], [0, 0, 0.5], [1.0, 0, 0]), _segment([0, 0, 0.5], [0, 0, 1.0], [1.0, 0, 0])]
    clamped = [cj.Boundary.free(r.reference).clamp(0) for r in rods]
    with pytest.raises(ValueError, match="joint kind must be one of"):
        cj.Joint("glued", (0, "end"), (1, "start"))
    with pytest.raises(ValueError, match="joint a must be"):
        cj.Joint("welded", (0, "middle"), (1, "start"))
    with pytest.raises(ValueError, match="names rod 2"):
        cj.join_rods(rods, clamped, joints=[cj.Joint("welded", (0, "end"), (2, "start"))])
    # both ends of a joint held: which one leads is undetermined
    with pytest.raises(ValueError, match="more than one of them has prescribed"):
        cj.join_rods(rods, clamped, joints=[cj.Joint("welded", (0, "start"), (1, "start"))])
    with pytest.raises(ValueError, match="a loop of joints"):
        cj.join_rods(rods, clamped, joints=[cj.Joint("pinned", (0, "end"), (1, "start"))] * 2)
    system = cj.join_rods(rods, clamped, joints=[cj.Joint("welded", (0, "end"), (1, "end"))])
    with pytest.raises(ValueError, match="joints tie nodes that are not neighbours"):
        cj.solve_equilibrium(system.rod, system.boundary, tangent="hessian")
    with pytest.raises(ValueError, match="simulate does not take joints yet"):
        cj.simulate(system.rod, system.boundary, t1=1e-3)


def test_a_ring_welded_end_to_start_pinched_converges_to_the_closed_form():
    # a full circle joined to itself, held at node 0 and pulled at the opposite point by
    # P (in its plane): the linear ring's diametral stretch is P R^3 / EI (pi/4 - 2/pi)
    R, P_rel = 1.0, 1e-4

    def stretch(n):
        ref = cj.arc_rod(n, R, 2 * np.pi, H, H)
        rod = cj.make_rod(ref, k=0.1)
        EI = float(cj.bending_stiffness(rod))
        b = cj.Boundary.free(ref).load(n // 2, "d0", [P_rel * EI / R**2, 0, 0]).fix(0, "d0").fix(0, "d1", "y")
        for i in range(1, n):
            b = b.fix(i, "d0", "z")
        ring = cj.join_rods([rod], [b], joints=[cj.Joint("welded", (0, "end"), (0, "start"))])
        sol = cj.solve_equilibrium(ring.rod, ring.boundary)
        assert bool(sol.converged) and int(sol.negative_eigenvalues) == 0
        X = np.asarray(sol.X)
        # closed: one section (to the round-off 2e-16 of the reference circle's closure,
        # which the weld's map carries)
        np.testing.assert_allclose(X[-1], X[0], atol=1e-14)
        return X[n // 2, 0, 0] - 2 * R

    exact = P_rel * R * (np.pi / 4 - 2 / np.pi)
    d16, d32 = stretch(16), stretch(32)
    # second order in the element length (chords of the circle): the error falls ~4x
    ratio = (exact - d16) / (exact - d32)
    assert 3.5 < ratio < 4.7
    # Richardson's extrapolation removes the h^2 term: the rest (the next order, ~ the
    # square of the 13 % error at N = 16, and shear and extension ~ (H/R)^2) measured 0.3 %
    assert (d32 + (d32 - d16) / 3) == pytest.approx(exact, rel=1e-2)
