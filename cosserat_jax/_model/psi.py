"""The inhomogeneous strain energy ``Psi`` of (50) and its constitutive constants.

``m Psi`` depends on the inhomogeneous strains ``beta_alpha`` (18) -- equivalently the
normalized ``kappa^i_alpha`` (61) -- and must vanish with its first derivatives at
``beta = 0`` (52), so that the element stays exact for homogeneous deformations.  Every form
is an `AbstractPsi`, an `eqx.Module` whose leaves carry a leading element axis so that the
energy code can `vmap` over them:

* `PaperPsi` -- the special quadratic form (65) with eight constants ``k1..k8`` per element;
* `QuadraticPsi` -- the general quadratic form (55) ``2 m Psi = K^{ab} . (beta_a x beta_b)``
  with the tensors ``K^{alpha beta}`` (56);
* any other `AbstractPsi` subclass: the extension point for a nonlinear ``Psi``.

`paper_constants` builds (100), (116), (121), (66); `galerkin_constants` builds (D.10).
"""

import abc

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._misc.arrays import as_float, namespace, to_jax
from .._misc.validate import check_nonnegative, concrete
from .geometry import ReferenceRod
from .material import AbstractMaterial
from .paper_values import PAPER_K


class AbstractPsi(eqx.Module):
    """The inhomogeneous energy ``m Psi`` of one element, as a function of its strains.

    Subclasses hold their constants with a leading element axis (the energy code maps over
    it) and implement `energy` for one element's slice.  ``m Psi`` must vanish with its
    first derivatives at ``beta = 0`` (Eq. 52).
    """

    @abc.abstractmethod
    def energy(self, beta: Float[Array, "2 3"], kappa: Float[Array, "2 3"],
               dhalf_volume: Float[Array, ""]) -> Float[Array, ""]:
        """``m Psi`` [J] of one element from ``beta_alpha`` (18) [1/m], ``kappa^i_alpha``
        (61) and ``D^{1/2} V`` [m^3] (unbatched constants)."""


class PaperPsi(AbstractPsi):
    """Quadratic inhomogeneous energy (65) in the strains ``kappa^i_alpha`` (61).

    ``2 m Psi = D^{1/2} V [k1 (k^3_1)^2 + k2 (k^3_2)^2 + k3 w1^2 + k4 (k^1_1)^2
    + k5 (k^2_2)^2 + k6 w2^2 + k7 k^1_1 k^2_2 + k8 w1 w2]`` with
    ``w1 = (k^2_1 - k^1_2)/2``, ``w2 = (k^2_1 + k^1_2)/2`` (65b, c).

    Attributes:
        k: (N, 8) constants ``k1..k8`` per element [Pa].
    """

    k: Float[Array, "elements 8"]

    def energy(self, beta, kappa, dhalf_volume):
        """``m Psi`` [J] of one element (unbatched ``k`` of shape (8,))."""
        del beta
        k = self.k
        w1 = 0.5 * (kappa[0, 1] - kappa[1, 0])
        w2 = 0.5 * (kappa[0, 1] + kappa[1, 0])
        q = (
            k[0] * kappa[0, 2] ** 2
            + k[1] * kappa[1, 2] ** 2
            + k[2] * w1**2
            + k[3] * kappa[0, 0] ** 2
            + k[4] * kappa[1, 1] ** 2
            + k[5] * w2**2
            + k[6] * kappa[0, 0] * kappa[1, 1]
            + k[7] * w1 * w2
        )
        return 0.5 * dhalf_volume * q

    def as_quadratic(self, reference: ReferenceRod) -> "QuadraticPsi":
        """The same energy as `QuadraticPsi` tensors ``K^{alpha beta}`` (Eq. 67).

        (67) is printed for ``k7 = k8 = 0``; the ``k7``/``k8`` terms are added the same way.
        """
        el = reference.elements
        c = (el.dhalf * el.volume * el.length**2)[:, None, None]
        D1, D2, D3 = (el.reciprocal[:, i] for i in range(3))
        outer = lambda a, b: jnp.einsum("ni,nj->nij", a, b)
        k = [self.k[:, i][:, None, None] for i in range(8)]
        K11 = c * (k[3] * outer(D1, D1) + 0.25 * (k[2] + k[5]) * outer(D2, D2)
                   + k[0] * outer(D3, D3) + 0.25 * k[7] * outer(D2, D2))
        K22 = c * (0.25 * (k[2] + k[5]) * outer(D1, D1) + k[4] * outer(D2, D2)
                   + k[1] * outer(D3, D3) - 0.25 * k[7] * outer(D1, D1))
        K12 = c * (0.25 * (k[5] - k[2]) * outer(D2, D1) + 0.5 * k[6] * outer(D1, D2))
        K21 = jnp.swapaxes(K12, -1, -2)
        K = jnp.stack([jnp.stack([K11, K12], 1), jnp.stack([K21, K22], 1)], 1)
        return QuadraticPsi(K)


class QuadraticPsi(AbstractPsi):
    """General quadratic inhomogeneous energy (55): ``2 m Psi = K^{ab} . (beta_a x beta_b)``.

    Attributes:
        K: (N, 2, 2, 3, 3) tensors ``K^{alpha beta}`` [J] with ``(K^{ba})^T = K^{ab}`` (56).
    """

    K: Float[Array, "elements 2 2 3 3"]

    def __check_init__(self):
        K = concrete(self.K)
        if K is not None:
            sym = np.swapaxes(np.swapaxes(K, 1, 2), 3, 4)
            if not np.allclose(K, sym, rtol=1e-12, atol=1e-12 * np.max(np.abs(K))):
                raise ValueError("K must satisfy (K^{ba})^T = K^{ab} (Eq. 56)")

    def energy(self, beta, kappa, dhalf_volume):
        """``m Psi`` [J] of one element (unbatched ``K`` of shape (2, 2, 3, 3))."""
        del kappa, dhalf_volume
        return 0.5 * jnp.einsum("ai,abij,bj->", beta, self.K, beta)


def paper_constants(
    reference: ReferenceRod, material: AbstractMaterial, k=PAPER_K
) -> PaperPsi:
    """The Cosserat constants of Section 8.

    For the paper's ``H x W`` rectangle: ``k1 = E H^2/(12 L^2)``, ``k2 = E W^2/(12 L^2)``
    (100); ``k3 = mu H W g(H/W)/(3 L^2)`` (116); ``k4 = k mu H^2/L^2``, ``k5 = k mu W^2/L^2``,
    ``k6 = k mu H W/L^2`` (121); ``k7 = k8 = 0`` (66).  ``L`` is each element's reference
    length.  For any `Section` the same derivations give, with the radii of gyration
    ``I_alpha / A`` in place of ``H^2/12``, ``W^2/12`` and the Saint-Venant ``J``:

        k1 = E I1/(A L^2),  k2 = E I2/(A L^2),  k3 = mu J/(A L^2),
        k4 = 12 k mu I1/(A L^2),  k5 = 12 k mu I2/(A L^2),  k6 = 12 k mu sqrt(I1 I2)/(A L^2)

    (identical for the rectangle, where ``J = H^2 W^2 g/3`` (114)).

    Arguments:
        reference: the reference rod (gives the section and the element lengths).
        material: gives ``E*`` and ``mu*``.
        k: hour-glass constant of (121), >= 0 (paper: 0.001).
    """
    check_nonnegative("k", k)
    xp = namespace(reference, material, k)
    sec = reference.section
    A, I1, I2, J = (as_float(xp, v) for v in (sec.area, sec.I1, sec.I2, sec.J))
    r1, r2 = I1 / A, I2 / A  # squared radii of gyration
    L2 = as_float(xp, reference.elements.length) ** 2
    E, mu = as_float(xp, material.young), as_float(xp, material.shear)
    k = as_float(xp, k)
    zero = xp.zeros_like(L2)
    ks = xp.stack(
        [
            E * r1 / L2,
            E * r2 / L2,
            mu * J / A / L2,
            12 * k * mu * r1 / L2,
            12 * k * mu * r2 / L2,
            12 * k * mu * xp.sqrt(r1 * r2) / L2,
            zero,
            zero,
        ],
        axis=-1,
    )
    return PaperPsi(to_jax(ks))


def galerkin_constants(reference: ReferenceRod, material: AbstractMaterial) -> PaperPsi:
    """Constants of the linear Galerkin element, Eq. (D.10), from the material's
    small-strain ``K*`` and ``mu*``; ``H^2``, ``W^2`` there are ``12 I1/A``, ``12 I2/A`` for a
    general section."""
    xp = namespace(reference, material)
    sec = reference.section
    A, I1, I2 = (as_float(xp, v) for v in (sec.area, sec.I1, sec.I2))
    L2 = as_float(xp, reference.elements.length) ** 2
    K, mu = as_float(xp, material.bulk), as_float(xp, material.shear)
    c = K + 4.0 * mu / 3.0
    h2, w2 = 12 * I1 / A / L2, 12 * I2 / A / L2
    ks = xp.stack(
        [
            (mu + c * h2) / 12,
            (mu + c * w2) / 12,
            mu * (h2 + w2) / 12,
            (c + mu * h2) / 12,
            (c + mu * w2) / 12,
            mu * (4 + h2 + w2) / 12,
            xp.broadcast_to((K - 2 * mu / 3) / 6, L2.shape),
            mu * (h2 - w2) / 6,
        ],
        axis=-1,
    )
    return PaperPsi(to_jax(ks))
