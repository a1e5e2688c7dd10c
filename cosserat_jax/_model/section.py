"""Cross-sections: rectangle (the paper's), circle, ellipse, and a general section given by
its area, principal second moments and torsion constant.

What the Cosserat point needs of a section (Section 8 and Appendix B, with the position
field (A.1)): its area ``A``, the centroidal second moments ``I1 = int (theta^1)^2 dA`` and
``I2 = int (theta^2)^2 dA`` (``theta^alpha`` the coordinates along ``D_alpha``, principal
axes: ``int theta^1 theta^2 dA = 0``), and the Saint-Venant torsion constant ``J``.

* Reference integrals (C.9), (C.12), (B.1): under (A.1) their integrands are polynomials
  of total degree <= 3 in ``(theta^1, theta^2)``, so a section enters only through ``A``,
  its first moments (zero: centroid), ``I1, I2, 0`` and its third moments.  The four-point
  rule ``(+-r1, +-r2)``, weights ``A/4``, with the radii of gyration ``r_alpha =
  sqrt(I_alpha / A)`` reproduces all of these exactly for a section symmetric about both
  axes (rectangle, circle, ellipse) and, for a general section, under the stated assumption
  that its third moments vanish.  For the rectangle it is the 2 x 2 Gauss rule.
* Constants (`paper_constants`): bending from the linear moment-curvature law of (100) with
  ``H^2/12 -> I1/A`` (``k1 = E I1/(A L^2)``); torsion from (116) with the Saint-Venant
  ``J``, ``k3 = mu J/(A L^2)``; the hour-glass constants (121) with the same substitution.
* Inertia (`director_inertia`): ``y^11 = (12/pi^2) I1/A`` generalizes (124) (``H^2/pi^2``);
  ``y^33`` and ``y^44 = y^55`` of (124), (134) do not depend on the section.

``height`` and ``width`` are the section's extents along ``D1*`` and ``D2*`` [m]: they are
used to draw it and as the contact thickness, not in the mechanics.
"""

import equinox as eqx
import numpy as np
from jaxtyping import Array, Float

from .._misc.arrays import as_float, namespace, to_jax
from .._misc.validate import check_positive, concrete

SECTION_SHAPES = ("rectangle", "circle", "ellipse", "general")
"""The shapes `Section` builds (`Section.rectangle`, `.circle`, `.ellipse`, `.general`)."""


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


def _rectangle_torsion(height, width):
    return height**2 * width**2 * torsion_function(height / width) / 3  # (114), corrected


class Section(eqx.Module):
    """A rod's reference cross-section (SI units).

    Build with `Section.rectangle`, `Section.circle`, `Section.ellipse` or `Section.general`.

    Attributes:
        area: ``A`` [m^2].
        I1, I2: ``int (theta^1)^2 dA``, ``int (theta^2)^2 dA`` [m^4]: bending that curves the
            rod towards ``D1*`` uses ``E I1``, towards ``D2*`` ``E I2``.
        J: Saint-Venant torsion constant [m^4] (``G J`` the torsional stiffness).
        height, width: extents along ``D1*`` and ``D2*`` [m] (drawing, contact).
        shape: one of `SECTION_SHAPES`.
    """

    area: Float[Array, ""]
    I1: Float[Array, ""]
    I2: Float[Array, ""]
    J: Float[Array, ""]
    height: Float[Array, ""]
    width: Float[Array, ""]
    shape: str = eqx.field(static=True, default="general")

    def __check_init__(self):
        if self.shape not in SECTION_SHAPES:
            raise ValueError(f"section shape must be one of {SECTION_SHAPES}, got {self.shape!r}")
        for name in ("area", "I1", "I2", "J", "height", "width"):
            check_positive(f"section {name}", getattr(self, name))
        A, I1, I2, J = (concrete(getattr(self, n)) for n in ("area", "I1", "I2", "J"))
        if None not in (A, I1, I2, J) and J > (I1 + I2) * (1 + 1e-12):
            # Saint-Venant: J <= I1 + I2 (the polar moment), with equality for a circle
            raise ValueError(f"section J must be <= I1 + I2 = {float(I1 + I2)!r} (the polar moment), "
                             f"got {float(J)!r}")

    @classmethod
    def rectangle(cls, height, width) -> "Section":
        """``H x W`` rectangle (the paper's, Eq. 77): ``I1 = H^3 W/12``, ``I2 = H W^3/12``,
        ``J`` from the Saint-Venant series (114)."""
        check_positive("height", height)
        check_positive("width", width)
        xp = namespace(height, width)
        H, W = as_float(xp, height), as_float(xp, width)
        return cls(*to_jax((H * W, H**3 * W / 12, H * W**3 / 12, _rectangle_torsion(H, W), H, W)), "rectangle")

    @classmethod
    def circle(cls, radius) -> "Section":
        """Solid circle of radius ``r``: ``A = pi r^2``, ``I1 = I2 = pi r^4/4``, ``J = pi r^4/2``."""
        check_positive("radius", radius)
        xp = namespace(radius)
        r = as_float(xp, radius)
        I = np.pi * r**4 / 4
        return cls(*to_jax((np.pi * r**2, I, I, 2 * I, 2 * r, 2 * r)), "circle")

    @classmethod
    def ellipse(cls, a1, a2) -> "Section":
        """Solid ellipse with semi-axes ``a1`` (along ``D1*``) and ``a2``: ``A = pi a1 a2``,
        ``I1 = pi a1^3 a2/4``, ``I2 = pi a1 a2^3/4``, ``J = pi a1^3 a2^3/(a1^2 + a2^2)``."""
        check_positive("a1", a1)
        check_positive("a2", a2)
        xp = namespace(a1, a2)
        a, b = as_float(xp, a1), as_float(xp, a2)
        return cls(*to_jax((np.pi * a * b, np.pi * a**3 * b / 4, np.pi * a * b**3 / 4,
                            np.pi * a**3 * b**3 / (a**2 + b**2), 2 * a, 2 * b)), "ellipse")

    @classmethod
    def general(cls, area, I1, I2, J, height=None, width=None) -> "Section":
        """A section given by ``(A, I1, I2, J)`` about its centroidal principal axes (its third
        moments are taken as zero, as for any section symmetric about both axes).

        ``height``, ``width`` default to the rectangle with the same radii of gyration,
        ``sqrt(12 I_alpha / A)``.
        """
        xp = namespace(area, I1, I2, J, height, width)
        vals = [as_float(xp, v) for v in (area, I1, I2, J)]
        for name, v in zip(("area", "I1", "I2", "J"), vals):
            check_positive(f"section {name}", v)
        A, i1, i2, j = vals
        h = xp.sqrt(12 * i1 / A) if height is None else as_float(xp, height)
        w = xp.sqrt(12 * i2 / A) if width is None else as_float(xp, width)
        return cls(*to_jax((A, i1, i2, j, h, w)), "general")

    @property
    def gyration(self) -> tuple:
        """Radii of gyration ``(sqrt(I1/A), sqrt(I2/A))`` [m] (NumPy scalars for a concrete
        section)."""
        xp = namespace(self)
        A = as_float(xp, self.area)
        return xp.sqrt(as_float(xp, self.I1) / A), xp.sqrt(as_float(xp, self.I2) / A)

    def quadrature(self):
        """Points ``(theta^1, theta^2)`` (4, 2) [m] and weights (4,) [m^2] of the rule that
        integrates every polynomial of degree <= 3 the element integrals need (module doc).
        Points ``p`` and ``p + 2`` are opposite (the element integrals add them first)."""
        xp = namespace(self)
        r1, r2 = self.gyration
        s = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], float)
        pts = s * xp.stack([r1, r2])
        return pts, xp.full(4, as_float(xp, self.area) / 4)
