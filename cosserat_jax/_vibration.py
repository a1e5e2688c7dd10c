"""Linear vibration about an equilibrium: the generalized eigenproblem ``K v = w^2 M v``.

``K`` is the Hessian of the total potential and ``M`` the mass operator (147), both on the
free (local) components of a `Boundary`.  Dense, for modest N (the eigen-analysis of an
n-dof system is O(n^3) anyway); the mass is assembled from its banded form.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from ._boundary import Boundary
from ._energy import Rod
from ._mass import mass_operator
from ._static import total_potential


class Vibration(eqx.Module):
    """Natural frequencies and mode shapes.

    Attributes:
        omega2: eigenvalues ``w^2`` [1/s^2], ascending (rigid modes ~ 0).
        frequencies_hz: ``sqrt(max(w^2, 0)) / 2 pi`` [Hz].
        modes: (n_free, N+1, 3, 3) mass-normalized mode shapes as nodal director increments.
    """

    omega2: Float[Array, " n"]
    frequencies_hz: Float[Array, " n"]
    modes: Float[Array, "n nodes 3 3"]


def free_matrices(rod: Rod, boundary: Boundary, X, lam=1.0):
    """Dense stiffness and mass matrices on the free local components at ``(X, lam)``."""
    lam = jnp.asarray(lam, jnp.float64)
    u0 = boundary.reduce(X, lam)
    pot = lambda u: total_potential(rod, boundary, boundary.full(u, lam), lam)
    K = jax.hessian(pot)(u0)
    frames = boundary.frames_at(lam)  # (n, 3, 3, 3): [node, director, local, xyz]
    Mfull = mass_operator(rod).as_dense().reshape(frames.shape[0], 3, 3, frames.shape[0], 3, 3)
    Mloc = jnp.einsum("ijab,ijbkcd,kced->ijakce", frames, Mfull, frames)
    n = frames.shape[0] * 9
    Mloc = Mloc.reshape(n, n)[boundary.free_index][:, boundary.free_index]
    return 0.5 * (K + K.T), 0.5 * (Mloc + Mloc.T)


def natural_frequencies(rod: Rod, boundary: Boundary, X, lam=1.0) -> Vibration:
    """Natural frequencies and modes about the equilibrium ``X`` at load factor ``lam``.

    Arguments:
        rod: the rod (its inertia preset and density define ``M``).
        boundary: constraints; only free components vibrate.
        X: equilibrium nodal directors (N+1, 3, 3).
        lam: load factor of the equilibrium (loads enter ``K`` through the potential).
    """
    K, M = free_matrices(rod, boundary, X, lam)
    L = jnp.linalg.cholesky(M)
    Li = jax.scipy.linalg.solve_triangular(L, jnp.eye(L.shape[0]), lower=True)
    A = Li @ K @ Li.T
    w2, V = jnp.linalg.eigh(0.5 * (A + A.T))
    vecs = Li.T @ V  # M-orthonormal
    lam = jnp.asarray(lam, jnp.float64)
    zero = boundary.full(jnp.zeros(boundary.n_free), lam)
    modes = jax.vmap(lambda v: boundary.full(v, lam) - zero)(vecs.T)
    return Vibration(omega2=w2, frequencies_hz=jnp.sqrt(jnp.maximum(w2, 0.0)) / (2 * jnp.pi), modes=modes)
