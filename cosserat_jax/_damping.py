"""Dissipation: the dissipative couples (40)-(41) and the rate of material dissipation (39)."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ._custom_types import Directors
from ._misc.linalg import inv3
from ._misc.validate import check_nonnegative, concrete
from ._model.energy import strain_energy
from ._model.kinematics import director_velocities, element_directors
from ._model.rod import Rod


class Damping(eqx.Module):
    """The dissipative couples of Eq. (41); all constants must be >= 0 (42).

    Attributes:
        eta1: bulk viscosity [Pa s] (rate of volume change ``D . I``).
        eta2: shear viscosity [Pa s] (distortional rate ``D'``).
        eta4, eta5: viscosities of the inhomogeneous rates ``beta_1dot``, ``beta_2dot``
            [Pa s m^2]: bending/torsion rates; ``eta H^2 / 12`` is the 3-D analogue.
    """

    eta1: Float[Array, ""] = 0.0
    eta2: Float[Array, ""] = 0.0
    eta4: Float[Array, ""] = 0.0
    eta5: Float[Array, ""] = 0.0

    def __check_init__(self):
        for name in ("eta1", "eta2", "eta4", "eta5"):
            check_nonnegative(name, getattr(self, name))

    @property
    def is_zero(self) -> bool:
        """True when every constant is concretely zero (no dissipation is computed)."""
        vals = [concrete(getattr(self, n)) for n in ("eta1", "eta2", "eta4", "eta5")]
        return all(v is not None and np.all(v == 0) for v in vals)


def _element_dissipative_couples(d, w, eref, damping):
    """``t_check^0..t_check^5`` (6, 3) of one element, Eqs. (40)-(41).

    (41) prints ``T_check = D^{1/2} V [...]``; we read its left side as ``d^{1/2} T_check``,
    the quantity that (53) gives for the elastic part (energy-like, ``m = rho_0 D^{1/2} V``):
    as printed, the dissipation ``d^{1/2} T_check . D`` would scale with the arbitrary length
    of the reference directors.  Read this way ``eta1, eta2`` are 3-D viscosities [Pa s].
    (20) prints ``L d_4`` in the rate of ``beta_2``; it is ``L d_5``.
    """
    dmat = jnp.stack([d[1], d[2], d[3]], axis=1)
    dinv, _ = inv3(dmat)  # rows d^i (15)
    Dmat = jnp.stack([eref.directors[1], eref.directors[2], eref.directors[3]], axis=1)
    Finv = Dmat @ dinv  # F^{-1} = D_i x d^i
    L = jnp.einsum("ia,ib->ab", w[1:4], dinv)  # (17)
    D = 0.5 * (L + L.T)
    trD = jnp.trace(D)
    Dp = D - trD / 3.0 * jnp.eye(3)
    dV = eref.dhalf * eref.volume
    dT = dV * (damping.eta1 * trD * jnp.eye(3) + 2.0 * damping.eta2 * Dp)
    bdot1 = Finv @ (w[4] - L @ d[4])  # (20)
    bdot2 = Finv @ (w[5] - L @ d[5])
    D1, D2 = eref.reciprocal[0], eref.reciprocal[1]
    t4 = damping.eta4 * dV * jnp.dot(D1, D1) * (Finv.T @ bdot1)  # (41)
    t5 = damping.eta5 * dV * jnp.dot(D2, D2) * (Finv.T @ bdot2)
    A = dT - jnp.outer(t4, d[4]) - jnp.outer(t5, d[5])
    t123 = dinv @ A.T  # row i: A d^i (40)
    return jnp.concatenate([jnp.zeros((1, 3)), t123, t4[None], t5[None]], axis=0)


def dissipative_couples(rod: Rod, damping: Damping, X: Directors, Xdot: Directors):
    """Dissipative director couples ``t_check^0..t_check^5`` (N, 6, 3), Eqs. (40)-(41)."""
    L = rod.reference.elements.length
    d, w = element_directors(X, L), element_directors(Xdot, L)
    return jax.vmap(_element_dissipative_couples, in_axes=(0, 0, 0, None))(
        d, w, rod.reference.elements, damping
    )


def dissipation_rate(rod: Rod, damping: Damping, X: Directors, Xdot: Directors):
    """Rate of material dissipation ``sum_e d^{1/2} D = sum_e sum_i t_check^i . w_i`` [W] (39).

    Non-negative for any motion when the constants satisfy (42).
    """
    w = director_velocities(Xdot, rod.reference)
    return jnp.sum(dissipative_couples(rod, damping, X, Xdot) * w)


def damping_forces(rod: Rod, damping: Damping, X: Directors, Xdot: Directors) -> Directors:
    """Nodal dissipative forces (N+1, 3, 3): the director couples mapped like ``dE/dX``."""
    t = dissipative_couples(rod, damping, X, Xdot)
    _, pullback = jax.vjp(lambda Y: element_directors(Y, rod.reference.elements.length), X)
    return pullback(t)[0]


class Rayleigh(eqx.Module):
    """Rayleigh damping ``C = alpha M + beta K``, as structural codes use it.

    The dissipative force is ``alpha M Xdot + beta K(X) Xdot`` with ``M`` the mass operator
    (147) and ``K(X)`` the current tangent stiffness of the strain energy (one
    Jacobian-vector product of the internal forces).  The mass-proportional part acts on
    absolute velocities, so it damps rigid motions as well; the stiffness-proportional
    part is the linearised (not objective) form, exact for small motions about an
    unstressed or equilibrium state.  A mode of frequency ``w`` is damped with the ratio
    ``zeta = alpha / (2 w) + beta w / 2``.

    Attributes:
        alpha: mass-proportional coefficient [1/s] (>= 0).
        beta: stiffness-proportional coefficient [s] (>= 0).
    """

    alpha: Float[Array, ""] = 0.0
    beta: Float[Array, ""] = 0.0

    def __check_init__(self):
        for name in ("alpha", "beta"):
            check_nonnegative(name, getattr(self, name))

    @property
    def is_zero(self) -> bool:
        """True when both coefficients are concretely zero."""
        vals = [concrete(self.alpha), concrete(self.beta)]
        return all(v is not None and np.all(v == 0) for v in vals)


def rayleigh_forces(rod: Rod, rayleigh: Rayleigh, mass_mv, X: Directors, Xdot: Directors) -> Directors:
    """Nodal Rayleigh forces ``alpha M Xdot + beta K(X) Xdot`` (N+1, 3, 3).

    ``mass_mv`` applies the mass operator (`MassOperator.mv`); ``K(X) Xdot`` is the
    directional derivative of the internal forces ``dE/dX`` (no tangent is formed).
    """
    grad = jax.grad(lambda Y: strain_energy(rod, Y))
    _, kv = jax.jvp(grad, (X,), (Xdot,))
    return rayleigh.alpha * mass_mv(Xdot) + rayleigh.beta * kv
