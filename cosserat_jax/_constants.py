"""Constitutive constants of the inhomogeneous strain energy ``Psi`` and director inertias.

Two forms of ``m Psi`` are provided, both `eqx.Module`s whose leaves carry a leading
element axis so that the energy code can `vmap` over them:

* `PaperPsi` -- the special quadratic form (65) in the normalized strains
  ``kappa^i_alpha`` (61) with eight constants ``k1..k8`` per element;
* `QuadraticPsi` -- the general quadratic form (55) ``2 m Psi = K^{ab} . (beta_a x beta_b)``
  with the tensors ``K^{alpha beta}`` (56) as the extension point.

`paper_constants` builds (100), (116), (121), (66); `galerkin_constants` builds (D.10).
`director_inertia` builds the presets ``"integrated"`` (B.1/123), ``"paper"`` (124, 134)
and ``"diagonal"`` (150).
"""

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ._arrays import as_float, namespace, set_at, to_jax
from ._geometry import ReferenceRod
from ._material import AbstractMaterial
from ._validate import check_nonnegative, concrete

# The hour-glass control option (docs/hourglass.md): k of (121) raised from the paper's 1e-3
# to 0.1.  benchmarks/hourglass_study.py measured: no loss of stability on branch I of the
# Section 10 cantilever up to P/(mu* A) = 0.05 for N = 4..64 (the paper's k loses it at
# 0.0013..0.018 for N = 4..32), while the responses of Figs. 3-5, the Timoshenko small-load
# limit and the thin-rod (elastica) limit change by less than 2e-7 relative.
HOURGLASS_CONTROL_K = 0.1

# Smallest positive root of cos K cosh K = 1 (133), to double precision.
BEAM_FREE_FREE_K = 4.730040744862704


def torsion_function(eta, terms: int = 2000):
    """Saint-Venant torsion function ``g(eta)`` of a rectangle, ``eta = H / W``.

    ``I_p = (1/3) H^2 W^2 g(eta)`` (114).  As printed, (114) lacks a leading factor
    ``eta`` that is invisible for the square (``eta = 1``): from the Saint-Venant series
    ``I_p = (1/3) W H^3 [1 - (192/pi^5)(H/W) sum tanh((2n-1) pi W / 2H) / (2n-1)^5]`` for
    ``H <= W`` one gets

        g(eta) = eta [1 - (192 eta / pi^5) sum_n tanh((2n-1) pi / (2 eta)) / (2n-1)^5],

    and only this form satisfies the symmetry (115) ``g(eta) = g(1/eta)`` (checked to
    round-off in the tests).  We evaluate it with ``eta <= 1`` (faster convergence) and
    use (115) otherwise.  The truncation error after ``terms`` terms is below
    ``(192/pi^5) / (8 terms^4) ~ 5e-15`` for the default.

    Arguments:
        eta: aspect ratio ``H / W`` (> 0), scalar or array.
        terms: number of series terms.
    """
    xp = namespace(eta)
    eta = as_float(xp, eta)
    e = xp.minimum(eta, 1.0 / eta)
    k = 2.0 * np.arange(1, terms + 1, dtype=np.float64) - 1.0
    s = xp.sum(xp.tanh(k * np.pi / (2 * e[..., None])) / k**5, axis=-1)
    return e * (1 - 192.0 * e / np.pi**5 * s)


class PaperPsi(eqx.Module):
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


class QuadraticPsi(eqx.Module):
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
    reference: ReferenceRod, material: AbstractMaterial, k=0.001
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


def galerkin_constants(reference: ReferenceRod, material) -> PaperPsi:
    """Constants of the linear Galerkin element, Eq. (D.10) (requires ``material.bulk``);
    ``H^2``, ``W^2`` there are ``12 I1/A``, ``12 I2/A`` for a general section."""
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


INERTIA_PRESETS = ("paper", "integrated", "diagonal")


def director_inertia(reference: ReferenceRod, preset: str = "paper"):
    """Director inertia coefficients ``y^{ij}`` (N, 6, 6), ``y^{00} = 1``.

    * ``"integrated"``: Eq. (B.1) by quadrature over the reference element ((123) for a
      straight beam).
    * ``"paper"`` (default): the integrated values with ``y^11 = H^2/pi^2``,
      ``y^22 = W^2/pi^2``, ``y^33 = L^2/pi^2`` (124) and ``y^44 = y^55 = (L/K)^4`` (134),
      ``K = 4.7300407...`` (133).  For a general section ``y^11 = (12/pi^2) I1/A`` and
      ``y^22 = (12/pi^2) I2/A``: (124) scales the rectangle's integrated ``H^2/12`` by
      ``12/pi^2``, and we keep that ratio (an assumption: (124) is derived for the
      rectangle); ``y^33``, ``y^44``, ``y^55`` do not depend on the section.
    * ``"diagonal"``: ``"paper"`` with ``y^33 = L^2/4``, ``y^44 = L^2 y^11/4``,
      ``y^55 = L^2 y^22/4`` (150), which makes the mass operator diagonal.
    """
    if preset not in INERTIA_PRESETS:
        raise ValueError(f"inertia preset must be one of {INERTIA_PRESETS}, got {preset!r}")
    y = reference.elements.inertia
    if preset == "integrated":
        return y
    xp = namespace(reference)
    sec = reference.section
    L = as_float(xp, reference.elements.length)
    A, I1, I2 = (as_float(xp, v) for v in (sec.area, sec.I1, sec.I2))
    y11 = xp.broadcast_to(12 * I1 / A / np.pi**2, L.shape)
    y22 = xp.broadcast_to(12 * I2 / A / np.pi**2, L.shape)
    if preset == "paper":
        y33 = L**2 / np.pi**2
        y44 = y55 = (L / BEAM_FREE_FREE_K) ** 4
    else:
        y33 = L**2 / 4
        y44 = L**2 * y11 / 4
        y55 = L**2 * y22 / 4
    for i, v in ((1, y11), (2, y22), (3, y33), (4, y44), (5, y55)):
        y = set_at(y, (slice(None), i, i), v)
    return y
