"""The scaled unknowns and residual of the static problem.

The unknowns are the free local components of a `Boundary`, scaled (``d0*`` by the rod
length, ``d1*, d2*`` as they are), and the residual is the gradient of ``Pi / (E* V_rod)``
(`total_potential`) with respect to them, so tolerances are dimensionless.  The `masked_*`
forms work on all ``9 (N+1)`` components with the prescribed ones pinned by identity rows
under a traced mask, so that which components a boundary prescribes is data, not the shape
of a compiled program.
"""

import equinox as eqx
import jax
import jax.numpy as jnp

from .._boundary import Boundary
from .._contact import feasible_fraction
from .._custom_types import Directors
from .._model.rod import Rod
from .._potential import total_potential


class Scales(eqx.Module):
    """Scales of the unknowns (``d0*`` / `length` [m]) and of the potential (`energy` [J])."""

    length: jax.Array
    energy: jax.Array


def default_scales(rod: Rod) -> Scales:
    """The rod's total length and ``E* V_rod`` (its Young's modulus times its volume)."""
    el = rod.reference.elements
    return Scales(
        length=rod.reference.total_length,
        # rods of different materials (`ElementMaterials`): Young's modulus per element
        energy=(rod.material.young * jnp.sum(el.dhalf * el.volume) if jnp.ndim(rod.material.young) == 0
                else jnp.sum(rod.material.young * el.dhalf * el.volume)),
    )


def component_scale(boundary: Boundary, scales: Scales):
    """Scale of every component: ``d0*`` by the rod length, ``d1*, d2*`` as they are."""
    return jnp.ones(boundary.start.shape).at[:, 0, :].set(scales.length).reshape(-1)


def _unknown_scale(boundary: Boundary, scales: Scales):
    return component_scale(boundary, scales)[boundary.free_index]


def to_state(boundary: Boundary, scales: Scales, u, lam) -> Directors:
    """Scaled free unknowns -> nodal directors."""
    return boundary.full(u * _unknown_scale(boundary, scales), lam)


def to_unknowns(boundary: Boundary, scales: Scales, X, lam):
    """Nodal directors -> scaled free unknowns."""
    return boundary.reduce(X, lam) / _unknown_scale(boundary, scales)


def _scaled_potential(u, args):
    rod, boundary, lam, scales = args
    X = to_state(boundary, scales, u, lam)
    return total_potential(rod, boundary, X, lam) / scales.energy


def residual(u, args):
    """Scaled residual: gradient of ``Pi / E_scale`` w.r.t. the scaled free unknowns.

    NaN wherever an element has ``J <= 0`` (infinite energy), so Newton rejects such states.
    """
    val, g = jax.value_and_grad(_scaled_potential)(u, args)
    return jnp.where(jnp.isfinite(val), g, jnp.nan)


def tangent(u, args):
    """Exact tangent ``d residual / d u`` by forward-mode autodiff (``jax.jacfwd``)."""
    return jax.jacfwd(residual)(u, args)


def masked_state(boundary: Boundary, scales: Scales, free, u, lam) -> Directors:
    """`to_state` over every component: ``u`` (all components, scaled) where `free`, the
    prescribed values elsewhere (so those entries of ``u`` never reach the energy)."""
    local = jnp.where(free, u * component_scale(boundary, scales), boundary.prescribed_at(lam).reshape(-1))
    local = local.reshape(boundary.start.shape)
    return boundary.tied(jnp.einsum("njab,nja->njb", boundary.frames_at(lam), local))


def masked_unknowns(boundary: Boundary, scales: Scales, X, lam):
    """`to_unknowns` over every component (the inverse of `masked_state` on free entries)."""
    local = jnp.einsum("njab,njb->nja", boundary.frames_at(lam), X).reshape(-1)
    return local / component_scale(boundary, scales)


def _masked_potential(u, args):
    rod, boundary, lam, scales, free = args
    X = masked_state(boundary, scales, free, u, lam)
    return total_potential(rod, boundary, X, lam) / scales.energy


def masked_residual(u, args):
    """`residual` over every component, for a boundary given as a traced mask.

    ``args = (rod, all-free boundary, lam, scales, free)``: rows of free components are the
    scaled gradient of ``Pi``; a prescribed component ``i`` has the row ``u_i - p_i`` (its
    prescribed value, scaled), so its tangent row is the identity and its column is zero in
    the free rows.  Newton's iterates on the free components are those of `residual`.
    NaN where an element has ``J <= 0``.
    """
    rod, boundary, lam, scales, free = args
    val, g = jax.value_and_grad(_masked_potential)(u, args)
    r = jnp.where(free, g, u - boundary.prescribed_at(lam).reshape(-1) / component_scale(boundary, scales))
    return jnp.where(jnp.isfinite(val), r, jnp.nan)


def masked_step_fraction(u, u_next, args):
    """The fraction in (0, 1] of the move ``u -> u_next`` (scaled unknowns of
    `masked_residual`, ``args`` as there) that keeps every contact gap positive
    (`feasible_fraction`; 1 without contact): the Newton steps' and predictors' limit."""
    rod, boundary, lam, scales, free = args
    if boundary.contact is None:
        return jnp.ones(())
    x0 = masked_state(boundary, scales, free, u, lam)[:, 0]
    x1 = masked_state(boundary, scales, free, u_next, lam)[:, 0]
    return feasible_fraction(rod, boundary.contact, x0, x1)
