"""Figs. 3 and 7: uniaxial stress -- the closed form (87)-(88) of one homogeneously deformed
element, and the N-element cantilever under an axial end force."""

import numpy as np

from .._misc.search import bisect
from .._model.material import AbstractMaterial
from .._model.paper_values import PAPER_K, PAPER_SLENDERNESS
from .._solver.load_stepping import LoadStepping
from .._static import solve_equilibrium
from ._rod import cantilever_boundary, paper_rod


def uniaxial_stress(eps3, material: AbstractMaterial) -> dict:
    """Uniaxial stress along ``e3`` of the Mooney-Rivlin element (87)-(88) at the axial
    engineering strains `eps3` (array), in closed form.

    The lateral stretch ``lambda_1 = lambda_2`` solves the second part of (87) (bisection on
    ``[0.3, 3]``); then ``P/A`` is its third part and ``T33* = P / (lambda_1^2 A)`` (88).

    Returns:
        ``{"eps1": lambda_1 - 1, "P_over_A": P / A [Pa], "T33": T33* [Pa]}`` (arrays).
    """
    K, mu = float(material.bulk), float(material.shear)
    eps3 = np.asarray(eps3, float)
    l1 = []
    for e3 in eps3.reshape(-1):
        l3 = 1 + e3
        f = lambda a: K * (a * a * l3 - 1) + (a * a * l3) ** (-2 / 3) * mu * (a * a - l3 * l3) / 3
        l1.append(bisect(f, 0.3, 3.0, xtol=1e-15))
    l1 = np.array(l1).reshape(eps3.shape)
    J = l1**2 * (1 + eps3)
    PA = (K * (J - 1) + 2 / 3 * J ** (-2 / 3) * mu * ((1 + eps3) ** 2 - l1**2)) / (1 + eps3)
    return {"eps1": l1 - 1, "P_over_A": PA, "T33": PA / l1**2}


def uniaxial(n_elements=10, load=0.3, *, tension=True, k=PAPER_K, slenderness=PAPER_SLENDERNESS):
    """Fig. 7: the cantilever under an axial end force ``P = load * E* A``.

    ``alpha = 180 deg`` in tension, ``0`` in compression.  Returns ``(rod, boundary,
    solution)``.
    """
    rod = paper_rod(n_elements, slenderness, k=k)
    P = float(load) * float(rod.material.young) * float(rod.reference.area)
    boundary = cantilever_boundary(rod.reference, P, 180.0 if tension else 0.0)
    sol = solve_equilibrium(rod, boundary, load=1.0, stepping=LoadStepping(steps=10), throw=False)
    return rod, boundary, sol
