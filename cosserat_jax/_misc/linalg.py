"""Small linear algebra: 3x3 determinants and inverses by cofactors, the block Thomas
algorithm for block-tridiagonal systems, and the generalized symmetric eigenproblem."""

import equinox as eqx
import jax
import jax.numpy as jnp
import jax.scipy.linalg
from jaxtyping import Array, Float


def det3(m: Float[Array, "3 3"]) -> Float[Array, ""]:
    """Determinant of a 3x3 matrix by the triple product.

    Used instead of `jnp.linalg.det`, whose LU factorisation (and its custom JVP through a
    linear solve) makes the energy's second derivative -- the Newton tangent -- several
    times larger to compile.
    """
    return jnp.dot(m[:, 0], jnp.cross(m[:, 1], m[:, 2]))


def inv3(m: Float[Array, "3 3"]) -> tuple[Float[Array, "3 3"], Float[Array, ""]]:
    """Inverse and determinant of a 3x3 matrix by cofactors (cheap, differentiable):
    ``(m^{-1}, det m)``."""
    c0 = jnp.cross(m[:, 1], m[:, 2])
    c1 = jnp.cross(m[:, 2], m[:, 0])
    c2 = jnp.cross(m[:, 0], m[:, 1])
    det = jnp.dot(m[:, 0], c0)
    return jnp.stack([c0, c1, c2]) / det, det


class BlockTridiagonalFactor(eqx.Module):
    """Thomas-algorithm factors of a block-tridiagonal matrix.

    Factor once (`block_tridiagonal_factor`), then each `solve` is two scans of small
    matrix products -- what a time integrator needs at every right-hand-side evaluation.

    Attributes:
        pivot_inv: (n, b, b) inverses of the eliminated diagonal blocks.
        c: (n, b, b) the eliminated super-diagonal blocks ``pivot^{-1} upper``.
        lower: (n, b, b) sub-diagonal blocks (``lower[0] = 0``).
    """

    pivot_inv: Float[Array, "n b b"]
    c: Float[Array, "n b b"]
    lower: Float[Array, "n b b"]

    def solve(self, rhs: Float[Array, "n b k"]) -> Float[Array, "n b k"]:
        """Solve for (n, b, k) right-hand sides, O(n b^2 k)."""

        def forward(d_prev, xs):
            pinv, a, r = xs
            d = pinv @ (r - a @ d_prev)
            return d, d

        zero = jnp.zeros(rhs.shape[1:], rhs.dtype)
        _, d = jax.lax.scan(forward, zero, (self.pivot_inv, self.lower, rhs))

        def backward(x_next, xs):
            c, dd = xs
            x = dd - c @ x_next
            return x, x

        _, x = jax.lax.scan(backward, zero, (self.c, d), reverse=True)
        return x


class CoupledFactor(eqx.Module):
    """A block-tridiagonal matrix ``T`` plus a coupling ``E H E^T`` of few components
    (``E`` the columns of the identity at `index`, duplicates allowed), solved by Woodbury's
    identity on ``T``'s block elimination: ``K^{-1} b = T^{-1} b - Z y`` with ``Z = T^{-1} E``
    and ``(I + H E^T Z) y = H E^T T^{-1} b`` -- ``m`` block-tridiagonal solves once, then two
    per right-hand side and an ``m x m`` solve (``m`` the coupled components).  ``H`` need
    not be invertible (a barrier's Hessian has rank 1 to 3).

    Attributes:
        factor: ``T``'s `BlockTridiagonalFactor`.
        index: (m,) flat components (of the ``n b`` vector) the coupling acts on.
        H: (m, m) the coupling.
        Z: (n b, m) ``T^{-1} E``.
        lu, pivots: the LU factors of ``S = I + H E^T Z`` (`jax.scipy.linalg.lu_factor`).
    """

    factor: BlockTridiagonalFactor
    index: jax.Array
    H: Float[Array, "m m"]
    Z: Float[Array, "nb m"]
    lu: Float[Array, "m m"]
    pivots: jax.Array

    @property
    def c(self):  # the shape of the elimination, as `BlockTridiagonalFactor.c`
        return self.factor.c

    def solve(self, rhs: Float[Array, "n b k"]) -> Float[Array, "n b k"]:
        """Solve ``K x = rhs`` for (n, b, k) right-hand sides."""
        x0 = self.factor.solve(rhs)
        flat = x0.reshape(-1, rhs.shape[-1])
        y = jax.scipy.linalg.lu_solve((self.lu, self.pivots), self.H @ flat[self.index])
        return (flat - self.Z @ y).reshape(rhs.shape)

    def det_sign(self) -> Float[Array, ""]:
        """The sign of ``det S`` (``det K = det T det S``)."""
        return jnp.prod(jnp.sign(jnp.diagonal(self.lu))) * jnp.where(
            jnp.sum(self.pivots != jnp.arange(self.pivots.shape[0])) % 2 == 1, -1.0, 1.0)


def coupled_factor(factor: BlockTridiagonalFactor, index, H) -> CoupledFactor:
    """`CoupledFactor` of ``T + E H E^T`` from ``T``'s elimination `factor`, the coupled
    components `index` (m,) and the coupling `H` (m, m)."""
    n, b = factor.c.shape[0], factor.c.shape[1]
    m = index.shape[0]
    E = jnp.zeros((n * b, m)).at[index, jnp.arange(m)].set(1.0)
    Z = factor.solve(E.reshape(n, b, m)).reshape(n * b, m)
    lu, pivots = jax.scipy.linalg.lu_factor(jnp.eye(m) + H @ Z[index])
    return CoupledFactor(factor=factor, index=index, H=H, Z=Z, lu=lu, pivots=pivots)


def block_tridiagonal_factor(diag, upper, lower=None) -> BlockTridiagonalFactor:
    """Factor a block-tridiagonal matrix: diag (n, b, b), upper (n-1, b, b) and lower
    (n-1, b, b) (``lower[I]`` couples row I+1 with column I; default ``upper^T``, symmetric).
    """
    lower = jnp.swapaxes(upper, 1, 2) if lower is None else lower
    upper_ext = jnp.concatenate([upper, jnp.zeros_like(diag[:1])], axis=0)
    lower_ext = jnp.concatenate([jnp.zeros_like(diag[:1]), lower], axis=0)

    def forward(c_prev, xs):
        b, a, c = xs
        pinv = jnp.linalg.inv(b - a @ c_prev)
        c_new = pinv @ c
        return c_new, (pinv, c_new)

    bsz = diag.shape[1]
    _, (pinv, c) = jax.lax.scan(forward, jnp.zeros((bsz, bsz), diag.dtype), (diag, lower_ext, upper_ext))
    return BlockTridiagonalFactor(pivot_inv=pinv, c=c, lower=lower_ext)


def block_tridiagonal_solve(diag, upper, rhs):
    """Solve a symmetric block-tridiagonal system with blocks (b, b) by the Thomas algorithm.

    Arguments:
        diag: (n, b, b) diagonal blocks.
        upper: (n-1, b, b) super-diagonal blocks (the sub-diagonal is their transpose).
        rhs: (n, b, k) right-hand sides.

    Returns:
        (n, b, k) solution.  Cost O(n b^3); see `block_tridiagonal_factor` to reuse the
        elimination for many right-hand sides.
    """
    return block_tridiagonal_factor(diag, upper).solve(rhs)


def generalized_eigh(K, M, xp):
    """``K v = w^2 M v`` for symmetric ``K`` and positive definite ``M``, by the Cholesky
    factor ``M = L L^T``: ``(w^2, v)``, ascending, ``v`` M-orthonormal (columns).  ``xp``:
    `numpy` or `jax.numpy`."""
    L = xp.linalg.cholesky(M)
    Li = xp.linalg.solve(L, xp.eye(L.shape[0]))
    A = Li @ K @ Li.T
    w2, V = xp.linalg.eigh(0.5 * (A + A.T))
    return w2, Li.T @ V


def block_diagonal(blocks: Float[Array, "k b b"]) -> Float[Array, "kb kb"]:
    """The (k b, k b) block-diagonal matrix of the blocks (k, b, b)."""
    k, b, _ = blocks.shape
    return jnp.einsum("pq,pab->paqb", jnp.eye(k), blocks).reshape(k * b, k * b)
