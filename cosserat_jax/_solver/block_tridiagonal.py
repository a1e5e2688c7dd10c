"""The block-tridiagonal structure of the tangent, and an O(N) linear solver for Newton.

Element I couples nodes I and I+1 only (its directors (70) are built from those two nodes),
the dead loads and the body force are linear in ``X``, and boundary frames act per node.  So
the tangent -- in the padded local ordering ``X.reshape(N+1, 9)``, one 9-vector per node --
is block tridiagonal with 9 x 9 blocks.  Two nodes three or more apart never share a row,
so 27 forward-mode probes recover every block exactly (compressed Jacobian by a distance-2
colouring: colour ``c = I mod 3``, one probe per colour and local component).  Each probe is
one Jacobian-vector product of the residual, O(N), so the whole exact tangent costs O(N),
against O(N^2) for a dense ``jax.jacfwd``.

Prescribed components are kept in the padded ordering as identity rows and columns, so the
block structure survives any mixed boundary condition; right-hand sides are zero there.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import lineax as lx
import numpy as np
from jaxtyping import Array, Float, Int

from .._misc.linalg import BlockTridiagonalFactor, CoupledFactor, block_tridiagonal_factor

BLOCK = 9  # (d0*, d1*, d2*) x 3 components per node
COLOURS = 3  # nodes I and I + 3 never share a row of the tangent


class TangentBlocks(eqx.Module):
    """Block-tridiagonal matrix in the padded nodal ordering (9 x 9 blocks).

    Attributes:
        diag: (N+1, 9, 9) blocks ``K[I, I]``; identity rows/columns at prescribed components.
        upper: (N, 9, 9) blocks ``K[I, I+1]``.
        lower: (N, 9, 9) blocks ``K[I+1, I]``.
    """

    diag: Float[Array, "nodes 9 9"]
    upper: Float[Array, "elements 9 9"]
    lower: Float[Array, "elements 9 9"]

    @property
    def T(self) -> "TangentBlocks":
        t = lambda a: jnp.swapaxes(a, -1, -2)
        return TangentBlocks(diag=t(self.diag), upper=t(self.lower), lower=t(self.upper))

    def as_dense(self) -> Float[Array, "dofs dofs"]:
        """Dense ``(9(N+1))^2`` matrix (tests and small problems only)."""
        n = self.diag.shape[0]
        full = jnp.zeros((n, BLOCK, n, BLOCK), self.diag.dtype)
        i = jnp.arange(n)
        full = full.at[i, :, i, :].set(self.diag)
        full = full.at[i[:-1], :, i[1:], :].set(self.upper)
        full = full.at[i[1:], :, i[:-1], :].set(self.lower)
        return full.reshape(n * BLOCK, n * BLOCK)


def _probes(n_nodes: int, free_index) -> Float[Array, "27 free"]:
    """The 27 coloured seed vectors, restricted to the free components."""
    colour = np.arange(n_nodes) % COLOURS
    seeds = np.zeros((COLOURS, BLOCK, n_nodes, BLOCK))
    for c in range(COLOURS):
        for a in range(BLOCK):
            seeds[c, a, colour == c, a] = 1.0
    seeds = jnp.asarray(seeds.reshape(COLOURS * BLOCK, n_nodes * BLOCK))
    return seeds[:, free_index]


def default_probe_batch() -> int:
    """Probes evaluated together: 1 on CPU (sequential JVPs stay in cache: faster than a
    27-wide vmap, benchmarks/bench_newton.py), all 27 on accelerators (parallel)."""
    return 1 if jax.default_backend() == "cpu" else COLOURS * BLOCK


def tangent_blocks(matvec, n_nodes: int, free_index: Int[Array, " free"], fixed_mask,
                   probe_batch: int | None = None) -> TangentBlocks:
    """Recover the exact block-tridiagonal matrix of a linear map by 27 coloured probes.

    Arguments:
        matvec: ``v (free,) -> K v (free,)``, e.g. a Jacobian-vector product of the residual.
        n_nodes: N+1.
        free_index: (free,) flat indices of the free components in ``X.reshape(-1)``.
        fixed_mask: (N+1, 3, 3) bool, the prescribed components (identity rows there).
        probe_batch: probes per vmapped batch (a divisor of 27); batches run in sequence
            (`jax.lax.map`).  Default `default_probe_batch()`.

    Returns:
        `TangentBlocks` of ``K`` in the padded ordering.
    """
    nb = default_probe_batch() if probe_batch is None else probe_batch
    if nb not in (1, 3, 9, 27):
        raise ValueError(f"probe_batch must be 1, 3, 9 or 27, got {probe_batch!r}")
    probes = _probes(n_nodes, free_index)
    out = jax.lax.map(jax.vmap(matvec), probes.reshape(-1, nb, probes.shape[-1])).reshape(probes.shape)
    padded = jnp.zeros((COLOURS * BLOCK, n_nodes * BLOCK), out.dtype).at[:, free_index].set(out)
    # Y[c, a, J, b] = sum over column nodes I of colour c of K[J b, I a]; among the nodes
    # J-1, J, J+1 that can couple with row J each colour occurs once.
    Y = padded.reshape(COLOURS, BLOCK, n_nodes, BLOCK)
    J = jnp.arange(n_nodes)

    def block(offset):
        return jnp.swapaxes(Y[(J + offset) % COLOURS, :, J, :], 1, 2)  # K[J, J+offset]

    eye = jnp.asarray(np.asarray(fixed_mask, bool).reshape(n_nodes, BLOCK), out.dtype)
    diag = block(0) + jax.vmap(jnp.diag)(eye)
    return TangentBlocks(diag=diag, upper=block(1)[:-1], lower=block(-1)[1:])


def negative_parity(factor: BlockTridiagonalFactor) -> Int[Array, ""]:
    """The parity (0 or 1) of the number of negative eigenvalues of a symmetric
    block-tridiagonal matrix from its block elimination (`block_tridiagonal_factor`): the
    sign of its determinant, the product of the signs of the pivot blocks' determinants."""
    if isinstance(factor, CoupledFactor):  # det K = det T det S
        flip = (factor.det_sign() < 0).astype(jnp.int32)
        return (negative_parity(factor.factor) + flip) % 2
    negative = jnp.sum(jnp.linalg.det(factor.pivot_inv) < 0)
    return (negative % 2).astype(jnp.int32)


class BlockTridiagonal(lx.AbstractLinearSolver):
    """Lineax solver for rod tangents: coloured probes + block Thomas elimination, O(N).

    Use as ``optimistix.Newton(..., linear_solver=BlockTridiagonal.for_boundary(boundary))``;
    `solve_equilibrium` does this itself above `STRUCTURED_THRESHOLD` free unknowns.  The
    elimination has no pivoting across blocks (each 9 x 9 pivot block is inverted with
    partial pivoting): exact for the symmetric positive definite tangents of stable
    equilibria and reliable for mildly indefinite ones; a singular pivot gives a non-finite
    solution, reported as ``lineax.RESULTS.singular``.

    Attributes:
        free_index: (free,) flat indices of the free components in ``X.reshape(-1)``.
        mask: the prescribed components, static tuple in ``X.reshape(-1)`` order.
        n_nodes: N+1 (static).
        probe_batch: probes per vmapped batch (static; see `tangent_blocks`).
    """

    free_index: Int[Array, " free"]
    mask: tuple = eqx.field(static=True)
    n_nodes: int = eqx.field(static=True)
    probe_batch: int = eqx.field(static=True, default_factory=default_probe_batch)

    @classmethod
    def for_boundary(cls, boundary, probe_batch: int | None = None) -> "BlockTridiagonal":
        """The solver for the free components of a `Boundary`."""
        nb = default_probe_batch() if probe_batch is None else probe_batch
        return cls(free_index=boundary.free_index, mask=boundary.mask, n_nodes=boundary.n_nodes,
                   probe_batch=nb)

    def _fixed(self):
        return np.array(self.mask, bool).reshape(self.n_nodes, 3, 3)

    def _state(self, blocks: TangentBlocks):
        return blocks, block_tridiagonal_factor(blocks.diag, blocks.upper, blocks.lower)

    def init(self, operator, options):
        del options
        if operator.in_size() != operator.out_size() or operator.in_size() != self.free_index.shape[0]:
            raise ValueError(
                f"BlockTridiagonal needs a square operator on {self.free_index.shape[0]} free "
                f"unknowns, got {operator.out_size()} x {operator.in_size()}"
            )
        return self._state(tangent_blocks(operator.mv, self.n_nodes, self.free_index, self._fixed(),
                                          self.probe_batch))

    def compute(self, state, vector, options):
        del options
        _, factor = state
        rhs = jnp.zeros(self.n_nodes * BLOCK, vector.dtype).at[self.free_index].set(vector)
        x = factor.solve(rhs.reshape(self.n_nodes, BLOCK, 1)).reshape(-1)[self.free_index]
        ok = jnp.all(jnp.isfinite(x))
        return x, lx.RESULTS.where(ok, lx.RESULTS.successful, lx.RESULTS.singular), {}

    def transpose(self, state, options):
        blocks, _ = state
        return self._state(blocks.T), options

    def conj(self, state, options):
        return state, options  # real matrices

    def assume_full_rank(self):
        return True
