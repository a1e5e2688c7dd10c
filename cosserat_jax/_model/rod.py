"""The rod model: reference geometry, material, constitutive constants and inertia."""

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from .._misc.validate import check_positive
from .geometry import ReferenceRod
from .inertia import director_inertia
from .material import AbstractMaterial, MooneyRivlin
from .paper_values import DEFAULT_DENSITY, PAPER_K
from .psi import AbstractPsi, galerkin_constants, paper_constants


class Rod(eqx.Module):
    """A rod model: reference geometry, material, constitutive constants and inertia.

    Attributes:
        reference: the `ReferenceRod` (N elements).
        material: the 3-D strain energy ``Sigma*`` (`AbstractMaterial`).
        psi: inhomogeneous energy (an `AbstractPsi`: `PaperPsi`, `QuadraticPsi`, ...),
            leaves (N, ...).
        inertia: director inertias ``y^{ij}`` (N, 6, 6).
        density: reference mass density ``rho_0*`` [kg/m^3].
    """

    reference: ReferenceRod
    material: AbstractMaterial
    psi: AbstractPsi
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
    k=PAPER_K,
    constants="paper",
    inertia: str = "paper",
    density=DEFAULT_DENSITY,
) -> Rod:
    """Assemble a `Rod` with the paper's defaults.

    Arguments:
        reference: reference geometry.
        material: defaults to `MooneyRivlin(mu=10 GPa, nu=0.25)` (Eq. 89).
        k: hour-glass constant of (121) (used by ``constants="paper"``); the paper's
            0.001 is the default, `HOURGLASS_CONTROL_K` (0.1) removes the spurious
            hour-glass instability (docs/hourglass.md).
        constants: ``"paper"`` (100, 116, 121, 66), ``"galerkin"`` (D.10), or an
            `AbstractPsi` instance (`PaperPsi`, `QuadraticPsi`, your own).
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
    elif isinstance(constants, AbstractPsi):
        psi = constants
    else:
        raise TypeError(f"constants must be 'paper', 'galerkin' or an AbstractPsi, got {type(constants).__name__}")
    return Rod(
        reference=reference,
        material=material,
        psi=psi,
        inertia=director_inertia(reference, inertia),
        density=jnp.asarray(density, jnp.float64),
    )
