"""Issue 27 (O(N) stability): the inertia and lowest eigenpairs of the block-tridiagonal
tangent (block LDL^T, spectrum slicing, shift-invert subspace iteration) against the dense
eigen-analysis, on random matrices and on the rod's tangents through a fold, in Fig. 7's
compression and in buckling."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import cosserat_jax as cj
from cosserat_jax import paper
from cosserat_jax._solver.block_tridiagonal import TangentBlocks
from cosserat_jax._solver.spectrum import count_below, coupled_count_below, lowest_eigenpairs
from cosserat_jax._static import EIGEN_THRESHOLD
from cosserat_jax._static.spectrum import tangent_blocks_at

count_jit = jax.jit(count_below)
lowest_jit = jax.jit(lowest_eigenpairs, static_argnums=2)


def _random_blocks(seed, n=7, b=9, fixed=0.2, spread=3.0):
    """A random symmetric block-tridiagonal matrix with identity rows and columns at a
    random fifth of its components (as a prescribed component of the tangent), and its
    dense free block."""
    rng = np.random.default_rng(seed)
    diag = rng.normal(size=(n, b, b)) * spread
    diag = diag + np.swapaxes(diag, 1, 2)
    upper = rng.normal(size=(n - 1, b, b))
    free = rng.random((n, b)) > fixed
    f = free.astype(float)
    diag = diag * f[:, :, None] * f[:, None, :] + np.stack([np.diag(1.0 - x) for x in f])
    upper = upper * f[:-1, :, None] * f[1:, None, :]
    blocks = TangentBlocks(diag=jnp.asarray(diag), upper=jnp.asarray(upper),
                           lower=jnp.asarray(np.swapaxes(upper, 1, 2)))
    K = np.asarray(blocks.as_dense())
    sel = free.reshape(-1)
    return blocks, jnp.asarray(free), K[np.ix_(sel, sel)]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_count_below_is_the_dense_inertia(seed):
    blocks, free, Kf = _random_blocks(seed)
    w = np.linalg.eigvalsh(Kf)
    # shifts between the eigenvalues (a Sturm count is exact away from them; the gaps
    # here are >> the round-off of the elimination, ~1e-14 of the spectrum's width)
    mids = 0.5 * (w[1:] + w[:-1])
    for s in np.concatenate([[w[0] - 1.0], mids[::5], [w[-1] + 1.0]]):
        assert int(count_jit(blocks, free, s)) == int(np.sum(w < s))


@pytest.mark.parametrize("seed", [0, 1])
def test_coupled_count_is_the_dense_inertia_of_the_coupled_matrix(seed):
    # T plus a rank-deficient, indefinite coupling between distant free components (as
    # contact pairs couple distant nodes; a barrier's 12 x 12 Hessian has rank 1 to 3), with
    # a component coupled twice: Haynsworth's count equals the dense one at every shift
    blocks, free, _ = _random_blocks(seed, n=9)
    rng = np.random.default_rng(10 + seed)
    flat_free = np.flatnonzero(np.asarray(free).reshape(-1))
    index = np.concatenate([rng.choice(flat_free, 11, replace=False), flat_free[:1]])
    G = rng.normal(size=(index.size, 3))
    H = G @ np.diag([4.0, -2.0, 1.5]) @ G.T  # rank 3 of 12, two signs
    K = np.asarray(blocks.as_dense())
    np.add.at(K, (index[:, None], index[None, :]), H)
    sel = np.asarray(free).reshape(-1)
    w = np.linalg.eigvalsh(K[np.ix_(sel, sel)])
    count = jax.jit(coupled_count_below)
    mids = 0.5 * (w[1:] + w[:-1])
    for sigma in np.concatenate([[w[0] - 1.0, 0.0], mids[::4], [w[-1] + 1.0]]):
        # (away from the eigenvalues of K and of T: gaps >> the round-off ~1e-13 of both)
        assert int(count(blocks, free, jnp.asarray(index), jnp.asarray(H), sigma)) == int(np.sum(w < sigma))
    # the coupling changed the inertia somewhere (the test can tell them apart)
    wT = np.linalg.eigvalsh(np.asarray(blocks.as_dense())[np.ix_(sel, sel)])
    assert any(np.sum(w < t) != np.sum(wT < t) for t in mids)


def test_lowest_eigenpairs_equal_the_dense_ones_with_a_double_eigenvalue():
    blocks, free, Kf = _random_blocks(3)
    # a double eigenvalue (a symmetry, as the square section's bending pairs): the block
    # diagonal sum of two copies of one matrix
    n = blocks.diag.shape[0]
    d = jnp.concatenate([blocks.diag, blocks.diag])
    up = jnp.concatenate([blocks.upper, jnp.zeros((1, 9, 9)), blocks.upper])
    double = TangentBlocks(diag=d, upper=up, lower=jnp.swapaxes(up, 1, 2))
    free2 = jnp.concatenate([free, free])
    for bl, fr, k in ((blocks, free, 6), (double, free2, 6)):
        K = np.asarray(bl.as_dense())
        sel = np.asarray(fr).reshape(-1)
        w, V = np.linalg.eigh(K[np.ix_(sel, sel)])
        spec = lowest_jit(bl, fr, k)
        scale = np.abs(w).max()
        # eigenvalues to 1e-8 of the largest |eigenvalue| (the acceptance's bound; subspace
        # iteration after spectrum slicing gives ~1e-12 here)
        np.testing.assert_allclose(np.asarray(spec.values), w[:k], rtol=0, atol=1e-8 * scale)
        assert float(spec.scale) == pytest.approx(scale, rel=1e-6)
        assert int(spec.negative) == int(np.sum(w < 0))
        # the eigenvectors span the dense eigenspaces (a double eigenvalue has no unique
        # basis): the projection of each on the dense lowest k + 2 is 1
        vecs = np.asarray(spec.vectors).reshape(k, -1)[:, sel]
        proj = vecs @ V[:, : k + 2]
        np.testing.assert_allclose(np.linalg.norm(proj, axis=1), 1.0, atol=1e-8)
        assert np.all(np.asarray(spec.residual) < 1e-8)
    assert n == 7


def _dense_free(rod, b, X, lam):
    blocks, free = tangent_blocks_at(rod, b, X, lam)
    K = np.asarray(blocks.as_dense())
    sel = np.asarray(free).reshape(-1)
    return blocks, free, K[np.ix_(sel, sel)]


@pytest.mark.parametrize("n", [4, 8])
def test_inertia_along_branch_one_through_its_fold(n):
    # the paper's k: branch I meets its hour-glass limit point near P/(mu* A) = 0.0013 (N = 4)
    # .. 0.005 (N = 8); the arclength path passes it, so states on both sides are checked
    rod = paper.paper_rod(n)
    b = paper.cantilever_boundary(rod.reference, paper.load_unit(rod), 90.0)
    lp = cj.continue_load(rod, b, lam_stop=0.01, lam_scale=0.01, solver=cj.PseudoArclength(ds=0.05, max_points=40))
    assert lp.path.folds, "the path must cross the fold"
    seen = set()
    for X, lam in zip(lp.X, lp.lam):
        blocks, free, Kf = _dense_free(rod, b, X, lam)
        w = np.linalg.eigvalsh(Kf)
        spec = lowest_jit(blocks, free, 6)
        assert int(spec.negative) == int(np.sum(w < 0))
        np.testing.assert_allclose(np.asarray(spec.values), w[:6], rtol=0, atol=1e-8 * np.abs(w).max())
        seen.add(int(np.sum(w < 0)))
    assert {0, 1} <= seen  # stable before the fold, one negative eigenvalue after it


def test_inertia_in_compression_and_buckling():
    # Fig. 7 compression (P = 0.3 E A, stable with k = 0.001, two zero modes with k = 0) and
    # the straight compressed cantilever above its critical load (one negative eigenvalue)
    for k, zeros in ((0.001, 0), (0.0, 2)):
        rod, b, sol = paper.uniaxial(8, 0.3, tension=False, k=k)
        blocks, free, Kf = _dense_free(rod, b, sol.X, 1.0)
        w = np.linalg.eigvalsh(Kf)
        spec = lowest_jit(blocks, free, 6)
        scale = np.abs(w).max()
        assert int(spec.negative) == int(np.sum(w < -1e-12 * scale))
        np.testing.assert_allclose(np.asarray(spec.values), w[:6], rtol=0, atol=1e-8 * scale)
        assert int(np.sum(np.abs(np.asarray(spec.values)) <= 1e-11 * float(spec.scale))) == zeros
    rod = paper.paper_rod(8)
    b = paper.cantilever_boundary(rod.reference, 1.5 * paper.euler_load(rod), 0.0, planar=True)
    straight = cj.solve_equilibrium(rod, b, stepping=cj.LoadStepping(steps=4), throw=False)
    blocks, free, Kf = _dense_free(rod, b, straight.X, 1.0)
    w = np.linalg.eigvalsh(Kf)
    spec = lowest_jit(blocks, free, 6)
    assert int(np.sum(w < 0)) == int(spec.negative) == 1
    np.testing.assert_allclose(np.asarray(spec.values), w[:6], rtol=0, atol=1e-8 * np.abs(w).max())


def test_structured_check_in_the_solve_equals_the_dense_check():
    rod = paper.paper_rod(8)
    b = paper.cantilever_boundary(rod.reference, paper.load_unit(rod, 0.002), 90.0)
    dense = cj.solve_equilibrium(rod, b, check=cj.TangentCheck(method="dense"))
    fast = cj.solve_equilibrium(rod, b, check=cj.TangentCheck(method="structured"))
    assert bool(fast.converged) and int(fast.negative_eigenvalues) == int(dense.negative_eigenvalues) == 0
    scale = float(dense.tangent_scale)
    assert float(fast.tangent_scale) == pytest.approx(scale, rel=1e-6)
    np.testing.assert_allclose(np.asarray(fast.min_eigenvalues), np.asarray(dense.min_eigenvalues), rtol=0,
                               atol=1e-8 * scale)
    # the same equilibrium to Newton's tolerance (both end with a last Newton step)
    np.testing.assert_allclose(np.asarray(fast.X), np.asarray(dense.X), rtol=0, atol=1e-9)
    # the modes: the same up to sign (the square section's bending pairs are double, so
    # compare the subspaces: each of the first four fast modes lies in the span of the
    # dense lowest six)
    D = np.asarray(dense.null_modes).reshape(6, -1)
    F = np.asarray(fast.null_modes).reshape(6, -1)[:4]
    Q, _ = np.linalg.qr(D.T)
    np.testing.assert_allclose(np.linalg.norm(Q.T @ F.T, axis=0) / np.linalg.norm(F, axis=1), 1.0, atol=1e-6)


def _subspace_gap(A, B):
    """Largest principal-angle sine between the column spaces of A and B (orthonormalised)."""
    qa, _ = np.linalg.qr(A)
    qb, _ = np.linalg.qr(B)
    return np.linalg.norm(qa @ qa.T - qb @ qb.T, 2)


@pytest.mark.parametrize("support, n", [("cantilever", 32), ("free", 24)])
def test_lowest_vibration_modes_by_shift_invert_equal_the_dense_ones(support, n):
    # issue 27 item 3: above EIGEN_THRESHOLD free unknowns `modes=k` takes the O(N) path;
    # the oracle is the dense generalized eigh of the same K and M.  The free rod has six
    # rigid modes (w2 = 0 to round-off) below its flexible ones.
    from cosserat_jax.paper import _motion as motion

    rod = paper.paper_rod(n, 10.0)
    b = motion.support_boundary(rod, support)
    assert b.n_free > EIGEN_THRESHOLD
    k = 10
    fast = cj.natural_frequencies(rod, b, rod.reference.nodes, 0.0, modes=k)
    dense = cj.natural_frequencies(rod, b, rod.reference.nodes, 0.0)
    w2, w2_ref = np.asarray(fast.omega2), np.asarray(dense.omega2)
    scale = np.abs(w2_ref).max()
    # the acceptance: to 1e-8 of the largest eigenvalue's magnitude (measured ~1e-17)
    np.testing.assert_allclose(w2, w2_ref[:k], rtol=0, atol=1e-8 * scale)
    # the modes span the same subspaces: compare the first k modes where w2 has a gap
    gaps = np.flatnonzero(np.diff(w2_ref[: k + 1]) > 1e-3 * np.abs(w2_ref[: k + 1]).max()) + 1
    cut = int(gaps[-1]) if gaps.size else k
    A = np.asarray(fast.modes[:cut]).reshape(cut, -1).T
    B = np.asarray(dense.modes[:cut]).reshape(cut, -1).T
    # subspace iteration to a relative residual 1e-10 over a relative gap >= 1e-3
    assert _subspace_gap(A, B) < 1e-6
