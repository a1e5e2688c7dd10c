"""Director inertia coefficients ``y^{ij}`` (B.1): the integrated values and the presets of
Section 8 that improve the element's vibrations (124), (134), (150)."""

import numpy as np

from .._misc.arrays import as_float, namespace, set_at
from .geometry import ReferenceRod
from .paper_values import BEAM_FREE_FREE_K

INERTIA_PRESETS = ("paper", "integrated", "diagonal")
"""The names of the director-inertia presets of `director_inertia` and `make_rod`."""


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
