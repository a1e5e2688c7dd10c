"""The total potential of a rod under its boundary's dead loads, end moments and body force.

Equilibrium is stationarity of ``Pi(X) = E(X) - lam W_ext(X)`` over the free components;
dead loads and the moments about fixed axes (`moment_work`) are conservative, so the tangent
is the Hessian of ``Pi``.
"""

import jax
import jax.numpy as jnp

from ._boundary import Boundary, moment_work
from ._contact import contact_energy
from ._custom_types import Directors
from ._model.energy import element_energies
from ._model.kinematics import element_directors, rod_kinematics
from ._model.rod import Rod


def gravity_work(rod: Rod, X: Directors, g) -> jax.Array:
    """Work of a uniform body force ``g`` per unit mass: ``sum_e m sum_i y^{0i} g . d_i`` [J].

    With ``b*`` uniform, (B.2) gives ``m B^i = m y^{0i} b*`` (``y^{00} = 1``).
    """
    d = element_directors(X, rod.reference.elements.length)
    return jnp.einsum("n,ni,nik,k->", rod.mass, rod.inertia[:, 0, :], d, g)


def external_work(rod: Rod, boundary: Boundary, X: Directors, lam) -> jax.Array:
    """Work of the dead loads, end moments and body force at load factor ``lam``, and of
    the held loads (`Boundary.held_loads`, at every load factor) [J]."""
    work = lam * (jnp.sum(boundary.loads * X) + gravity_work(rod, X, boundary.body_force)
                  + moment_work(rod.reference.nodes, boundary.moments, X))
    if boundary.held_loads is not None:
        work = work + jnp.sum(boundary.held_loads * X)
    return work


def total_potential(rod: Rod, boundary: Boundary, X: Directors, lam) -> jax.Array:
    """``Pi = E(X) + E_contact(X) - W_ext(X)`` [J]; ``+inf`` when an element has ``J <= 0``
    or a contact gap is <= 0 (`contact_energy` of the boundary's `Contact`)."""
    return (jnp.sum(element_energies(rod, X)) + contact_energy(rod, boundary.contact, X)
            - external_work(rod, boundary, X, lam))


def min_jacobian(rod: Rod, X: Directors) -> jax.Array:
    """Smallest of ``J`` and ``det Fbar`` over the elements (inert padding elements of
    `pad_rod`, ``D^{1/2} V = 0``, left out)."""
    kin = rod_kinematics(X, rod.reference)
    real = ~rod.reference.elements.inert
    return jnp.minimum(jnp.min(jnp.where(real, kin.J, jnp.inf)), jnp.min(jnp.where(real, kin.Jbar, jnp.inf)))
