"""Issue 27 item 9: the reactions at the held ends and the section resultants (143)-(144)
balance the applied loads.

Oracle: statics of the free body.  A rod clamped at node 0 and loaded only by the dead
force ``F`` at its last centroid has the reaction ``-F`` and the reaction moment
``-(x_N - x_0) x F`` at the clamp, and every section carries the force ``F`` and the moment
``(x_N - x_i) x F`` of the load beyond it, in every deformed state (large rotations
included).  Tolerance 1e-10 relative: the balance is exact up to the free residual left by
Newton (about 1e-13 of the load here) and float64 round-off in sums over the nodes.
"""

import numpy as np
import pytest

import cosserat_jax as cj
from cosserat_jax import paper
from cosserat_jax._postprocess import end_reactions, section_forces

TOL = 1e-10


def _cantilever():
    # below the N = 8 rod's fold at 0.0027 (paper's k): a stable state of large rotation
    rod = paper.paper_rod(8)
    P = paper.load_unit(rod, 0.002)
    return rod, paper.cantilever_boundary(rod.reference, P, 60.0)


def _curved():
    # a quarter circle clamped at its start and loaded out of its plane and along it
    ref = cj.arc_rod(8, radius=1.0, angle=np.pi / 2, height=0.05, width=0.05)
    rod = cj.make_rod(ref, cj.MooneyRivlin(1.0e9, 0.3), k=paper.HOURGLASS_CONTROL_K)
    F = np.array([2.0e3, -1.0e3, 3.0e3])
    return rod, cj.Boundary.free(ref).clamp(0).load(-1, "d0", F)


@pytest.mark.parametrize("problem", [_cantilever, _curved], ids=["cantilever", "curved"])
def test_reactions_and_section_forces_balance_the_load(problem):
    rod, b = problem()
    sol = cj.solve_equilibrium(rod, b)
    assert bool(sol.converged)
    X = np.asarray(sol.X)
    F = np.asarray(b.loads[-1, 0])
    assert np.linalg.norm(np.asarray(b.loads[:-1])) == 0 and np.linalg.norm(np.asarray(b.loads[-1, 1:])) == 0
    arm = X[-1, 0] - X[:, 0]                         # (N+1, 3) from each centroid to the load
    scale_f, scale_m = np.linalg.norm(F), np.linalg.norm(F) * np.max(np.linalg.norm(arm, axis=1))
    # the deformation is large: the moment arm turned away from the reference one
    ref_arm = np.asarray(rod.reference.nodes[-1, 0] - rod.reference.nodes[0, 0])
    assert np.linalg.norm(np.cross(arm[0], F) - np.cross(ref_arm, F)) > 1e-3 * scale_m

    (clamp,) = end_reactions(rod, b, sol.X)
    assert clamp["node"] == 0
    np.testing.assert_allclose(clamp["force"], -F, rtol=0, atol=TOL * scale_f)
    np.testing.assert_allclose(clamp["moment"], -np.cross(arm[0], F), rtol=0, atol=TOL * scale_m)

    sf = section_forces(rod, sol.X)
    np.testing.assert_allclose(np.asarray(sf["force"]), np.broadcast_to(F, X[:, 0].shape), rtol=0, atol=TOL * scale_f)
    np.testing.assert_allclose(np.asarray(sf["moment"]), np.cross(arm, F), rtol=0, atol=TOL * scale_m)


def test_a_held_load_acts_at_every_load_factor():
    # the curved rod's force held (`ramp=False`) is at load factor 0 what the ramped one is
    # at 1, and the reaction balances it there; with a second, ramped force G the load at
    # factor lam is F + lam G
    # (a tenth of the force: load stepping does not ramp a held load, and Newton takes this
    # one in a single step from the reference)
    rod, _ = _curved()
    F = 0.1 * np.array([2.0e3, -1.0e3, 3.0e3])
    free = cj.Boundary.free(rod.reference).clamp(0)
    held = free.load(-1, "d0", F, ramp=False)
    assert np.linalg.norm(np.asarray(held.loads)) == 0
    ref = cj.solve_equilibrium(rod, free.load(-1, "d0", F))
    sol = cj.solve_equilibrium(rod, held, load=0.0)
    # two Newton solves of one equilibrium (from different load paths): their tolerance
    np.testing.assert_allclose(np.asarray(sol.X), np.asarray(ref.X), atol=1e-9)
    (clamp,) = end_reactions(rod, held, sol.X, 0.0)
    np.testing.assert_allclose(clamp["force"], -F, rtol=0, atol=TOL * np.linalg.norm(F))
    G = np.array([-1.0e3, 0.0, 1.0e3])
    both = held.load(-1, "d0", G)
    (clamp,) = end_reactions(rod, both, cj.solve_equilibrium(rod, both, load=0.5).X, 0.5)
    np.testing.assert_allclose(clamp["force"], -(F + 0.5 * G), rtol=0, atol=TOL * np.linalg.norm(F))
    with pytest.raises(ValueError, match="held loads"):
        cj.simulate(rod, held, t1=1e-4)
