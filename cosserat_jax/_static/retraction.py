"""Newton's update along rotations: a retraction of the additive step onto the rod.

Newton's step ``u -> u - du`` is additive in the directors, so a step that rotates a
cross-section by ``theta`` also lengthens its directors ``d1*, d2*`` by ``theta^2 / 2``, and
one that rotates an element's chord ``d0*(I+1) - d0*(I)`` lengthens the element as much.
In a slender rod those spurious strains are stiff: an axial strain of ``(H / L)^2`` already
gives an axial force of the order of the rod's Euler load, whose geometric stiffness then
spoils the next tangent's bending block.  Measured (the paper's N = 32 cantilever at
``P / (mu* A) = 0.01``): Newton zig-zags between stretched and bent iterates, 23
iterations in three equal increments.

`masked_retraction` keeps the step's first-order part and applies its rotations exactly:
per node the infinitesimal rotation ``w`` that best explains the change of ``d1*, d2*``
(least squares) is applied by Rodrigues' formula, the rest of the change (the section's
stretch and shear) added on; per element the chord is rotated likewise, and the centroids
are rebuilt from the chords by a least-squares fit (a tridiagonal solve, O(N)) anchored
at the nodes whose centroid the boundary prescribes.  Since the update is the additive
one to first order (``u + du + O(du^2)``), Newton keeps its quadratic convergence and its
fixed points (the equilibria); measured, the same three increments take 14 iterations
(`solve_equilibrium`'s default stepping: 27 -> 16, `benchmarks/README.md`).
Prescribed components keep their values.  Not for contact (whose step limit is a
straight segment) or joints (tied nodes): `default_solver` uses it without either.
"""

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from .scaling import masked_state, masked_unknowns

# weight of a node's own additive centroid in the least-squares fit of the centroids to the
# rotated chords, where the boundary prescribes none of its centroid: small, so the chords
# decide (it moves the fit by ~ FREE_ANCHOR N^2 of the chords' second-order defect), but
# nonzero, so a rod held nowhere stays determinate (its mean then carries round-off of
# ~ eps / FREE_ANCHOR of that defect: the update stays the additive one to first order)
FREE_ANCHOR = 1e-12


def rotate(w: Float[Array, "3"], v: Float[Array, "*k 3"]) -> Float[Array, "*k 3"]:
    """``R(w) v``: the rotation by the vector ``w`` (angle ``|w|`` about ``w / |w|``,
    Rodrigues' formula, smooth at ``w = 0``) applied to each vector of ``v``."""
    t2 = jnp.sum(w * w)
    small = t2 < 1e-12
    t = jnp.sqrt(jnp.where(small, 1.0, t2))
    a = jnp.where(small, 1.0 - t2 / 6.0, jnp.sin(t) / t)
    b = jnp.where(small, 0.5 - t2 / 24.0, (1.0 - jnp.cos(t)) / jnp.where(small, 1.0, t2))
    wv = jnp.cross(w, v)
    return v + a * wv + b * jnp.cross(w, wv)


def _section(D: Float[Array, "2 3"], V: Float[Array, "2 3"]) -> Float[Array, "2 3"]:
    """The section vectors ``D`` after the additive change ``V``, its rotation part exact."""
    # the w minimising sum |w x d - v|^2: (sum |d|^2 I - d d^T) w = sum d x v
    M = jnp.sum(jnp.sum(D * D, axis=1)[:, None, None] * jnp.eye(3) - D[:, :, None] * D[:, None, :], axis=0)
    w = jnp.linalg.solve(M, jnp.sum(jnp.cross(D, V), axis=0))
    return rotate(w, D) + V - jnp.cross(w, D)


def _chord(c: Float[Array, "3"], dc: Float[Array, "3"]) -> Float[Array, "3"]:
    """The chord ``c`` after the additive change ``dc``: its rotation ``c x dc / |c|^2`` exact."""
    w = jnp.cross(c, dc) / jnp.maximum(jnp.sum(c * c), jnp.finfo(c.dtype).tiny)
    return rotate(w, c) + dc - jnp.cross(w, c)


def retracted_directors(rod, X: Float[Array, "nodes 3 3"], X_add: Float[Array, "nodes 3 3"],
                        anchored) -> Float[Array, "nodes 3 3"]:
    """The nodal directors after the additive move ``X -> X_add`` with its rotations applied
    exactly (see the module docstring); ``anchored`` (N+1,) bool: nodes whose centroid keeps
    its additive value (a prescribed one).  Inert elements (padding, `pad_rod`) carry no
    chord."""
    V = X_add - X
    sections = jax.vmap(_section)(X[:, 1:], V[:, 1:])
    c = X[1:, 0] - X[:-1, 0]
    dc = V[1:, 0] - V[:-1, 0]
    # the rotated chords' defect from the additive ones (second order in the step)
    defect = jax.vmap(_chord)(c, dc) - (c + dc)
    live = jnp.where(rod.reference.elements.inert, 0.0, 1.0)
    W = jnp.where(anchored, 1.0, FREE_ANCHOR)
    # min sum_e live_e |y(e+1) - y(e) - defect_e|^2 + sum_n W_n |y_n|^2: (D^T L D + W) y = D^T L defect
    zero = jnp.zeros(1, X.dtype)
    diag = jnp.concatenate([live, zero]) + jnp.concatenate([zero, live]) + W
    off = -live
    rhs = (jnp.concatenate([zero, live])[:, None] * jnp.concatenate([jnp.zeros((1, 3)), defect])
           - jnp.concatenate([live, zero])[:, None] * jnp.concatenate([defect, jnp.zeros((1, 3))]))
    y = jax.lax.linalg.tridiagonal_solve(jnp.concatenate([zero, off]), diag, jnp.concatenate([off, zero]), rhs)
    return jnp.concatenate([(X_add[:, 0] + y)[:, None], sections], axis=1)


def masked_retraction(u, u_next, args):
    """The update of `masked_residual`'s unknowns from ``u`` towards ``u_next`` (``u`` plus an
    additive Newton step or predictor) with its rotations of sections and chords applied
    exactly: ``u_next + O(|u_next - u|^2)``; prescribed components as in ``u_next``.

    Arguments:
        u, u_next: (9 (N+1),) scaled unknowns.
        args: ``(rod, all-free boundary, lam, scales, free)`` as for `masked_residual`.
    """
    rod, boundary, lam, scales, free = args
    X = masked_state(boundary, scales, free, u, lam)
    X_add = masked_state(boundary, scales, free, u_next, lam)
    anchored = ~jnp.all(free.reshape(X.shape)[:, 0], axis=-1)
    Xr = retracted_directors(rod, X, X_add, anchored)
    return jnp.where(free, masked_unknowns(boundary, scales, Xr, lam), u_next)
