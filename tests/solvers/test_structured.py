"""Issue 9: the structured O(N) exact tangent (the sharded sweep: test_batch_sharding.py)."""


import jax
import jax.numpy as jnp
import lineax as lx
import numpy as np
import pytest

import cosserat_jax as cj
from cosserat_jax import paper as problems
from cosserat_jax._static import (
    STRUCTURED_THRESHOLD,
    choose_solver,
    default_scales,
    residual,
    tangent,
    to_unknowns,
)

N_BIG = 12  # 9 * 13 - 5 = 112 free unknowns: above STRUCTURED_THRESHOLD, so "auto" is structured
P_BIG = 1.0e6  # P / (mu* A) = 0.01 on the paper's rod: a large deflection


@jax.jit
def _both_tangents(rod, b, X, lam):
    sc = default_scales(rod)
    args = (rod, b, lam, sc)
    u = to_unknowns(b, sc, X, lam)
    _, lin = jax.linearize(lambda v: residual(v, args), u)
    return tangent(u, args), cj.tangent_blocks(lin, b.n_nodes, b.free_index, b.fixed).as_dense()


def _blocks_vs_dense(rod, b, X, lam):
    K, full = map(np.asarray, _both_tangents(rod, b, X, jnp.asarray(lam)))
    free, fixed = np.asarray(b.free_index), np.flatnonzero(b.fixed.reshape(-1))
    return K, full[np.ix_(free, free)], full[np.ix_(fixed, fixed)], full[np.ix_(fixed, free)]


def _perturbed(rod, seed, size=0.02):
    # any state will do: the tangent identity holds everywhere, not only at equilibria
    rng = np.random.default_rng(seed)
    return rod.reference.nodes + size * jnp.asarray(rng.normal(size=rod.reference.nodes.shape))


def test_coloured_probes_recover_the_dense_tangent():
    # the partial clamp: mixed free/prescribed components at node 0
    rod = problems.paper_rod(4)
    b = problems.cantilever_boundary(rod.reference, 1.0e5, 60.0)
    K, Ks, fixed_block, coupling = _blocks_vs_dense(rod, b, _perturbed(rod, 0), 1.0)
    # the same second derivatives by two association orders: round-off of the O(1) entries
    np.testing.assert_allclose(Ks, K, rtol=0, atol=1e-13 * np.abs(K).max())
    np.testing.assert_array_equal(fixed_block, np.eye(fixed_block.shape[0]))
    np.testing.assert_array_equal(coupling, 0.0)


def test_coloured_probes_with_rotated_end_frames():
    # an end frame rotated by lam * omega, so the local components of the free d0* there
    # are not the global ones; checked half-way through the rotation
    rod = problems.paper_rod(4)
    omega = jnp.array([0.0, 0.0, 0.3])
    b = (cj.Boundary.free(rod.reference).clamp(0).fix(-1, "d0", [0, 1])
         .rotate(-1, omega, directors=("d0", "d1", "d2")).fix(-1, "d1", [1, 2]).fix(-1, "d2", [0, 2]))
    K, Ks, _, _ = _blocks_vs_dense(rod, b, _perturbed(rod, 1), 0.5)
    np.testing.assert_allclose(Ks, K, rtol=0, atol=1e-13 * np.abs(K).max())


def test_structured_newton_and_its_adjoint_equal_the_dense_ones():
    rod = problems.paper_rod(N_BIG)
    # P / (mu* A) = 0.004: below branch I's fold of N = 12 (between 0.005 and 0.01), past
    # which the fixed increments snap to a state that depends on the path they take
    b = problems.cantilever_boundary(rod.reference, 0.4 * P_BIG, 90.0)
    assert b.n_free > STRUCTURED_THRESHOLD

    def tip(load, kind):
        s = cj.solve_equilibrium(rod, b, load=load, stepping=cj.LoadStepping(steps=4), check=None, tangent=kind)
        return s.X[-1, 0, 2], s

    one = jnp.asarray(1.0)
    (_, dense), g_dense = jax.value_and_grad(tip, has_aux=True)(one, "dense")
    # the implicit adjoint solves the transposed tangent with BlockTridiagonal.transpose
    (_, structured), g_struct = jax.value_and_grad(tip, has_aux=True)(one, "structured")
    # BlockNewton: the element-Hessian tangent, its implicit adjoint by BlockTridiagonal
    (_, hessian), g_hess = jax.value_and_grad(tip, has_aux=True)(one, "hessian")
    assert bool(dense.converged) and bool(structured.converged) and bool(hessian.converged)
    # the element-Hessian Newton takes the dense one's steps (both apply them with their
    # rotations exact, `masked_retraction`); optimistix.Newton's are additive, so its path differs
    assert int(hessian.iterations) == int(dense.iterations)
    assert int(hessian.load_steps) == int(dense.load_steps)
    for other, g in ((structured, g_struct), (hessian, g_hess)):
        # Newton tolerance 1e-10 on the scaled unknowns; the linear solves differ by
        # round-off, which the last quadratic step squares away: agreement to ~1e-13 m
        np.testing.assert_allclose(other.X, dense.X, rtol=0, atol=1e-11)
        # one linear solve each on the same converged state: round-off of a well-conditioned solve
        np.testing.assert_allclose(float(g), float(g_dense), rtol=1e-10)
    # "auto" picks the element-Hessian path here, the dense one for a small rod
    assert isinstance(choose_solver(b, None, "auto"), cj.BlockNewton)
    small = problems.cantilever_boundary(problems.paper_rod(2).reference, P_BIG, 90.0)
    assert isinstance(choose_solver(small, None, "auto"), cj.DenseNewton)


def test_bad_tangent_choice_and_operator_size_are_reported():
    rod = problems.paper_rod(2)
    b = problems.cantilever_boundary(rod.reference, P_BIG, 90.0)
    with pytest.raises(ValueError, match="tangent must be"):
        cj.solve_equilibrium(rod, b, tangent="banded")
    op = lx.MatrixLinearOperator(jnp.eye(3))
    with pytest.raises(ValueError, match="free unknowns"):
        cj.BlockTridiagonal.for_boundary(b).init(op, {})
    with pytest.raises(ValueError, match="probe_batch"):
        cj.tangent_blocks(lambda v: v, b.n_nodes, b.free_index, b.fixed, probe_batch=4)


def test_element_hessian_blocks_equal_the_coloured_probes():
    # issue 27 item 4: the element Hessians plus the end moment's work, transformed to the
    # scaled unknowns through rotated end frames, against the 27 probes of the residual
    from cosserat_jax._static.hessian import masked_probe_blocks, masked_tangent_blocks
    from cosserat_jax._static.scaling import masked_unknowns

    rod = problems.paper_rod(4)
    omega = jnp.array([0.0, 0.0, 0.3])
    b = (cj.Boundary.free(rod.reference).clamp(0).rotate(-1, omega, directors=("d0", "d1", "d2"))
         .fix(-1, "d1", [1, 2]).moment(-1, jnp.array([0.0, 2.0e3, 1.0e3])).load(2, "d0", jnp.array([1e4, 0, 0])))
    X, lam = _perturbed(rod, 2), jnp.asarray(0.7)
    probes, free = cj.tangent_blocks_at(rod, b, X, lam)
    sc = default_scales(rod)
    b_all = b.all_free()
    free_flat = free.reshape(-1)
    u = masked_unknowns(b_all, sc, X, lam)
    hess = jax.jit(masked_tangent_blocks)(u, (rod, b_all, lam, sc, free_flat))
    K = np.asarray(probes.as_dense())
    # the same second derivatives by two association orders: round-off of the O(1) entries
    np.testing.assert_allclose(np.asarray(hess.as_dense()), K, rtol=0, atol=1e-12 * np.abs(K).max())
    # tangent="probes" hands BlockNewton the probes' blocks of the masked residual
    probe_blocks = jax.jit(masked_probe_blocks)(u, (rod, b_all, lam, sc, free_flat))
    np.testing.assert_allclose(np.asarray(probe_blocks.as_dense()), K, rtol=0, atol=1e-12 * np.abs(K).max())
    assert isinstance(choose_solver(b, None, "probes"), cj.BlockNewton)


def test_element_hessians_equal_the_hessian_of_the_element_energy():
    # `_element_hessians` assembles A^T W_FF A + Psi_dd through Fbar (47); the oracle is
    # jax.hessian of `element_energy` itself in the 18 nodal components, for materials and
    # Psi other than the paper's, an inert padding element and an inadmissible one
    from cosserat_jax._misc.buckets import padded_elements
    from cosserat_jax._model.energy import element_energy
    from cosserat_jax._model.kinematics import element_directors
    from cosserat_jax._model.material import material_axis
    from cosserat_jax._padding import pad_rod
    from cosserat_jax._static.hessian import _element_hessians

    def oracle(rod, X):
        def energy(pair, length, eref, material, psi_e):
            return element_energy(element_directors(pair.reshape(2, 3, 3), length[None])[0], eref, material, psi_e)

        pairs = jnp.concatenate([X[:-1], X[1:]], axis=1).reshape(-1, 18)
        el = rod.reference.elements
        return jax.vmap(jax.hessian(energy), in_axes=(0, 0, 0, material_axis(rod.material), 0))(
            pairs, el.length, el, rod.material, rod.psi)

    ref = problems.paper_rod(3).reference
    neo = cj.make_rod(ref, cj.NeoHookean())
    rods = {
        "neo-Hookean, paper Psi": neo,
        "St Venant-Kirchhoff, quadratic Psi": cj.make_rod(ref, cj.StVenantKirchhoff(),
                                                          constants=neo.psi.as_quadratic(ref)),
        "padded to its bucket": pad_rod(neo, padded_elements(3)),
    }
    for name, rod in rods.items():
        X = _perturbed(rod, 3, size=0.01)
        H, H_ref = np.asarray(_element_hessians(rod, X)), np.asarray(oracle(rod, X))
        assert np.abs(H_ref).max() > 0, name
        # two association orders of the same second derivatives: round-off of the largest entry
        np.testing.assert_allclose(H, H_ref, rtol=0, atol=1e-12 * np.abs(H_ref).max(), err_msg=name)
    # an element turned inside out (J < 0): element_energy is +inf there, its Hessian zero
    X = neo.reference.nodes.at[1, 0, 2].set(-0.5)
    H = np.asarray(_element_hessians(neo, X))
    H_ref = np.asarray(oracle(neo, X))
    assert not np.any(H[0]) and not np.any(H_ref[0]) and np.all(np.isfinite(H))
    np.testing.assert_allclose(H, H_ref, rtol=0, atol=1e-12 * np.abs(H_ref).max())
