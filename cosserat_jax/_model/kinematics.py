"""Element kinematics: from nodal directors ``X`` to ``d_i``, ``F``, ``J``, ``beta``, ``kappa``.

Equation numbers refer to Rubin (2001).  All functions act on one element; the rod-level
functions `vmap` them over elements.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from .._custom_types import Directors
from .._misc.exported import exported_jit
from .._misc.linalg import det3, inv3


def element_directors(
    X: Directors, length: Float[Array, " elements"]
) -> Float[Array, "elements 6 3"]:
    """Element directors ``d_0..d_5`` of every element from the nodal directors (Eq. 69).

    Arguments:
        X: nodal directors (N+1, 3, 3) ``[node, (d0*, d1*, d2*), xyz]``.
        length: reference element lengths ``L`` (N,) [m].

    Returns:
        (N, 6, 3): ``d0 = (d0*_I + d0*_{I+1})/2``, ``d1``, ``d2`` (averages),
        ``d3 = (d0*_{I+1} - d0*_I)/L``, ``d4``, ``d5`` (differences over ``L``).
    """
    a, b = X[:-1], X[1:]
    mean = 0.5 * (a + b)
    diff = (b - a) / length[:, None, None]
    return jnp.concatenate([mean[:, :1], mean[:, 1:], diff[:, :1], diff[:, 1:]], axis=1)


def director_velocities(Xdot: Directors, reference) -> Float[Array, "elements 6 3"]:
    """Element director velocities ``w_0..w_5`` (N, 6, 3) from nodal rates (Eq. 141)."""
    return element_directors(Xdot, reference.elements.length)


class Kinematics(eqx.Module):
    """Kinematic quantities of one element.

    Attributes:
        F: deformation tensor (16), (3, 3).
        J: ``det F = d^{1/2}/D^{1/2}`` (16).
        beta: ``beta_alpha = F^{-1} d_{3+alpha} - D_{3+alpha}`` (18), (2, 3) [1/m].
        kappa: ``kappa[alpha-1, i-1] = kappa^i_alpha = L D^i . beta_alpha`` (61), (2, 3).
        omega: ``(omega_1, omega_2)`` of (65b, c).
        Fbar: ``F (I + beta_alpha x V^alpha)`` (47).
        Cbar: ``Fbar^T Fbar`` (47).
        Jbar: ``det Fbar``.
        reciprocal: rows ``d^1, d^2, d^3`` (15).
    """

    F: Float[Array, "3 3"]
    J: Float[Array, ""]
    beta: Float[Array, "2 3"]
    kappa: Float[Array, "2 3"]
    omega: Float[Array, "2"]
    Fbar: Float[Array, "3 3"]
    Cbar: Float[Array, "3 3"]
    Jbar: Float[Array, ""]
    reciprocal: Float[Array, "3 3"]


def element_kinematics(d: Float[Array, "6 3"], eref) -> Kinematics:
    """Kinematics of one element from its directors ``d_0..d_5`` (6, 3).

    `eref` is one element's slice of `ElementReference` (unbatched leaves).
    """
    dmat = jnp.stack([d[1], d[2], d[3]], axis=1)  # columns d_1, d_2, d_3
    Dmat = jnp.stack([eref.directors[1], eref.directors[2], eref.directors[3]], axis=1)
    F = dmat @ eref.reciprocal  # F = d_i x D^i (16)
    dinv, dhalf = inv3(dmat)  # rows d^i
    J = dhalf / eref.dhalf
    dd = d[4:6]  # d_4, d_5
    DD = eref.directors[4:6]
    # kappa^i_alpha = L D^i . (F^{-1} d_{3+a} - D_{3+a}) = L (d^i . d_{3+a} - D^i . D_{3+a})
    kappa = eref.length * (dd @ dinv.T - DD @ eref.reciprocal.T)
    beta = kappa @ Dmat.T / eref.length  # beta_a = sum_i kappa^i_a D_i / L
    # F beta_a = d_{3+a} - F D_{3+a}, so Fbar needs no inverse (47).
    Fbar = F + jnp.einsum("ai,aj->ij", dd - DD @ F.T, eref.v_alpha)
    Cbar = Fbar.T @ Fbar
    Jbar = det3(Fbar)
    omega = 0.5 * jnp.array([kappa[0, 1] - kappa[1, 0], kappa[0, 1] + kappa[1, 0]])
    return Kinematics(F, J, beta, kappa, omega, Fbar, Cbar, Jbar, dinv)


# jitted: called eagerly (post-processing), its small operations would each be compiled
# anew per rod size; as one program it compiles once per size
@exported_jit
def rod_kinematics(X: Directors, reference) -> Kinematics:
    """`element_kinematics` of every element (leaves with a leading element axis)."""
    d = element_directors(X, reference.elements.length)
    return jax.vmap(element_kinematics)(d, reference.elements)
