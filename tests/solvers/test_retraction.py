"""Issue 27 item 5: Newton's steps and the load predictor applied with their rotations exact
(`masked_retraction`): a rotation of the rod is carried exactly where the additive step
stretches it, the update is the additive one to first order (so Newton keeps its fixed
points), and the cantilever reaches the same equilibrium in fewer iterations."""

import jax.numpy as jnp
import numpy as np

import cosserat_jax as cj
from cosserat_jax import paper as problems
from cosserat_jax._static.retraction import masked_retraction, rotate
from cosserat_jax._static.scaling import masked_state, masked_unknowns
from cosserat_jax._static.solve import choose_solver, solve_arguments


def _args(rod, boundary):
    b_all, free, _, scales, *_ = solve_arguments(rod, boundary, choose_solver(boundary, None))
    return b_all, scales, free


def _rodrigues(axis, angle):
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def test_a_rotation_of_the_rod_is_applied_exactly_where_the_additive_step_stretches_it():
    # the straight rod (along e3, node 0 at the origin) turned by 0.4 rad about e2, which is
    # normal to every chord: the additive step w x X lengthens every chord and director by
    # 1/cos-like amounts (|w|^2 / 2 = 8 %), the retraction gives Rodrigues' rotation itself
    rod = problems.paper_rod(4)
    b = cj.Boundary.free(rod.reference).fix(0, "d0", [0, 1, 2])
    b_all, scales, free = _args(rod, b)
    X = rod.reference.nodes
    w = np.array([0.0, 0.4, 0.0])
    X_add = X + np.cross(w, np.asarray(X))
    exact = np.asarray(X) @ _rodrigues(w, 0.4).T
    lam = jnp.asarray(0.0)
    u, u_add = (masked_unknowns(b_all, scales, Y, lam) for Y in (X, jnp.asarray(X_add)))
    X_ret = masked_state(b_all, scales, free, masked_retraction(u, u_add, (rod, b_all, lam, scales, free)), lam)
    # round-off of the rotations and of the tridiagonal fit of the centroids, whose free
    # nodes keep a weight FREE_ANCHOR = 1e-12 on their additive values (moving them by
    # ~1e-12 N^2 of the 0.08 m defect: ~1e-12 m)
    np.testing.assert_allclose(np.asarray(X_ret), exact, rtol=0, atol=1e-12)
    assert np.abs(X_add - exact).max() > 0.05
    # Rodrigues' formula itself, at a small angle (its series branch) and at a large one
    for angle in (1e-7, 2.5):
        R = _rodrigues([1.0, 2.0, -0.5], angle)
        v = np.array([0.3, -1.0, 2.0])
        wv = angle * np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1.0, 2.0, -0.5])
        np.testing.assert_allclose(np.asarray(rotate(jnp.asarray(wv), jnp.asarray(v))), R @ v, rtol=0, atol=1e-15)


def test_the_retraction_is_the_additive_step_to_first_order_and_keeps_prescribed_values():
    rod = problems.paper_rod(4)
    b = problems.cantilever_boundary(rod.reference, problems.load_unit(rod, 0.01), 90.0)
    b_all, scales, free = _args(rod, b)
    lam = jnp.asarray(1.0)
    args = (rod, b_all, lam, scales, free)
    X = rod.reference.nodes + 0.01 * jnp.asarray(np.random.default_rng(0).normal(size=rod.reference.nodes.shape))
    u = masked_unknowns(b_all, scales, X, lam)
    v = jnp.asarray(np.random.default_rng(1).normal(size=u.shape))
    gaps = []
    for h in (1e-2, 5e-3, 2.5e-3):
        u_next = u + h * v
        out = masked_retraction(u, u_next, args)
        gaps.append(float(jnp.max(jnp.abs(out - u_next))))
        # prescribed components are those of the additive update, exactly
        np.testing.assert_array_equal(np.asarray(out)[~np.asarray(free)], np.asarray(u_next)[~np.asarray(free)])
    # second order: halving the step quarters the difference (to the O(h^3) remainder)
    for big, small in zip(gaps, gaps[1:]):
        assert 3.6 < big / small < 4.4
    assert gaps[0] > 1e-6  # (the retraction does act)


def test_newton_with_the_retraction_reaches_the_same_equilibrium_in_fewer_iterations():
    # the N = 8 cantilever at P / (mu* A) = 0.003 (below its fold near 0.0031): the default
    # Newton (rotations exact, with the predictor's error control) against the additive one
    rod = problems.paper_rod(8)
    b = problems.cantilever_boundary(rod.reference, problems.load_unit(rod, 0.003), 90.0)
    rotating = cj.solve_equilibrium(rod, b, load=1.0)
    additive = cj.solve_equilibrium(rod, b, load=1.0, solver=cj.DenseNewton(rtol=1e-10, atol=1e-10))
    assert bool(rotating.converged) and bool(additive.converged)
    # two Newton solves of one equilibrium to the tolerance 1e-10 of the scaled unknowns
    np.testing.assert_allclose(np.asarray(rotating.X), np.asarray(additive.X), rtol=0, atol=1e-10)
    # measured 20 against 29
    assert int(rotating.iterations) < 0.8 * int(additive.iterations)
