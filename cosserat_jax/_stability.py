"""Stability along equilibria: the in-plane and out-of-plane blocks of the tangent, and the
natural frequencies along a load path.

The tangent of `planar_stability` is the one the arclength corrector keeps
(`jacobian_at`), so it shares the corrector program a continuation of the rod compiled
instead of a Jacobian program of its own.
"""

import jax
import jax.numpy as jnp
import numpy as np

from ._boundary import Boundary
from ._continuation.rod import (
    ROD_CONTINUATION,
    LoadPath,
    load_residual_args,
    rod_residual,
    scaled_unknowns,
)
from ._misc.exported import exported_jit
from ._misc.validate import check_int_at_least
from ._model.rod import Rod
from ._solver.arclength import jacobian_at
from ._solver.block_tridiagonal import TangentBlocks
from ._solver.spectrum import lowest_eigenpairs
from ._static import EIGEN_THRESHOLD, default_scales
from ._static.spectrum import tangent_blocks_at
from ._vibration import natural_frequencies


@exported_jit
def _path_omega2(rod, boundary, X, lam, n_modes):
    # (the lowest n_modes only: O(N) each above EIGEN_THRESHOLD free unknowns)
    return jax.vmap(lambda x, l: natural_frequencies(rod, boundary, x, l, modes=n_modes).omega2)(X, lam)


def path_frequencies(rod: Rod, path: LoadPath, n_modes: int = 6) -> np.ndarray:
    """Lowest generalized eigenvalues ``w^2`` of ``K v = w^2 M v`` at every state of a
    `continue_load` path [1/s^2]: the tangent ``K`` (Hessian of the total potential) and the
    mass operator ``M`` (147) on the free components (`natural_frequencies`).

    ``M`` is positive definite, so by Sylvester's law of inertia a state has as many
    negative ``w^2`` as its tangent has negative eigenvalues: the stability verdict is the
    same, and ``sqrt(w^2)`` of a stable state is its lowest natural frequency [rad/s].

    Returns:
        (n_points, n_modes) ascending.
    """
    check_int_at_least("n_modes", n_modes, 1)
    n = min(int(n_modes), path.boundary.n_free)
    return np.asarray(_path_omega2(rod, path.boundary, jnp.asarray(path.X), jnp.asarray(path.lam), n))


def scaled_tangent(rod: Rod, boundary: Boundary, X, lam) -> np.ndarray:
    """The scaled tangent ``dR/du`` (m, m) on the free components at ``(X, lam)``: the
    first m columns of the Jacobian the rod continuations' corrector keeps (`jacobian_at`
    with `ROD_CONTINUATION`'s corrector settings), the program `continue_load` compiled."""
    scales = default_scales(rod)
    u = np.asarray(scaled_unknowns(boundary, scales, jnp.asarray(X, jnp.float64), lam))
    J = jacobian_at(rod_residual, u, lam, load_residual_args(rod, boundary, scales), ROD_CONTINUATION)
    return np.asarray(J)[:, : u.shape[0]]


def planar_stability(rod: Rod, boundary: Boundary, X, lam, *, normal=(0.0, 1.0, 0.0), n_eigs=3, method="auto"):
    """Lowest eigenvalues of the scaled tangent, in-plane and out-of-plane counted apart.

    For a state symmetric about the plane with unit normal `normal` (``e2`` for the
    cantilever of Section 10), the tangent on the free dofs splits into an in-plane block
    (``d0*, d1*`` in the plane, ``d2*`` along the normal) and an out-of-plane block (the
    rest); each block's lowest eigenvalues and number of negative eigenvalues are returned.
    The boundary's local frames must be the global axes and `normal` a coordinate axis.
    ``method``: ``"dense"`` (the tangent the continuation's corrector keeps), ``"structured"``
    (the blocks of `tangent_blocks_at` split per node and `lowest_eigenpairs`, O(N)) or
    ``"auto"``: dense up to `EIGEN_THRESHOLD` free unknowns.

    Returns:
        ``{"in_plane": [k lowest], "out_of_plane": [k lowest], "unstable_in_plane": int,
        "unstable_out_of_plane": int, "coupling_in_plane": float, "coupling_out_of_plane":
        float}`` (numbers, not arrays): per block its lowest `n_eigs` eigenvalues, its number
        of negative eigenvalues and the largest entry of the tangent that couples it to the
        other block (zero to round-off for a state symmetric about the plane).
    """
    nrm = np.asarray(normal, float)
    axis = int(np.argmax(np.abs(nrm)))
    if not np.allclose(np.abs(nrm), np.eye(3)[axis]):
        raise ValueError(f"normal must be a coordinate axis, got {normal!r}")
    frame = np.asarray(boundary.frame)
    if not np.array_equal(frame, np.broadcast_to(np.eye(3), frame.shape)):
        raise ValueError("planar_stability needs the global axes as the boundary's local frames")
    if method not in ("auto", "dense", "structured"):
        raise ValueError(f"method must be 'auto', 'dense' or 'structured', got {method!r}")
    comp = np.broadcast_to(np.arange(3), (3, 3))
    director = np.broadcast_to(np.arange(3)[:, None], (3, 3))
    # out of plane: d0*, d1* along the normal; d2* (the normal director) in the plane
    out_node = np.where(director == 2, comp != axis, comp == axis).reshape(-1)  # (9,) of one node
    if method == "structured" or (method == "auto" and boundary.n_free > EIGEN_THRESHOLD):
        return _planar_structured(rod, boundary, X, lam, out_node, n_eigs)
    K = scaled_tangent(rod, boundary, X, lam)
    K = 0.5 * (K + K.T)
    out = np.tile(out_node, boundary.n_nodes)[np.asarray(boundary.free_index)]
    res = {}
    for name, sel in (("in_plane", ~out), ("out_of_plane", out)):
        w = np.linalg.eigvalsh(K[np.ix_(sel, sel)]) if sel.any() else np.zeros(0)
        coupling = np.abs(K[np.ix_(sel, ~sel)]).max() if sel.any() and (~sel).any() else 0.0
        res[name] = [float(v) for v in w[:n_eigs]]
        res[f"unstable_{name}"] = int(np.sum(w < 0))
        res[f"coupling_{name}"] = float(coupling)
    return res


def _planar_structured(rod, boundary, X, lam, out_node, n_eigs) -> dict:
    """`planar_stability` in O(N): each block of the tangent split into its in-plane and
    out-of-plane components (the same components at every node), each part's spectrum by
    `lowest_eigenpairs`."""
    blocks, free = tangent_blocks_at(rod, boundary, X, lam)
    res = {}
    for name, sel in (("in_plane", np.flatnonzero(~out_node)), ("out_of_plane", np.flatnonzero(out_node))):
        other = np.setdiff1d(np.arange(9), sel)
        part = TangentBlocks(diag=blocks.diag[:, sel][:, :, sel], upper=blocks.upper[:, sel][:, :, sel],
                             lower=blocks.lower[:, sel][:, :, sel])
        fr = free[:, sel]
        n_part = int(np.sum(np.asarray(fr)))
        k = min(n_eigs, n_part)
        spec = _part_spectrum(part, fr, k)
        # the largest entry coupling the part to the rest, over the free components
        fo = np.asarray(free[:, other], float)
        fs = np.asarray(fr, float)
        c = [np.abs(np.asarray(blocks.diag)[:, sel][:, :, other]) * fs[:, :, None] * fo[:, None, :],
             np.abs(np.asarray(blocks.upper)[:, sel][:, :, other]) * fs[:-1, :, None] * fo[1:, None, :],
             np.abs(np.asarray(blocks.lower)[:, sel][:, :, other]) * fs[1:, :, None] * fo[:-1, None, :]]
        res[name] = [float(v) for v in np.asarray(spec.values)[:k]]
        res[f"unstable_{name}"] = int(spec.negative)
        res[f"coupling_{name}"] = float(max(a.max() if a.size else 0.0 for a in c))
    return res


@exported_jit
def _part_spectrum(blocks, free, k):
    return lowest_eigenpairs(blocks, free, k)


def path_planar_stability(rod: Rod, path: LoadPath, *, normal=(0.0, 1.0, 0.0)) -> dict:
    """`planar_stability` at every state of a `continue_load` path.

    Returns:
        ``{"unstable_in_plane": (n,) int, "unstable_out_of_plane": (n,) int}``: the number
        of negative eigenvalues of each block (a planar state is stable in the plane when
        the first is 0, and in 3-D when both are).
    """
    counts = [planar_stability(rod, path.boundary, X, lam, normal=normal)
              for X, lam in zip(path.X, path.lam)]
    return {key: np.array([c[key] for c in counts]) for key in ("unstable_in_plane", "unstable_out_of_plane")}
