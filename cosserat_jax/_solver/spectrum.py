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


def _largest_magnitude(blocks, mask, steps=40):
    """The largest ``|eigenvalue|`` of the free block by `steps` Lanczos steps from a fixed
    start (extreme eigenvalues converge first; no reorthogonalisation is needed for them)."""
    n, b = mask.shape[:2]
    q = jax.random.normal(jax.random.PRNGKey(1), (n, b, 1), blocks.diag.dtype) * mask
    q = q / jnp.linalg.norm(q)

    def body(c, _):
        q, q_prev, beta = c
        w = matvec(blocks, q) * mask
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


def lowest_eigenpairs(blocks: TangentBlocks, free: Bool[Array, "n b"], k: int, *, extra: int = 4,
                      iterations: int = 300, tol: float = 1e-11, bisections: int = 32) -> Spectrum:
    """The `k` lowest eigenpairs of the symmetric block-tridiagonal `blocks` on its free
    components, in O(N) time and memory.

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

    The number of negative eigenvalues is the count at ``-pivmin`` (a zero eigenvalue left
    out).  Everything is traced (one compiled program per shape).
    """
    n, b = free.shape
    G = gershgorin_bound(blocks, free)
    pivmin = jnp.finfo(blocks.diag.dtype).eps * G
    count = lambda s: count_below(blocks, free, s, pivmin)
    n_free = jnp.sum(free)
    mask = free[:, :, None].astype(blocks.diag.dtype)
    negative = count(-2.0 * pivmin)
    scale = jnp.maximum(_largest_magnitude(blocks, mask), jnp.finfo(G.dtype).tiny)
    x1_lo, x1_hi = _bisect(count, -1.0, 1.0, 1, bisections, G)
    xk_lo, xk_hi = _bisect(count, x1_lo, 1.0, jnp.minimum(k, n_free), bisections, G)
    lo1, hi_k = _sigma(x1_lo, G), _sigma(xk_hi, G)
    # below lambda_1 (count(lo1) = 0) by half the width of the wanted eigenvalues
    shift = lo1 - jnp.maximum(0.5 * (hi_k - lo1), 1e-14 * G)
    ldl = block_ldl(blocks, free, shift, pivmin)
    p = k + extra
    X = jax.random.normal(jax.random.PRNGKey(0), (n, b, p), blocks.diag.dtype) * mask

    def rayleigh_ritz(Y):
        Q, _ = jnp.linalg.qr(Y.reshape(n * b, p))
        Q = Q.reshape(n, b, p) * mask
        KQ = matvec(blocks, Q)
        H = jnp.einsum("nbi,nbj->ij", Q, KQ)
        theta, W = jnp.linalg.eigh(0.5 * (H + H.T))
        V = jnp.einsum("nbi,ij->nbj", Q, W)
        R = jnp.einsum("nbi,ij->nbj", KQ, W) - V * theta
        return theta, V, jnp.linalg.norm(R.reshape(n * b, p), axis=0)[:k] / scale

    def cond(c):
        it, _, res = c
        return (it < iterations) & (jnp.max(res) > tol)

    def body(c):
        it, X, _ = c
        _, V, res = rayleigh_ritz(ldl.solve(X) * mask)
        return it + 1, V, res

    steps, X, _ = jax.lax.while_loop(cond, body, (0, X, jnp.full((k,), jnp.inf, X.dtype)))
    theta, V, res = rayleigh_ritz(X)
    theta, V = theta[:k], V[:, :, :k]
    return Spectrum(values=theta, vectors=jnp.moveaxis(V, -1, 0), negative=negative, scale=scale, residual=res,
                    iterations=steps)
