"""Issue 27 item 2: the O(N) pseudo-arclength corrector (Keller's block elimination of the
bordered system) against the dense one."""

import numpy as np

from cosserat_jax import paper as problems
from cosserat_jax._continuation.rod import (
    load_residual_args,
    rod_residual,
    rod_residual_blocks,
    scaled_unknowns,
)
from cosserat_jax._solver.arclength import PseudoArclength, pseudo_arclength
from cosserat_jax._static import default_scales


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
