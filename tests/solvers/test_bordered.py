"""Issue 27 item 2: the O(N) pseudo-arclength corrector (Keller's block elimination of the
bordered system) against the dense one; issue 28: with element-pair contact's coupling."""

import jax.numpy as jnp
import numpy as np
from helpers import pressed_hairpin

from cosserat_jax import contact_report
from cosserat_jax import paper as problems
from cosserat_jax._continuation.rod import (
    _blocks_for,
    load_residual_args,
    rod_residual,
    rod_residual_blocks,
    rod_residual_coupled_blocks,
    scaled_unknowns,
)
from cosserat_jax._solver.arclength import PseudoArclength, pseudo_arclength
from cosserat_jax._static import default_scales, to_state


def test_bordered_corrector_by_block_elimination_takes_the_dense_steps():
    # the paper's cantilever at N = 4 through branch I's fold: every step, the fold's
    # location and the eigenvalues along the path by both correctors
    rod = problems.paper_rod(4)
    b = problems.cantilever_boundary(rod.reference, 0.05 * problems.load_unit(rod), 90.0)
    scales = default_scales(rod)
    args = load_residual_args(rod, b, scales)
    u0 = scaled_unknowns(b, scales, rod.reference.nodes, 0.0)
    s = PseudoArclength(ds=0.05, ds_max=0.2, max_points=12)
    paths = [pseudo_arclength(rod_residual, u0, 0.0, args, lam_stop=1.0, solver=s, stop_at_first_fold=True,
                              tangent_blocks=blocks) for blocks in (None, rod_residual_blocks)]
    dense, bordered = paths
    assert dense.u.shape == bordered.u.shape and dense.u.shape[0] >= 4
    assert len(dense.folds) == 1  # the path reached branch I's fold (lam ~ 0.026 here)
    # Newton to tol 1e-10 from the same predictors: the two linear solves differ by
    # round-off, which each converged step carries at the 1e-12 level
    np.testing.assert_allclose(bordered.u, dense.u, rtol=0, atol=1e-10)
    np.testing.assert_allclose(bordered.lam, dense.lam, rtol=0, atol=1e-10)
    np.testing.assert_allclose(bordered.dlam_ds, dense.dlam_ds, rtol=0, atol=1e-10)
    # the lowest eigenvalues: dense eigvalsh against subspace iteration to 1e-11 of the scale
    scale = np.abs(dense.eigenvalues).max()
    np.testing.assert_allclose(bordered.eigenvalues, dense.eigenvalues, rtol=0, atol=1e-8 * scale)
    assert [p.kind for p in bordered.special] == [p.kind for p in dense.special]
    for p, q in zip(bordered.special, dense.special):
        # located to locate_tol = 1e-6 of the load scale by both; the brackets agree far better
        assert abs(p.lam - q.lam) <= 1e-6


def test_coupled_bordered_corrector_takes_the_dense_steps_into_self_contact():
    # Issue 28: the hairpin's legs pressed together (N = 8): the load path closes the legs
    # and goes on in self-contact.  The corrector by block elimination with the pairs'
    # coupling (Woodbury) and their count (Haynsworth) against the dense Jacobian of the
    # augmented system.  The rod continuations take it above STRUCTURED_THRESHOLD free
    # unknowns (N = 16 here), the test passes it at N = 8 to compile less.
    big = pressed_hairpin(6, 4)[1]
    assert _blocks_for(big, rod_residual_blocks, rod_residual_coupled_blocks) is rod_residual_coupled_blocks
    rod, b, contact, _ = pressed_hairpin(3, 2)
    assert _blocks_for(b, rod_residual_blocks, rod_residual_coupled_blocks) is None  # dense below
    scales = default_scales(rod)
    args = load_residual_args(rod, b, scales)
    u0 = scaled_unknowns(b, scales, rod.reference.nodes, 0.0)
    s = PseudoArclength(ds=0.1, ds_max=0.3, max_points=10)
    dense, coupled = (pseudo_arclength(rod_residual, u0, 0.0, args, lam_stop=1.0, solver=s, tangent_blocks=blocks)
                      for blocks in (None, rod_residual_coupled_blocks))
    assert dense.u.shape == coupled.u.shape == (10, u0.shape[0])
    gaps = [float(contact_report(rod, contact, to_state(b, scales, jnp.asarray(u), lam)).min_gap)
            for u, lam in zip(coupled.u, coupled.lam)]
    # the last points are in contact (inside d_hat), every one feasible
    assert min(gaps) > 0 and sum(g < float(contact.d_hat) for g in gaps) >= 3
    # as above: the two linear solves differ by round-off (measured 7e-16)
    np.testing.assert_allclose(coupled.u, dense.u, rtol=0, atol=1e-10)
    np.testing.assert_allclose(coupled.lam, dense.lam, rtol=0, atol=1e-10)
    # subspace iteration with Woodbury's solves against eigvalsh, 1e-8 of the scale
    # (measured 4e-11)
    scale = np.abs(dense.eigenvalues).max()
    np.testing.assert_allclose(coupled.eigenvalues, dense.eigenvalues, rtol=0, atol=1e-8 * scale)
    # the coupling carries the contact's stiffness at the last point, well above the
    # agreement's bound: the comparison above exercises it
    _, _, (_, H) = rod_residual_coupled_blocks(jnp.asarray(coupled.u[-1]), coupled.lam[-1], args)
    assert float(jnp.max(jnp.abs(H))) > 1e-3 * scale
