"""The spectrum of a symmetric block-tridiagonal tangent in O(N).

The tangent of a rod is block tridiagonal (9 x 9 blocks, `TangentBlocks`).  Its symmetric
block factorisation ``K - sigma I = L D L^T`` -- ``D`` block diagonal, each pivot block a
Schur complement ``S_i = K_ii - K_{i,i-1} S_{i-1}^{-1} K_{i-1,i}`` -- costs O(N), and
Sylvester's law of inertia makes ``K - sigma I`` and ``D`` share their numbers of
negative, zero and positive eigenvalues.  Each pivot block is itself factored without
pivoting into scalar pivots, so the count of negative scalar pivots is the number of
eigenvalues of ``K`` below ``sigma`` (a Sturm count, as LAPACK's bisection for tridiagonal
matrices does it: a pivot smaller than `pivmin` in magnitude is replaced by ``-pivmin``,
which guards the singular pivots that occur exactly at folds and counts a zero eigenvalue
as "at or below sigma").

On that count rests everything else here: the number of negative eigenvalues of the
tangent (stability), the lowest eigenvalues by bisection on the count (spectrum slicing),
and their eigenvectors by shift-invert subspace iteration with a shift just below the
spectrum, where ``K - sigma I`` is positive definite and its block elimination stable.

Prescribed components are identity rows and columns of the padded tangent; they are
never shifted, so they contribute positive pivots only and the counts are those of the
free block.
"""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import jax.scipy.linalg
from jaxtyping import Array, Bool, Float, Int

from .block_tridiagonal import TangentBlocks


def _small_ldl(S, pivmin):
    """Unpivoted ``S = L diag(d) L^T`` of a small symmetric block (b, b), unrolled (no
    LAPACK call per block): the pivots ``d`` (b,) and ``S^{-1}`` from the factors.  A pivot
    of magnitude below `pivmin` is replaced by ``-pivmin``."""
    b = S.shape[0]
    rows = jnp.arange(b)
    A, L, d = S, jnp.eye(b, dtype=S.dtype), []
    for j in range(b):
        p = A[j, j]
        p = jnp.where(jnp.abs(p) < pivmin, -pivmin, p)
        d.append(p)
        col = jnp.where(rows > j, A[:, j] / p, 0.0)
        L = L.at[:, j].add(col)
        A = A - p * jnp.outer(col, col)
    d = jnp.stack(d)
    # L = I + N with N strictly lower (nilpotent): L^{-1} = sum_k (-N)^k
    N = L - jnp.eye(b, dtype=S.dtype)
    Linv, term = jnp.eye(b, dtype=S.dtype), jnp.eye(b, dtype=S.dtype)
    for _ in range(b - 1):
        term = -term @ N
        Linv = Linv + term
    return d, Linv.T @ (Linv / d[:, None])


class BlockLDL(eqx.Module):
    """``K - sigma I = L D L^T`` of a symmetric block-tridiagonal matrix.

    Attributes:
        pivots: (n, b) the scalar pivots of the pivot blocks (their signs are the inertia).
        inverse: (n, b, b) the inverses ``S_i^{-1}`` of the pivot blocks.
        multipliers: (n, b, b) ``M_i = K_{i,i-1} S_{i-1}^{-1}`` (``M_0 = 0``).
    """

    pivots: Float[Array, "n b"]
    inverse: Float[Array, "n b b"]
    multipliers: Float[Array, "n b b"]

    def negative(self) -> Int[Array, ""]:
        """The number of eigenvalues below the shift (zero ones counted in)."""
        return jnp.sum(self.pivots < 0)

    def solve(self, rhs: Float[Array, "n b k"]) -> Float[Array, "n b k"]:
        """``(K - sigma I)^{-1} rhs`` for (n, b, k) right-hand sides."""

        def forward(z_prev, xs):
            M, r = xs
            z = r - M @ z_prev
            return z, z

        zero = jnp.zeros(rhs.shape[1:], rhs.dtype)
        _, z = jax.lax.scan(forward, zero, (self.multipliers, rhs))
        w = self.inverse @ z
        M_next = jnp.concatenate([self.multipliers[1:], jnp.zeros_like(self.multipliers[:1])])

        def backward(x_next, xs):
            M, wi = xs
            x = wi - jnp.swapaxes(M, -1, -2) @ x_next
            return x, x

        _, x = jax.lax.scan(backward, zero, (M_next, w), reverse=True)
        return x


def _shifted_diag(blocks: TangentBlocks, free: Bool[Array, "n b"], sigma):
    return blocks.diag - sigma * jax.vmap(jnp.diag)(free.astype(blocks.diag.dtype))


def block_ldl(blocks: TangentBlocks, free: Bool[Array, "n b"], sigma=0.0, pivmin=None) -> BlockLDL:
    """The factorisation `BlockLDL` of ``K - sigma I_free`` (the symmetric part of
    `blocks`; prescribed components, not free, are left unshifted).  `pivmin` defaults to
    ``eps`` times the Gershgorin bound of the spectrum."""
    diag = _shifted_diag(blocks, free, sigma)
    diag = 0.5 * (diag + jnp.swapaxes(diag, -1, -2))
    # K[i, i-1] of the symmetric part (lower[i-1] is K[i, i-1], upper[i-1]^T too)
    low = 0.5 * (blocks.lower + jnp.swapaxes(blocks.upper, -1, -2))
    low = jnp.concatenate([jnp.zeros_like(diag[:1]), low])
    pivmin = jnp.finfo(diag.dtype).eps * gershgorin_bound(blocks, free) if pivmin is None else pivmin

    def step(S_prev_inv, xs):
        K_ii, B = xs  # B = K[i, i-1]
        M = B @ S_prev_inv
        d, S_inv = _small_ldl(K_ii - M @ B.T, pivmin)
        return S_inv, (d, S_inv, M)

    b = diag.shape[-1]
    _, (d, S_inv, M) = jax.lax.scan(step, jnp.zeros((b, b), diag.dtype), (diag, low))
    return BlockLDL(pivots=d, inverse=S_inv, multipliers=M)


def coupled_count_below(blocks: TangentBlocks, free: Bool[Array, "n b"], index, H, sigma=0.0,
                        pivmin=None, ldl=None) -> Int[Array, ""]:
    """`count_below` of ``K = T + E H E^T``: a block-tridiagonal ``T`` (`blocks`) plus a
    coupling ``H`` (m, m, symmetric, possibly singular) at the flat components `index` (m,)
    (``E`` the identity's columns there; the pairs' coupling of contact, `CoupledFactor`), in
    O(n m) block solves and an m x m eigen-decomposition.

    Haynsworth's inertia additivity on the bordered matrix ``B = [[T - sigma, W], [W^T,
    -L^{-1}]]`` with ``H = V L V^T`` (its nonzero eigenvalues ``L``, ``W = E V``): the Schur
    complements of its two diagonal blocks give ``In(B) = In(T - sigma) + In(-C) =
    In(-L^{-1}) + In(K - sigma)`` with ``C = L^{-1} + W^T (T - sigma)^{-1} W``, so the count
    below `sigma` is ``neg(T - sigma) + pos(C) - pos(L)``.  A zero eigenvalue of ``H`` enters
    as a column of ``W`` that is zero with ``L^{-1} = 1``: it adds one to both ``pos(C)``
    and ``pos(L)``.  Needs ``T - sigma`` nonsingular (generic away from its eigenvalues).
    ``ldl``: the `block_ldl` of ``T - sigma`` where it is at hand.
    """
    ldl = block_ldl(blocks, free, sigma, pivmin) if ldl is None else ldl
    lam, V = jnp.linalg.eigh(0.5 * (H + H.T))
    nonzero = jnp.abs(lam) > 1e-13 * jnp.max(jnp.abs(lam), initial=0.0)
    n, b = free.shape
    m = index.shape[0]
    W = jnp.zeros((n * b, m), H.dtype).at[index].add(V) * nonzero
    Z = ldl.solve(W.reshape(n, b, m)).reshape(n * b, m)
    C = jnp.diag(jnp.where(nonzero, 1.0 / jnp.where(nonzero, lam, 1.0), 1.0)) + W.T @ Z
    positive_C = jnp.sum(jnp.linalg.eigvalsh(0.5 * (C + C.T)) > 0)
    positive_L = jnp.sum(jnp.where(nonzero, lam > 0, True))
    return ldl.negative() + positive_C - positive_L


def gershgorin_bound(blocks: TangentBlocks, free: Bool[Array, "n b"]) -> Float[Array, ""]:
    """``max_i sum_j |K_ij|`` over the free rows: a bound on the free block's ``|lambda|``."""
    rows = (jnp.sum(jnp.abs(blocks.diag), axis=-1)
            + jnp.concatenate([jnp.sum(jnp.abs(blocks.upper), axis=-1), jnp.zeros_like(blocks.diag[:1, :, 0])])
            + jnp.concatenate([jnp.zeros_like(blocks.diag[:1, :, 0]), jnp.sum(jnp.abs(blocks.lower), axis=-1)]))
    return jnp.max(jnp.where(free, rows, 0.0))


def count_below(blocks: TangentBlocks, free: Bool[Array, "n b"], sigma, pivmin=None) -> Int[Array, ""]:
    """How many eigenvalues of the free block lie below `sigma` (a zero one at `sigma`
    counted in): Sylvester's law on `block_ldl`."""
    return block_ldl(blocks, free, sigma, pivmin).negative()


# The signed logarithmic map of the spectrum's bracket: sigma(x) = sign(x) G (e^{c|x|} - 1) /
# (e^c - 1) on x in [-1, 1], fine near 0 and coarse near +-G, so that bisection in x
# finds eigenvalues to a relative precision, across the many decades a stiff rod's tangent
# spans (its lowest eigenvalues are ~1e-8 of the largest): 32 halvings give ~5e-8.
_LOG_SPAN = 60.0 * math.log(2.0)


def _sigma(x, G):
    return jnp.sign(x) * G * jnp.expm1(_LOG_SPAN * jnp.abs(x)) / math.expm1(_LOG_SPAN)


def _bisect(count_of, lo, hi, target, steps, G):
    """The bracket ``[sigma(lo), sigma(hi)]`` (x in [-1, 1], `_sigma`) of the `target`-th
    eigenvalue (1-based), ``count(sigma(lo)) < target <= count(sigma(hi))``, after `steps`
    halvings of ``[lo, hi]``: ``(x_lo, x_hi)``."""

    def body(_, bracket):
        a, b = bracket
        mid = 0.5 * (a + b)
        below = count_of(_sigma(mid, G)) >= target
        return jnp.where(below, a, mid), jnp.where(below, mid, b)

    return jax.lax.fori_loop(0, steps, body, (lo, hi))


def _largest_magnitude(apply, mask, steps=40):
    """The largest ``|eigenvalue|`` of the free block of the operator `apply` (``(n, b, k)
    -> (n, b, k)``) by `steps` Lanczos steps from a fixed start (extreme eigenvalues
    converge first; no reorthogonalisation is needed for them)."""
    n, b = mask.shape[:2]
    q = jax.random.normal(jax.random.PRNGKey(1), (n, b, 1), mask.dtype) * mask
    q = q / jnp.linalg.norm(q)

    def body(c, _):
        q, q_prev, beta = c
        w = apply(q) * mask
        alpha = jnp.sum(w * q)
        w = w - alpha * q - beta * q_prev
        beta_new = jnp.linalg.norm(w)
        return (w / jnp.where(beta_new > 0, beta_new, 1.0), q, beta_new), (alpha, beta_new)

    _, (alpha, beta) = jax.lax.scan(body, (q, jnp.zeros_like(q), jnp.zeros((), q.dtype)), None, length=steps)
    T = jnp.diag(alpha) + jnp.diag(beta[:-1], 1) + jnp.diag(beta[:-1], -1)
    return jnp.max(jnp.abs(jnp.linalg.eigvalsh(T)))


def matvec(blocks: TangentBlocks, x: Float[Array, "n b k"]) -> Float[Array, "n b k"]:
    """``K x`` for (n, b, k) vectors in the padded ordering."""
    out = blocks.diag @ x
    out = out.at[:-1].add(blocks.upper @ x[1:])
    return out.at[1:].add(blocks.lower @ x[:-1])


def _subspace_iteration(apply, rayleigh_ritz, mask, p, k, iterations, tol):
    """Subspace iteration with the operator `apply` on `p` vectors (a fixed random start,
    zero at prescribed components), a Rayleigh-Ritz projection each step, until the `k`
    wanted pairs' residuals are below `tol` or after `iterations` steps:
    ``(steps, theta (p,), V (n, b, p), residual (k,))``."""
    n, b = mask.shape[:2]
    X = jax.random.normal(jax.random.PRNGKey(0), (n, b, p), mask.dtype) * mask

    def cond(c):
        it, _, res = c
        return (it < iterations) & (jnp.max(res) > tol)

    def body(c):
        it, X, _ = c
        _, V, res = rayleigh_ritz(apply(X))
        return it + 1, V, res

    steps, X, _ = jax.lax.while_loop(cond, body, (0, X, jnp.full((k,), jnp.inf, X.dtype)))
    theta, V, res = rayleigh_ritz(X)
    return steps, theta, V, res


class Spectrum(eqx.Module):
    """The low end of a tangent's spectrum, from `lowest_eigenpairs`.

    Attributes:
        values: (k,) the lowest eigenvalues of the free block, ascending.
        vectors: (k, n, b) their orthonormal eigenvectors (zero at prescribed components).
        negative: the number of negative eigenvalues (inertia at 0, zero ones left out).
        scale: the largest ``|eigenvalue|`` (by Lanczos: to a relative ~1e-6 or better).
        residual: (k,) ``|K v - lambda v| / scale`` of each pair.
        iterations: the subspace iterations taken.
    """

    values: Float[Array, " k"]
    vectors: Float[Array, "k n b"]
    negative: Int[Array, ""]
    scale: Float[Array, ""]
    residual: Float[Array, " k"]
    iterations: Int[Array, ""]


class _Coupled(eqx.Module):
    """``(K - sigma I)^{-1}`` of ``K = T + E H E^T`` by Woodbury on ``T``'s `BlockLDL`
    (`CoupledFactor`'s identity, for the symmetric shifted matrix)."""

    ldl: BlockLDL
    index: jax.Array
    H: jax.Array
    Z: jax.Array
    lu: jax.Array  # the LU factors of I + H E^T Z (`jax.scipy.linalg.lu_factor`)
    pivots: jax.Array

    def solve(self, rhs):
        x0 = self.ldl.solve(rhs)
        flat = x0.reshape(-1, rhs.shape[-1])
        y = jax.scipy.linalg.lu_solve((self.lu, self.pivots), self.H @ flat[self.index])
        return (flat - self.Z @ y).reshape(rhs.shape)


def _coupled_solver(blocks, free, index, H, sigma, pivmin) -> _Coupled:
    ldl = block_ldl(blocks, free, sigma, pivmin)
    n, b = free.shape
    m = index.shape[0]
    E = jnp.zeros((n * b, m), H.dtype).at[index, jnp.arange(m)].set(1.0)
    Z = ldl.solve(E.reshape(n, b, m)).reshape(n * b, m)
    lu, pivots = jax.scipy.linalg.lu_factor(jnp.eye(m) + H @ Z[index])
    return _Coupled(ldl=ldl, index=index, H=H, Z=Z, lu=lu, pivots=pivots)


def lowest_eigenpairs(blocks: TangentBlocks, free: Bool[Array, "n b"], k: int, *, extra: int = 12,
                      iterations: int = 300, tol: float = 1e-11, bisections: int = 32,
                      coupling=None) -> Spectrum:
    """The `k` lowest eigenpairs of the symmetric block-tridiagonal `blocks` on its free
    components, in O(N) time and memory; with ``coupling = (index (m,), H (m, m))``, of
    ``T + E H E^T`` (element-pair contact: `coupled_count_below` counts, the shifted
    solves by Woodbury), in O(N m) more.

    1. ``|lambda|_max`` (the scale) by Lanczos steps on ``K``.
    2. ``lambda_1`` and ``lambda_k`` bracketed by bisection on the count (spectrum
       slicing), `bisections` halvings in the signed logarithmic map `_sigma` of the
       Gershgorin interval ``[-G, G]`` (relative precision ~5e-8).
    3. The shift ``s`` below ``lambda_1`` by half the width ``lambda_k - lambda_1``:
       ``K - s I`` is positive definite, its block elimination stable, and its inverse's
       largest eigenvalues are the wanted ones.  Subspace iteration with
       ``k + extra`` vectors and a Rayleigh-Ritz projection on ``K`` each step, until every
       pair's residual ``|K v - lambda v|`` is below ``tol`` times the scale (at most
       `iterations` steps; `Spectrum.residual` says what was reached).

    Where no eigenvalue lies below ``-1e-12 G`` (a stable state: the common case), steps 2-3
    reduce to the shift ``s = -1e-12 G``, which makes ``K - s I`` positive definite without
    the bisections (64 factorisations), and the count is 0 (an eigenvalue between
    ``-1e-12 G`` and 0 is a zero mode to the eigen-check); the ``extra`` vectors set the
    subspace iteration's rate, ``lambda_k / lambda_{k+extra+1}``.

    The number of negative eigenvalues is the count at ``-2 pivmin`` (a zero eigenvalue left
    out), or 0 where none lies below ``-1e-12 G``.  Everything is traced (one compiled
    program per shape).
    """
    n, b = free.shape
    G = gershgorin_bound(blocks, free)
    if coupling is None:
        count = lambda s: count_below(blocks, free, s, pivmin)
        factor = lambda s: block_ldl(blocks, free, s, pivmin)
        apply = lambda x: matvec(blocks, x)
    else:
        index, H = coupling
        H = 0.5 * (H + H.T)
        G = G + jnp.max(jnp.sum(jnp.abs(H), axis=1), initial=0.0)  # |T + E H E^T| <= |T| + |H|
        count = lambda s: coupled_count_below(blocks, free, index, H, s, pivmin)
        factor = lambda s: _coupled_solver(blocks, free, index, H, s, pivmin)

        def apply(x):
            flat = x.reshape(n * b, -1)
            return (matvec(blocks, x).reshape(n * b, -1).at[index].add(H @ flat[index])).reshape(x.shape)
    pivmin = jnp.finfo(blocks.diag.dtype).eps * G
    n_free = jnp.sum(free)
    mask = free[:, :, None].astype(blocks.diag.dtype)
    scale = jnp.maximum(_largest_magnitude(apply, mask), jnp.finfo(G.dtype).tiny)
    # The common case first: no eigenvalue below -1e-12 G (a stable state; |lambda| below
    # that is a zero mode to the eigen-check), where this factorisation is positive
    # definite, the one to iterate with, and there is no negative eigenvalue to count.
    ldl_pd = factor(-1e-12 * G)

    def bracketed(_):
        x1_lo, x1_hi = _bisect(count, -1.0, 1.0, 1, bisections, G)
        xk_lo, xk_hi = _bisect(count, x1_lo, 1.0, jnp.minimum(k, n_free), bisections, G)
        lo1, hi_k = _sigma(x1_lo, G), _sigma(xk_hi, G)
        # below lambda_1 (count(lo1) = 0) by half the width of the wanted eigenvalues
        shift = lo1 - jnp.maximum(0.5 * (hi_k - lo1), 1e-14 * G)
        return count(-2.0 * pivmin), factor(shift)

    below = (ldl_pd.negative() if coupling is None else
             coupled_count_below(blocks, free, index, H, -1e-12 * G, pivmin, ldl=ldl_pd.ldl))
    negative, ldl = jax.lax.cond(below == 0, lambda _: (jnp.zeros_like(below), ldl_pd), bracketed, None)
    p = k + extra

    def rayleigh_ritz(Y):
        Q, _ = jnp.linalg.qr(Y.reshape(n * b, p))
        Q = Q.reshape(n, b, p) * mask
        KQ = apply(Q)
        H = jnp.einsum("nbi,nbj->ij", Q, KQ)
        theta, W = jnp.linalg.eigh(0.5 * (H + H.T))
        V = jnp.einsum("nbi,ij->nbj", Q, W)
        R = jnp.einsum("nbi,ij->nbj", KQ, W) - V * theta
        return theta, V, jnp.linalg.norm(R.reshape(n * b, p), axis=0)[:k] / scale

    steps, theta, V, res = _subspace_iteration(lambda X: ldl.solve(X) * mask, rayleigh_ritz, mask, p, k,
                                               iterations, tol)
    theta, V = theta[:k], V[:, :, :k]
    return Spectrum(values=theta, vectors=jnp.moveaxis(V, -1, 0), negative=negative, scale=scale, residual=res,
                    iterations=steps)


class GeneralizedSpectrum(eqx.Module):
    """The lowest eigenpairs of ``K v = w2 M v`` from `lowest_generalized_eigenpairs`.

    Attributes:
        values: (k,) the lowest ``w2``, ascending.
        vectors: (k, n, b) their ``M``-orthonormal eigenvectors (zero at prescribed components).
        residual: (k,) ``|K v - w2 M v| / (max(|w2|, 1e-5 rho) |M v|)`` per pair (``rho``
            the scale of the spectrum: the largest ratio of the diagonals of ``K`` and ``M``).
        below_shift: eigenvalues below the shift used (0 unless ``K`` is indefinite beyond
            the shifts tried: then the pairs are not the lowest).
        iterations: subspace iterations taken.
    """

    values: Float[Array, " k"]
    vectors: Float[Array, "k n b"]
    residual: Float[Array, " k"]
    below_shift: Int[Array, ""]
    iterations: Int[Array, ""]


def _combine(K: TangentBlocks, M: TangentBlocks, sigma) -> TangentBlocks:
    return TangentBlocks(diag=K.diag - sigma * M.diag, upper=K.upper - sigma * M.upper,
                         lower=K.lower - sigma * M.lower)


def lowest_generalized_eigenpairs(K: TangentBlocks, M: TangentBlocks, free: Bool[Array, "n b"], k: int, *,
                                  extra: int = 12, iterations: int = 300, tol: float = 1e-10
                                  ) -> GeneralizedSpectrum:
    """The `k` lowest eigenpairs of ``K v = w2 M v`` on the free components (``K``
    symmetric, ``M`` symmetric positive definite there; both block tridiagonal), O(N).

    The shift ``sigma = -10^j rho`` (``rho`` the largest ratio of the diagonals of ``K`` and
    ``M``, ``j = -10, -9, ..., 0``) is the first at which ``K - sigma M`` is positive
    definite (Sylvester's law on its block ``LDL^T``: no negative pivot), so rigid modes
    (``w2 = 0``) and mildly unstable states are inside the spectrum it brackets; then
    subspace iteration with ``(K - sigma M)^{-1} M`` on ``k + extra`` vectors and a
    Rayleigh-Ritz projection on ``(K, M)`` each step, until every pair's residual is
    below `tol` (at most `iterations` steps).  Prescribed components must be zero rows and
    columns of ``M`` and identity ones of ``K``.
    """
    n, b = free.shape
    mask = free[:, :, None].astype(K.diag.dtype)
    dK = jnp.where(free, jnp.abs(jnp.diagonal(K.diag, axis1=1, axis2=2)), 0.0)
    dM = jnp.where(free, jnp.abs(jnp.diagonal(M.diag, axis1=1, axis2=2)), 1.0)
    rho = jnp.maximum(jnp.max(dK / dM), jnp.finfo(K.diag.dtype).tiny)
    sigmas = -rho * 10.0 ** jnp.arange(-10.0, 1.0)
    pivmin = jnp.finfo(K.diag.dtype).eps * gershgorin_bound(K, free)
    below = jax.vmap(lambda s: block_ldl(_combine(K, M, s), free, 0.0, pivmin).negative())(sigmas)
    j = jnp.argmax(below == 0)  # the first shift below the spectrum (the last one tried otherwise)
    j = jnp.where(jnp.any(below == 0), j, sigmas.shape[0] - 1)
    ldl = block_ldl(_combine(K, M, sigmas[j]), free, 0.0, pivmin)
    p = k + extra

    def rayleigh_ritz(Y):
        Q, _ = jnp.linalg.qr(Y.reshape(n * b, p))
        Q = Q.reshape(n, b, p) * mask
        KQ, MQ = matvec(K, Q) * mask, matvec(M, Q) * mask
        Kp = jnp.einsum("nbi,nbj->ij", Q, KQ)
        Mp = jnp.einsum("nbi,nbj->ij", Q, MQ)
        # the small generalized problem by Cholesky of the projected mass
        C = jnp.linalg.cholesky(0.5 * (Mp + Mp.T))
        Ci = jax.scipy.linalg.solve_triangular(C, jnp.eye(p, dtype=C.dtype), lower=True)
        theta, W = jnp.linalg.eigh(Ci @ (0.5 * (Kp + Kp.T)) @ Ci.T)
        W = Ci.T @ W
        V = jnp.einsum("nbi,ij->nbj", Q, W)
        KV, MV = jnp.einsum("nbi,ij->nbj", KQ, W), jnp.einsum("nbi,ij->nbj", MQ, W)
        R = jnp.linalg.norm((KV - MV * theta).reshape(n * b, p), axis=0)
        # relative to the eigenvalue, floored at 1e-5 rho: a rigid mode's residual is
        # round-off of K's scale (eps rho |M v|), which the floor keeps below tol
        ref = jnp.maximum(jnp.abs(theta), 1e-5 * rho) * jnp.linalg.norm(MV.reshape(n * b, p), axis=0)
        return theta, V, (R / ref)[:k]

    steps, theta, V, res = _subspace_iteration(lambda X: ldl.solve(matvec(M, X) * mask) * mask, rayleigh_ritz,
                                               mask, p, k, iterations, tol)
    return GeneralizedSpectrum(values=theta[:k], vectors=jnp.moveaxis(V[:, :, :k], -1, 0), residual=res,
                               below_shift=below[j], iterations=steps)
