"""The tangent of a rod at a state as 9 x 9 blocks, and its spectrum in O(N).

`tangent_blocks_at` recovers the exact scaled tangent ``dR/du`` of `residual` at ``(X, lam)``
from 27 coloured Jacobian-vector products (`tangent_blocks`), in the padded ordering of all
``9 (N+1)`` components with identity rows at the prescribed ones; `tangent_spectrum` gives
its inertia and lowest eigenpairs (`lowest_eigenpairs`), the O(N) counterpart of the dense
eigen-analysis.
"""

import jax.numpy as jnp

from .._boundary import Boundary
from .._custom_types import Directors
from .._misc.exported import exported_jit
from .._model.rod import Rod
from .._solver.block_tridiagonal import TangentBlocks
from .._solver.spectrum import Spectrum, lowest_eigenpairs
from .hessian import masked_probe_blocks, requires_dense_tangent
from .scaling import Scales, default_scales, masked_unknowns


@exported_jit
def tangent_blocks_at(rod: Rod, boundary: Boundary, X: Directors, lam=1.0, scales: Scales | None = None):
    """The scaled tangent of `rod` under `boundary` at ``(X, lam)`` as `TangentBlocks` over
    every component (identity rows and columns at the prescribed ones), and the mask of the
    free components (N+1, 9).  The free block is the Hessian of ``Pi / (E* V_rod)`` in the
    scaled unknowns (``d0*`` by the rod length), whose eigenvalues `planar_stability` and
    the eigen-check report.  Not for element-pair contact (self-contact, contact between
    rods), whose tangent is not block tridiagonal (a `ValueError`)."""
    if requires_dense_tangent(boundary):
        raise ValueError("the tangent with self-contact or contact between rods is not block tridiagonal: "
                         "use the dense eigen-analysis (solve_equilibrium's check, natural_frequencies at small N)")
    scales = default_scales(rod) if scales is None else scales
    lam = jnp.asarray(lam, jnp.float64)
    n = boundary.n_nodes
    free = jnp.asarray(~boundary.fixed.reshape(-1))
    b_all = boundary.all_free()
    args = (rod, b_all, lam, scales, free)
    u = masked_unknowns(b_all, scales, jnp.asarray(X, jnp.float64), lam)
    return masked_probe_blocks(u, args), free.reshape(n, 9)


def tangent_spectrum(rod: Rod, boundary: Boundary, X: Directors, lam=1.0, k: int = 6,
                     scales: Scales | None = None) -> Spectrum:
    """The `k` lowest eigenpairs, the number of negative eigenvalues and the scale of the
    scaled tangent at ``(X, lam)``, in O(N) (`lowest_eigenpairs` on `tangent_blocks_at`).
    The eigenvectors are in the padded ordering of the scaled components (k, N+1, 9)."""
    blocks, free = tangent_blocks_at(rod, boundary, X, lam, scales)
    return _spectrum(blocks, free, k)


@exported_jit
def _spectrum(blocks: TangentBlocks, free, k):
    return lowest_eigenpairs(blocks, free, k)
