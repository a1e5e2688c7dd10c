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

from ._misc.linalg import block_tridiagonal_solve
from ._model.rod import Rod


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


def mass_operator(rod: Rod) -> MassOperator:
    """Assemble the `MassOperator` of a `Rod` from ``m`` and ``y^{ij}`` (Eqs. 142, 147)."""
    L = rod.reference.elements.length
    B = jax.vmap(_element_map)(L)  # (N, 6, 6)
    Me = rod.mass[:, None, None] * jnp.einsum("nia,nij,njb->nab", B, rod.inertia, B)
    n = L.shape[0] + 1
    diag = jnp.zeros((n, 3, 3))
    diag = diag.at[:-1].add(Me[:, :3, :3]).at[1:].add(Me[:, 3:, 3:])
    return MassOperator(diag=diag, upper=Me[:, :3, 3:])


def local_mass_blocks(mass: MassOperator, frames, keep):
    """``M`` as 9 x 9 blocks in the local components of a boundary's frames, with the rows
    and columns of the prescribed components zeroed.

    Arguments:
        mass: the `MassOperator`.
        frames: (N+1, 3, 3, 3) local frames ``[node, director, local, xyz]``
            (`Boundary.frames_at`).
        keep: (N+1, 9) 1.0 at the free components, 0.0 at the prescribed ones.

    Returns:
        ``(diag, upper)``: (N+1, 9, 9) and (N, 9, 9) blocks [kg, kg m, ...];
        ``M_loc[(j a), (l b)] = sum_c F[j, a, c] m[j, l] F[l, b, c]`` between node pairs.
    """

    def blocks(m, Fi, Fj):
        return jnp.einsum("njac,njl,nlbc->njalb", Fi, m, Fj).reshape(m.shape[0], 9, 9)

    diag = blocks(mass.diag, frames, frames) * keep[:, :, None] * keep[:, None, :]
    upper = blocks(mass.upper, frames[:-1], frames[1:]) * keep[:-1, :, None] * keep[1:, None, :]
    return diag, upper
