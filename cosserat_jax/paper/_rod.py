"""The paper's rod and its cantilever, shared by every problem of the paper (Sections 8, 10).

Defaults follow Eqs. (89), (161), (162): ``L0 = 1 m``, ``H = W = 0.1 m``, ``mu* = 10 GPa``,
``nu* = 0.25``, ``k = 0.001`` (`PAPER_K`); the density (not given by the paper) is 7800
kg/m^3.  Loads of Section 10 are normalized as ``P / (mu* A)``: `load_unit` is the force of
``P / (mu* A) = 1``.
"""

import numpy as np

from .._boundary import Boundary
from .._elastica import BeyondRange, elastica, elastica_exact
from .._misc.arrays import namespace
from .._misc.validate import check_int_at_least, check_positive
from .._model.geometry import straight_rod
from .._model.material import MooneyRivlin
from .._model.paper_values import (
    DEFAULT_DENSITY,
    HOURGLASS_CONTROL_K,
    PAPER_K,
    PAPER_LENGTH,
    PAPER_MU,
    PAPER_NU,
    PAPER_SLENDERNESS,
)
from .._model.rod import Rod, make_rod
from .._padding import pad_problem
from .._postprocess import clamp_curvature

__all__ = ["DEFAULT_DENSITY", "HOURGLASS_CONTROL_K", "PAPER_K", "PAPER_LENGTH", "PAPER_MU", "PAPER_NU",
           "PAPER_SLENDERNESS", "cantilever_boundary", "load_unit", "paper_rod"]


def paper_rod(n_elements=32, slenderness=PAPER_SLENDERNESS, *, k=PAPER_K, length=PAPER_LENGTH, mu=PAPER_MU,
              nu=PAPER_NU, density=DEFAULT_DENSITY, inertia="paper") -> Rod:
    """Straight square-section rod of the paper: ``H = W = L0 / slenderness`` [m]
    (`straight_rod`, `MooneyRivlin`, `make_rod`)."""
    check_int_at_least("elements", n_elements, 1)
    check_positive("slenderness", slenderness)
    H = length / slenderness
    ref = straight_rod(n_elements, length, H, H)
    return make_rod(ref, MooneyRivlin(mu, nu), k=k, inertia=inertia, density=density)


def load_unit(rod: Rod, load=1.0) -> float:
    """The end force ``P = load mu* A`` [N] of ``P / (mu* A) = load``; by default the load
    unit of Section 10, ``mu* A``."""
    return float(load) * float(rod.material.mu) * float(rod.reference.area)


def cantilever_boundary(reference, P, alpha_deg, *, planar: bool = False) -> Boundary:
    """The partial clamp of (156) in 3-D and the end force ``P (sin a e1 - cos a e3)`` [N].

    Node 1: ``d0* = 0``; ``d1* . e2 = d1* . e3 = 0`` (``lambda_1`` free); ``d2* . e1 =
    d2* . e3 = 0`` (``lambda_2`` free).  Node N+1: the force, zero director couples.
    With ``planar=True`` every node is held in the planar kinematics (154) of the paper
    (``d0* . e2 = d1* . e2 = 0``, ``d2* || e2``): the 5(N+1) unknowns of Section 10.
    """
    a = np.deg2rad(alpha_deg)
    xp = namespace(P, alpha_deg)
    force = xp.stack([P * xp.sin(a), 0.0 * P, -P * xp.cos(a)])
    b = (
        Boundary.free(reference)
        .fix(0, "d0")
        .fix(0, "d1", [1, 2])
        .fix(0, "d2", [0, 2])
        .load(-1, "d0", force)
    )
    if planar:
        for node in range(1, reference.nodes.shape[0]):
            b = b.fix(node, "d0", [1]).fix(node, "d1", [1]).fix(node, "d2", [0, 2])
    return b


def on_bucket(rod: Rod, X):
    """A concrete state and its rod padded to the rod's size bucket (`pad_problem`): the
    jitted post-processing then compiles once per bucket, not per N.  The inert elements
    and held copies of the last node leave every quantity of the real nodes and elements
    unchanged (section couples, kinematics)."""
    padded, Xp, _ = pad_problem(rod, np.asarray(X))
    return padded, Xp


def clamp_curvature_of(rod: Rod, X) -> float:
    """`clamp_curvature` of a concrete state (on its bucket's rod, `on_bucket`) [1/m]."""
    return float(clamp_curvature(*on_bucket(rod, X)))


def elastica_start(P, EI, length, angle_deg, n_points, kappa0_guess=None):
    """The elastica for a Newton start: in closed form (`elastica_exact`, no compilation),
    by shooting (`elastica`) at loads beyond the closed form's range."""
    try:
        return elastica_exact(P, EI, length, angle_deg, n_points=n_points, kappa0_guess=kappa0_guess)
    except BeyondRange:
        return elastica(P, EI, length, angle_deg, n_points=n_points, kappa0_guess=kappa0_guess)
