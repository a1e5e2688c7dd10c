"""The eigen-check of a tangent at the state a solve reached (dense, O(n^3)).

It is what tells a stable equilibrium from an unstable one, a determined state from one
with zero-energy modes (a singular tangent is reported, never returned as an answer), and it
gives a last Newton step by the pseudo-inverse, which brings the residual to round-off
also where Newton converged only linearly.
"""

import equinox as eqx
import jax.numpy as jnp

from .._misc.validate import check_positive


CHECK_METHODS = ("auto", "dense", "structured", "coupled")


class TangentCheck(eqx.Module):
    """The eigen-check of `solve_equilibrium` (on by default; ``check=None`` turns it off).

    Attributes:
        singular_tol: an eigenvalue counts as zero when ``|w| <= singular_tol * scale``,
            ``scale`` the largest ``|w|`` of the free block (`StaticSolution.tangent_scale`).
            Above 64 elements the solve uses ``singular_tol * (64 / N)^2``: a rod's lowest
            physical eigenvalue falls like ``1/N^2`` relative to the largest, its zero
            modes stay at round-off (`SINGULAR_TOL_N`).
        method: ``"dense"`` (``eigh`` of the dense tangent, O(n^3)), ``"structured"`` (the
            inertia and lowest eigenpairs of the block-tridiagonal tangent, O(N):
            `lowest_eigenpairs`), ``"coupled"`` (element-pair contact: the inertia of the
            block tridiagonal plus the pairs' coupling by Haynsworth, `coupled_count_below`,
            and its lowest eigenpairs by shift-invert with Woodbury's solves, O(N)), or
            ``"auto"``: dense up to
            `EIGEN_THRESHOLD` free unknowns, structured above; with element-pair contact
            dense up to `COUPLED_THRESHOLD`, coupled above.
    """

    singular_tol: float = 1e-11
    method: str = eqx.field(static=True, default="auto")

    def __check_init__(self):
        check_positive("singular_tol", self.singular_tol)
        if self.method not in CHECK_METHODS:
            raise ValueError(f"TangentCheck method must be one of {CHECK_METHODS}, got {self.method!r}")


def tangent_eigen_check(K, r0, free, singular_tol):
    """Eigen-analysis of the full-space tangent ``K`` at the state reached, residual ``r0``.

    A prescribed component's row and column are the identity's; its diagonal entry is
    raised above the spectrum of the free block (Gershgorin), so the eigenvalues of the free
    block come first, in ascending order, exactly as the free-space tangent's.

    Returns ``(w, v, zero, scale, step, negative)``: eigenpairs, which of the free block's
    eigenvalues count as zero (``|w| <= singular_tol * scale``, ``scale`` the largest
    ``|w|`` of the free block), the pseudo-inverse Newton step (zero modes left out) and the
    number of negative eigenvalues of the free block.
    """
    Ks = 0.5 * (K + K.T)
    fixed = ~free
    top = 1.0 + 2.0 * jnp.max(jnp.where(free, jnp.sum(jnp.abs(Ks), axis=1), 0.0))
    Ks = Ks + jnp.diag(jnp.where(fixed, top - 1.0, 0.0))
    w, v = jnp.linalg.eigh(Ks)  # ascending: the free block's eigenvalues, then `top`s
    n_free = jnp.sum(free)
    in_block = jnp.arange(w.shape[0]) < n_free
    scale = jnp.maximum(jnp.abs(w[0]), jnp.abs(w[jnp.maximum(n_free - 1, 0)]))
    zero = in_block & (jnp.abs(w) <= singular_tol * scale)
    step = v @ (jnp.where(zero, 0.0, 1.0 / jnp.where(zero, 1.0, w)) * (v.T @ r0))
    return w, v, zero, scale, step, jnp.sum(in_block & (w < 0))
