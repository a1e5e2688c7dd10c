"""The symmetric block-tridiagonal mass operator of Eq. (147).

The kinetic energy (11a) of element I is ``1/2 m sum_ij y^{ij} w_i . w_j`` with the
director velocities ``w_i`` linear in the nodal velocities (70, 141).  Summed over the
elements this is ``1/2 Xdot . M Xdot`` with ``M`` acting identically on the three
Cartesian components and coupling only neighbouring nodes: per component it is block
tridiagonal with 3x3 blocks over the director families ``(d0*, d1*, d2*)``.  When only the
diagonal ``y^{ii}`` are non-zero (straight rods) the families decouple into the scalar
tridiagonal systems printed in (147).

The operator is stored in banded form (`diag` (N+1, 3, 3), `upper` (N, 3, 3)); it is never
assembled as a dense ``(N+1)^2`` matrix except by `MassOperator.as_dense` for small tests.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float


def _element_map(length):
    """``B`` with ``w_i = sum_a B[i, a] v_a``, slots ``a = (I: 0, 1, 2, I+1: 0, 1, 2)`` (70)."""
    h = 0.5
    r = 1.0 / length
    z = jnp.zeros_like(length)
    return jnp.array(
        [
            [h, z, z, h, z, z],
            [z, h, z, z, h, z],
            [z, z, h, z, z, h],
            [-r, z, z, r, z, z],
            [z, -r, z, z, r, z],
            [z, z, -r, z, z, r],
        ]
    )


class MassOperator(eqx.Module):
    """Banded mass operator: ``(M A)[I] = diag[I] A[I] + upper[I] A[I+1] + upper[I-1]^T A[I-1]``.

    Attributes:
        diag: (N+1, 3, 3) node blocks over the families ``(d0*, d1*, d2*)`` [kg, kg m, ...].
        upper: (N, 3, 3) coupling of node I (rows) with node I+1 (columns).
    """

    diag: Float[Array, "nodes 3 3"]
    upper: Float[Array, "elements 3 3"]

    def mv(self, A: Float[Array, "nodes 3 3"]) -> Float[Array, "nodes 3 3"]:
        """Apply ``M`` to nodal director accelerations ``A`` (N+1, 3, 3)."""
        out = jnp.einsum("nab,nbc->nac", self.diag, A)
        out = out.at[:-1].add(jnp.einsum("nab,nbc->nac", self.upper, A[1:]))
        out = out.at[1:].add(jnp.einsum("nba,nbc->nac", self.upper, A[:-1]))
        return out

    def solve(self, R: Float[Array, "nodes 3 3"]) -> Float[Array, "nodes 3 3"]:
        """Solve ``M A = R`` by block-tridiagonal elimination, O(N)."""
        return block_tridiagonal_solve(self.diag, self.upper, R)

    def as_dense(self) -> Float[Array, "dofs dofs"]:
        """Dense ``(9(N+1))^2`` matrix in the ordering of ``X.reshape(-1)`` (tests only)."""
        n = self.diag.shape[0]
        fam = jnp.zeros((n, 3, n, 3))
        idx = jnp.arange(n)
        fam = fam.at[idx, :, idx, :].set(self.diag)
        fam = fam.at[idx[:-1], :, idx[1:], :].set(self.upper)
        fam = fam.at[idx[1:], :, idx[:-1], :].set(jnp.swapaxes(self.upper, 1, 2))
        full = jnp.einsum("iajb,cd->iacjbd", fam, jnp.eye(3))
        return full.reshape(9 * n, 9 * n)


def mass_operator(rod) -> MassOperator:
    """Assemble the `MassOperator` of a `Rod` from ``m`` and ``y^{ij}`` (Eqs. 142, 147)."""
    L = rod.reference.elements.length
    B = jax.vmap(_element_map)(L)  # (N, 6, 6)
    Me = rod.mass[:, None, None] * jnp.einsum("nia,nij,njb->nab", B, rod.inertia, B)
    n = L.shape[0] + 1
    diag = jnp.zeros((n, 3, 3))
    diag = diag.at[:-1].add(Me[:, :3, :3]).at[1:].add(Me[:, 3:, 3:])
    return MassOperator(diag=diag, upper=Me[:, :3, 3:])


class BlockTridiagonalFactor(eqx.Module):
    """Thomas-algorithm factors of a symmetric block-tridiagonal matrix.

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
