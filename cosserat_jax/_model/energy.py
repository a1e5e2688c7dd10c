"""The strain energy of a rod; forces by automatic differentiation.

One energy, everything else derived from it: the element strain energy
``m Sigma = m [Sigma*(Cbar) + Psi]`` (50, 58, 65) is a pure function of the element
directors; the intrinsic director couples are ``t^i = d(m Sigma)/d(d_i)`` (the power
identity (13) with zero elastic dissipation (23)) and the nodal internal forces are the
gradient of the total strain energy with respect to the nodal directors ``X``.
"""

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from .._custom_types import Directors
from .._misc.exported import exported_jit
from .kinematics import element_directors, element_kinematics
from .material import material_axis
from .rod import Rod


def element_energy(d: Float[Array, "6 3"], eref, material, psi_e) -> Float[Array, ""]:
    """Strain energy ``m Sigma`` [J] of one element from its directors ``d_0..d_5``.

    ``m Sigma = D^{1/2} V W(Cbar) + m Psi`` (50, 58, 65).  A deformation with
    ``J <= 0`` or ``det Fbar <= 0`` (49) has energy ``+inf`` (never NaN).  An element with
    ``D^{1/2} V = 0`` is an inert padding element (`pad_rod`): energy 0 for any ``d``.
    """
    inert = eref.inert
    # its kinematics from the reference directors: finite, whatever its nodes do
    kin = element_kinematics(jnp.where(inert, eref.directors, d), eref)
    valid = (kin.J > 0) & (kin.Jbar > 0)
    # Evaluate on a harmless stand-in where invalid, so no NaN reaches value or gradient.
    Cbar = jnp.where(valid, kin.Cbar, jnp.eye(3))
    dV = eref.dhalf * eref.volume
    e = dV * material(Cbar) + psi_e.energy(kin.beta, kin.kappa, dV)
    return jnp.where(inert, 0.0, jnp.where(valid, e, jnp.inf))


def element_energies(rod: Rod, X: Directors) -> Float[Array, " elements"]:
    """Strain energy of every element (N,) [J]."""
    d = element_directors(X, rod.reference.elements.length)
    return jax.vmap(element_energy, in_axes=(0, 0, material_axis(rod.material), 0))(
        d, rod.reference.elements, rod.material, rod.psi
    )


def strain_energy(rod: Rod, X: Directors) -> Float[Array, ""]:
    """Total strain energy of the rod [J], a pure function of ``X`` (N+1, 3, 3)."""
    return jnp.sum(element_energies(rod, X))


@exported_jit
def internal_forces(rod: Rod, X: Directors) -> Directors:
    """Nodal internal forces ``dE/dX`` (N+1, 3, 3): [N] for ``d0*``, [N m] for ``d1*, d2*``.

    In equilibrium without body force these equal the applied nodal loads (139, 147).
    """
    return jax.grad(strain_energy, argnums=1)(rod, X)


@exported_jit
def element_couples(rod: Rod, X: Directors) -> Float[Array, "elements 6 3"]:
    """Intrinsic director couples ``t^0..t^5`` (N, 6, 3) of every element (Eq. 9).

    ``t^i = d(m Sigma)/d(d_i)`` by autodiff; ``t^0 = 0`` by translation invariance.
    Units: [N m] for ``t^1, t^2, t^3``, [N m^2] for ``t^4, t^5``.
    """
    d = element_directors(X, rod.reference.elements.length)
    grad = jax.grad(element_energy)
    return jax.vmap(grad, in_axes=(0, 0, material_axis(rod.material), 0))(
        d, rod.reference.elements, rod.material, rod.psi)


@exported_jit
def element_stress(rod: Rod, X: Directors) -> Float[Array, "elements 3 3"]:
    """The tensor ``T = d^{-1/2} sum_i t^i x d_i`` (9) of every element [N m]."""
    d = element_directors(X, rod.reference.elements.length)
    t = element_couples(rod, X)
    dhalf = jnp.einsum("ni,ni->n", jnp.cross(d[:, 1], d[:, 2]), d[:, 3])
    return jnp.einsum("nai,naj->nij", t[:, 1:], d[:, 1:]) / dhalf[:, None, None]
