"""Three-dimensional strain-energy functions ``rho_0* Sigma*(C)`` (per unit reference volume).

A material is any `eqx.Module` with ``__call__(C) -> W`` returning the strain energy per
unit reference volume [Pa] of the right Cauchy-Green tensor ``C`` (3, 3).  The element code
(`cosserat_jax.element_energy`) only calls it, so any isotropic law plugs in without
touching element code.  Each material also exposes its small-strain moduli `young`, `shear`
and `bulk`, from which the constitutive constants of Section 8 and (D.10) are built.
"""

import abc

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._misc.arrays import as_float, namespace, to_jax
from .._misc.linalg import det3
from .._misc.validate import check_open_interval, check_positive
from .paper_values import PAPER_MU, PAPER_NU

INCOMPRESSIBLE_BULK_RATIO = 1.0e3
"""The penalty bulk modulus of the incompressible limit ``G = E/3``, as a multiple of ``mu*`` (`from_moduli`)."""


class AbstractMaterial(eqx.Module):
    """Isotropic hyperelastic material: ``W(C)`` per unit reference volume [Pa].

    Implement `__call__` and the small-strain moduli `young`, `shear` and `bulk` (the
    constants of Section 8 and of the Galerkin element (D.10) are built from them).
    """

    @abc.abstractmethod
    def __call__(self, C: Float[Array, "3 3"]) -> Float[Array, ""]:
        """Strain energy per unit reference volume [Pa]."""

    @property
    @abc.abstractmethod
    def young(self) -> Float[Array, ""]:
        """Small-strain Young's modulus ``E*`` [Pa]."""

    @property
    @abc.abstractmethod
    def shear(self) -> Float[Array, ""]:
        """Small-strain shear modulus ``mu*`` [Pa]."""

    @property
    @abc.abstractmethod
    def bulk(self) -> Float[Array, ""]:
        """Small-strain bulk modulus ``K*`` [Pa]."""


def _moduli_from_mu_nu(mu, nu):
    xp = namespace(mu, nu)  # NumPy scalars for a concrete material: no eager compilations
    mu, nu = as_float(xp, mu), as_float(xp, nu)
    bulk = 2 * mu * (1 + nu) / (3 * (1 - 2 * nu))  # Eq. (89)
    young = 2 * mu * (1 + nu)
    return bulk, young


class AbstractShearPoissonMaterial(AbstractMaterial):
    """An isotropic material given by its shear modulus ``mu*`` and Poisson's ratio ``nu*``
    (the paper's parameters, Eq. 89); `from_moduli` builds one from ``(E, G)``.

    Attributes:
        mu: ``mu*`` [Pa] (> 0).
        nu: Poisson's ratio ``nu*`` in (-1, 0.5).
    """

    mu: Float[Array, ""]
    nu: Float[Array, ""]

    def __init__(self, mu=PAPER_MU, nu=PAPER_NU):
        check_positive("mu", mu)
        check_open_interval("nu", nu, -1.0, 0.5)
        self.mu = jnp.asarray(mu, jnp.float64)
        self.nu = jnp.asarray(nu, jnp.float64)

    @classmethod
    def from_moduli(cls, young, shear, *, bulk_ratio=INCOMPRESSIBLE_BULK_RATIO):
        """The material with small-strain moduli ``E* = young`` and ``mu* = shear`` [Pa].

        ``nu* = E/(2 G) - 1`` must lie in (-1, 0.5], i.e. ``0 < E/G <= 3``.  The
        incompressible limit ``G = E/3`` (to 1e-12 relative) has no finite bulk modulus; it
        is replaced by the penalty ``K* = bulk_ratio G`` (default 1000), i.e.
        ``nu* = (3 K - 2 G) / (2 (3 K + G))``.  That makes the small-strain Young's
        modulus ``9 K G / (3 K + G) = E (1 - 1/(3 bulk_ratio + 1))``: 3.3e-4 low for the
        default, and volume changes of order ``stress / K``.
        """
        E = np.asarray(young, float)
        G = np.asarray(shear, float)
        if not (np.all(np.isfinite(E)) and np.all(E > 0)):
            raise ValueError(f"young must be > 0, got {young!r}")
        if not (np.all(np.isfinite(G)) and np.all(G > 0)):
            raise ValueError(f"shear must be > 0, got {shear!r}")
        ratio = E / G
        if np.any(ratio > 3.0 * (1 + 1e-12)):
            raise ValueError(f"young/shear must be in (0, 3] (Poisson's ratio in (-1, 0.5]), got {float(np.max(ratio))!r}")
        if not bulk_ratio > 0:
            raise ValueError(f"bulk_ratio must be > 0, got {bulk_ratio!r}")
        nu_penalty = (3 * bulk_ratio - 2) / (2 * (3 * bulk_ratio + 1))
        nu = np.where(ratio >= 3.0 * (1 - 1e-12), nu_penalty, ratio / 2 - 1)
        return cls(mu=G, nu=nu)

    @property
    def bulk(self):
        """``K* = 2 mu (1 + nu) / (3 (1 - 2 nu))`` of Eq. (89) [Pa]."""
        return _moduli_from_mu_nu(self.mu, self.nu)[0]

    @property
    def young(self):
        """``E* = 2 mu (1 + nu)`` of Eq. (89) [Pa]."""
        return _moduli_from_mu_nu(self.mu, self.nu)[1]

    @property
    def shear(self):
        return self.mu

    @property
    def lame(self):
        """Lame's first parameter ``lambda = 2 mu nu / (1 - 2 nu)`` [Pa]."""
        return 2 * self.mu * self.nu / (1 - 2 * self.nu)


class MooneyRivlin(AbstractShearPoissonMaterial):
    """Generalized compressible Mooney-Rivlin material of Eq. (58).

    ``2 W = 2 K* [J - 1 - ln J] + mu* (J^{-2/3} tr C - 3)`` with ``J = sqrt(det C)``
    (Eq. 59: the unimodular ``C' = J^{-2/3} C``).
    """

    def __call__(self, C):
        J = jnp.sqrt(det3(C))
        return self.bulk * (J - 1 - jnp.log(J)) + 0.5 * self.mu * (
            J ** (-2.0 / 3.0) * jnp.trace(C) - 3
        )


class NeoHookean(AbstractShearPoissonMaterial):
    """Compressible neo-Hookean: ``W = mu/2 (tr C - 3) - mu ln J + lam/2 (ln J)^2``."""

    def __call__(self, C):
        lnJ = 0.5 * jnp.log(det3(C))
        return 0.5 * self.mu * (jnp.trace(C) - 3) - self.mu * lnJ + 0.5 * self.lame * lnJ**2


class StVenantKirchhoff(AbstractShearPoissonMaterial):
    """St Venant-Kirchhoff: ``W = lam/2 (tr E)^2 + mu tr(E^2)``, ``E = (C - I)/2``."""

    def __call__(self, C):
        E = 0.5 * (C - jnp.eye(3))
        return 0.5 * self.lame * jnp.trace(E) ** 2 + self.mu * jnp.sum(E * E)


class ElementMaterials(AbstractMaterial):
    """A material per element: one material class whose parameters carry a leading element
    axis (N,), as `join_rods` builds for rods of different materials.

    The element code maps over the elements with this module's leaves (`material_axis`),
    so inside the map each element calls the material of its own parameters; outside it,
    `young`, `shear` and `bulk` are arrays (N,).  Build it with `ElementMaterials.of`.

    Attributes:
        materials: the stacked material (an `AbstractMaterial` whose leaves are (N,)).
    """

    materials: AbstractMaterial

    @classmethod
    def of(cls, materials, counts) -> "ElementMaterials":
        """``materials[k]`` for ``counts[k]`` consecutive elements (one class, the same
        parameters by name).

        Raises:
            ValueError: the materials are of different classes.
        """
        materials = list(materials)
        first = materials[0]
        tree = jax.tree_util.tree_structure(first)
        for k, m in enumerate(materials[1:], 1):
            if type(m) is not type(first) or jax.tree_util.tree_structure(m) != tree:
                raise ValueError(f"materials of one system must be of one class: materials[{k}] is "
                                 f"{type(m).__name__}, materials[0] {type(first).__name__}")
        if len(counts) != len(materials):
            raise ValueError(f"give one count per material: {len(materials)} materials, {len(counts)} counts")
        leaves = [jax.tree_util.tree_leaves(m) for m in materials]
        stacked = [to_jax(np.concatenate([np.full(int(c), float(np.asarray(ls[i]))) for ls, c in zip(leaves, counts)]))
                   for i in range(len(leaves[0]))]
        return cls(materials=jax.tree_util.tree_unflatten(tree, stacked))

    def __call__(self, C):
        return self.materials(C)  # inside the map over elements: the element's own material

    @property
    def young(self):
        return self.materials.young

    @property
    def shear(self):
        return self.materials.shear

    @property
    def bulk(self):
        return self.materials.bulk


def material_axis(material: AbstractMaterial):
    """The axis of `material`'s leaves to map over elements: 0 for `ElementMaterials`,
    None (one material for all) otherwise."""
    return 0 if isinstance(material, ElementMaterials) else None
