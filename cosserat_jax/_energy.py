"""The rod model and its strain energy; forces by automatic differentiation.

One energy, everything else derived from it: the element strain energy
``m Sigma = m [Sigma*(Cbar) + Psi]`` (50, 58, 65) is a pure function of the element
directors; the intrinsic director couples are ``t^i = d(m Sigma)/d(d_i)`` (the power
identity (13) with zero elastic dissipation (23)) and the nodal internal forces are the
gradient of the total strain energy with respect to the nodal directors ``X``.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from ._constants import PaperPsi, QuadraticPsi, director_inertia, galerkin_constants, paper_constants
from ._custom_types import Directors
from ._geometry import ReferenceRod
from ._kinematics import element_directors, element_kinematics
from ._material import AbstractMaterial, MooneyRivlin
from ._validate import check_positive


class Rod(eqx.Module):
    """A rod model: reference geometry, material, constitutive constants and inertia.

    Attributes:
        reference: the `ReferenceRod` (N elements).
        material: the 3-D strain energy ``Sigma*`` (`AbstractMaterial`).
        psi: inhomogeneous energy (`PaperPsi` or `QuadraticPsi`), leaves (N, ...).
        inertia: director inertias ``y^{ij}`` (N, 6, 6).
        density: reference mass density ``rho_0*`` [kg/m^3].
    """

    reference: ReferenceRod
    material: AbstractMaterial
    psi: PaperPsi | QuadraticPsi
    inertia: Float[Array, "elements 6 6"]
    density: Float[Array, ""]

    @property
    def n_elements(self) -> int:
        return self.reference.n_elements

    @property
    def mass(self) -> Float[Array, " elements"]:
        """Element masses ``m = rho_0* D^{1/2} V`` (C.9) [kg]."""
        el = self.reference.elements
        return self.density * el.dhalf * el.volume


def make_rod(
    reference: ReferenceRod,
    material: AbstractMaterial | None = None,
    *,
    k=0.001,
    constants="paper",
    inertia: str = "paper",
    density=7800.0,
) -> Rod:
    """Assemble a `Rod` with the paper's defaults.

    Arguments:
        reference: reference geometry.
        material: defaults to `MooneyRivlin(mu=10 GPa, nu=0.25)` (Eq. 89).
        k: hour-glass constant of (121) (used by ``constants="paper"``); the paper's
            0.001 is the default, `HOURGLASS_CONTROL_K` (0.1) removes the spurious
            hour-glass instability (docs/hourglass.md).
        constants: ``"paper"`` (100, 116, 121, 66), ``"galerkin"`` (D.10), or a
            `PaperPsi`/`QuadraticPsi` instance.
        inertia: ``"paper"``, ``"integrated"`` or ``"diagonal"`` (see `director_inertia`).
        density: ``rho_0*`` [kg/m^3]; the paper gives none, 7800 is our default.
    """
    material = MooneyRivlin() if material is None else material
    check_positive("density", density)
    if isinstance(constants, str):
        if constants == "paper":
            psi = paper_constants(reference, material, k)
        elif constants == "galerkin":
            psi = galerkin_constants(reference, material)
        else:
            raise ValueError(f"constants must be 'paper', 'galerkin' or a Psi module, got {constants!r}")
    else:
        psi = constants
    return Rod(
        reference=reference,
        material=material,
        psi=psi,
        inertia=director_inertia(reference, inertia),
        density=jnp.asarray(density, jnp.float64),
    )


def element_energy(d: Float[Array, "6 3"], eref, material, psi_e) -> Float[Array, ""]:
    """Strain energy ``m Sigma`` [J] of one element from its directors ``d_0..d_5``.

    ``m Sigma = D^{1/2} V W(Cbar) + m Psi`` (50, 58, 65).  A deformation with
    ``J <= 0`` or ``det Fbar <= 0`` (49) has energy ``+inf`` (never NaN).  An element with
    ``D^{1/2} V = 0`` is an inert padding element (`_padding`): energy 0 for any ``d``.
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
    return jax.vmap(element_energy, in_axes=(0, 0, None, 0))(
        d, rod.reference.elements, rod.material, rod.psi
    )


def strain_energy(rod: Rod, X: Directors) -> Float[Array, ""]:
    """Total strain energy of the rod [J], a pure function of ``X`` (N+1, 3, 3)."""
    return jnp.sum(element_energies(rod, X))


@eqx.filter_jit
def internal_forces(rod: Rod, X: Directors) -> Directors:
    """Nodal internal forces ``dE/dX`` (N+1, 3, 3): [N] for ``d0*``, [N m] for ``d1*, d2*``.

    In equilibrium without body force these equal the applied nodal loads (139, 147).
    """
    return jax.grad(strain_energy, argnums=1)(rod, X)


@eqx.filter_jit
def element_couples(rod: Rod, X: Directors) -> Float[Array, "elements 6 3"]:
    """Intrinsic director couples ``t^0..t^5`` (N, 6, 3) of every element (Eq. 9).

    ``t^i = d(m Sigma)/d(d_i)`` by autodiff; ``t^0 = 0`` by translation invariance.
    Units: [N m] for ``t^1, t^2, t^3``, [N m^2] for ``t^4, t^5``.
    """
    d = element_directors(X, rod.reference.elements.length)
    grad = jax.grad(element_energy)
    return jax.vmap(grad, in_axes=(0, 0, None, 0))(d, rod.reference.elements, rod.material, rod.psi)


@eqx.filter_jit
def element_stress(rod: Rod, X: Directors) -> Float[Array, "elements 3 3"]:
    """The tensor ``T = d^{-1/2} sum_i t^i x d_i`` (9) of every element [N m]."""
    d = element_directors(X, rod.reference.elements.length)
    t = element_couples(rod, X)
    dhalf = jnp.einsum("ni,ni->n", jnp.cross(d[:, 1], d[:, 2]), d[:, 3])
    return jnp.einsum("nai,naj->nij", t[:, 1:], d[:, 1:]) / dhalf[:, None, None]
