"""Reference configuration of a rod divided into N Cosserat-point elements.

The unknowns of the model are the nodal directors ``X[I] = (d0*, d1*, d2*)`` of the
N+1 cross-sections; their reference values ``D0*, D1*, D2*`` are stored in
`ReferenceRod.nodes`.  Each element I joins nodes I and I+1; its reference directors
``D_0..D_5`` follow from Eq. (68), and the element constants ``D^{1/2} V`` (C.9),
``V^alpha`` (C.12) and the integrated director inertias ``y^{ij}`` (B.1) are computed by
quadrature over the element region (section) x ``|theta3bar| <= L/2`` with the position
field of Eq. (A.1).  Under (A.1) every integrand is a polynomial of degree <= 7 in
``theta3bar`` (4-point Gauss-Legendre is exact) and of total degree <= 3 in the section
coordinates, which the section's four-point moment rule integrates exactly
(`Section.quadrature`; for the paper's rectangle it is the 2 x 2 Gauss rule).

Everything that can be traced is plain `jax.numpy`, so a reference rod built inside a
function is differentiable with respect to its section sizes, length and node positions
(concrete inputs take NumPy or fixed-size eager batches instead, which compile nothing
per rod size).
"""

from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._misc.arrays import as_float, namespace, to_jax
from .._misc.validate import check_int_at_least, check_positive, concrete, require_x64
from .paper_values import PAPER_HEIGHT, PAPER_LENGTH
from .contact import contact_radius
from .section import Section

_GAUSS_X, _GAUSS_W = np.polynomial.legendre.leggauss(4)
# exactly antisymmetric points (leggauss's agree only to round-off): odd integrands such as
# V^alpha of a straight element then vanish exactly, not as ~1e-18 that seeds drift along
# the zero-energy modes of k = 0
_GAUSS_X = np.concatenate([-_GAUSS_X[2:][::-1], _GAUSS_X[2:]])
_GAUSS_W = np.concatenate([_GAUSS_W[2:][::-1], _GAUSS_W[2:]])


class ElementReference(eqx.Module):
    """Reference constants of the elements (leading axis: element).

    Attributes:
        length: ``L`` (N,), distance between the reference centroids [m] (B.8).
        directors: ``D_0..D_5`` (N, 6, 3) of Eq. (68).
        reciprocal: (N, 3, 3), row i is the reciprocal vector ``D^{i+1}`` (15).
        dhalf: ``D^{1/2} = D_1 x D_2 . D_3`` (N,) (14).
        volume: ``V`` (N,) with ``D^{1/2} V`` the reference volume [m^3] (C.9).
        v_alpha: ``V^1, V^2`` (N, 2, 3) of Eq. (C.12) [m].
        inertia: integrated ``y^{ij}`` (N, 6, 6) of Eq. (B.1) (ratios to m).
        radius: the tube radius (N,) that stands for the element's section in contact
            (`contact_radius`) [m]: per element, so the rods of a `RodSystem` keep their own.
    """

    length: Float[Array, " elements"]
    directors: Float[Array, "elements 6 3"]
    reciprocal: Float[Array, "elements 3 3"]
    dhalf: Float[Array, " elements"]
    volume: Float[Array, " elements"]
    v_alpha: Float[Array, "elements 2 3"]
    inertia: Float[Array, "elements 6 6"]
    radius: Float[Array, " elements"]

    @property
    def inert(self):
        """Which elements are inert padding (``D^{1/2} V = 0``, `pad_rod`): no reference
        rod has one, `element_energy` gives them zero energy, `min_jacobian` skips them."""
        return self.dhalf * self.volume == 0


def _element_references(nodes, section: Section):
    """Reference constants of every element from the nodal directors (N+1, 3, 3): a tuple
    of arrays with a leading axis N, batched over elements and quadrature points.

    NumPy for concrete inputs (`_arrays`): no compilation, and the quadrature sums keep
    the exact cancellation of odd integrands (V^alpha, y^{0 alpha} of a straight element
    are exactly 0, not ~1e-18 -- which would change which state the singular k = 0
    problems drift to), which XLA's fused, reassociated sums lose.  Traced inputs (a rod
    built inside `jit`/`grad`) take the same code in `jax.numpy`.
    """
    xp = namespace(nodes, section)
    nodes = as_float(xp, nodes)
    n1, n2 = nodes[:-1], nodes[1:]
    length = xp.sqrt(xp.sum((n2[:, 0] - n1[:, 0]) ** 2, axis=-1))
    inv_length = 1.0 / length[:, None]
    d0 = 0.5 * (n1[:, 0] + n2[:, 0])
    d1 = 0.5 * (n1[:, 1] + n2[:, 1])
    d2 = 0.5 * (n1[:, 2] + n2[:, 2])
    d3 = (n2[:, 0] - n1[:, 0]) * inv_length
    d4 = (n2[:, 1] - n1[:, 1]) * inv_length
    d5 = (n2[:, 2] - n1[:, 2]) * inv_length
    directors = xp.stack([d0, d1, d2, d3, d4, d5], axis=1)
    reciprocal = xp.linalg.inv(xp.stack([d1, d2, d3], axis=-1))  # rows D^1, D^2, D^3 (15)
    dhalf = xp.sum(xp.cross(d1, d2) * d3, axis=-1)

    section_pts, section_w = section.quadrature()
    section_pts, section_w = as_float(xp, section_pts), as_float(xp, section_w)
    # axes: element, section point, theta3bar point, vector component
    a = section_pts[None, :, None, 0:1]
    b = section_pts[None, :, None, 1:2]
    c = (0.5 * length[:, None] * _GAUSS_X[None, :])[:, None, :, None]
    weights = section_w[None, :, None] * (0.5 * length[:, None] * _GAUSS_W[None, :])[:, None, :]
    at = lambda v: v[:, None, None, :]
    # covariant base vectors of (A.1) and their reciprocals (A.5)
    g1 = at(d1) + c * at(d4)
    g2 = at(d2) + c * at(d5)
    g3 = at(d3) + a * at(d4) + b * at(d5)
    # G^1 G^{1/2} = G_2 x G_3, G^2 G^{1/2} = G_3 x G_1, G^3 G^{1/2} = G_1 x G_2
    c1, c2, c3 = xp.cross(g2, g3), xp.cross(g3, g1), xp.cross(g1, g2)
    ghalf = xp.sum(c3 * g3, axis=-1)
    va = xp.stack([c1 * c + c3 * a, c2 * c + c3 * b], axis=-2)  # (C.12) integrands times G^{1/2}
    one = xp.ones_like(ghalf)
    a, b, c = (xp.broadcast_to(v[..., 0], ghalf.shape) for v in (a, b, c))
    phi = xp.stack([one, a, b, c, a * c, b * c], axis=-1)  # weights of (B.1)
    yy = ghalf[..., None, None] * (phi[..., :, None] * phi[..., None, :])

    n_half = section_pts.shape[0] // 2

    def integral(f):
        # add the values at opposite points first (section points p and p + n/2, see
        # `Section.quadrature`; theta3bar and -theta3bar), so that odd integrands (V^alpha
        # of a straight element) vanish exactly instead of to round-off
        g = weights.reshape(weights.shape + (1,) * (f.ndim - 3)) * f
        if section_pts.shape[0] % 2 == 0:
            g = g[:, :n_half] + g[:, n_half:]
        return xp.sum(g[:, :, :2] + g[:, :, ::-1][:, :, :2], axis=(1, 2))

    vol = integral(ghalf)  # D^{1/2} V
    v_alpha = integral(va) / vol[:, None, None]
    inertia = integral(yy) / vol[:, None, None]
    return directors, reciprocal, dhalf, vol / dhalf, v_alpha, inertia, length


class ReferenceRod(eqx.Module):
    """Stress-free reference configuration of a rod of N elements.

    Build it as ``ReferenceRod(nodes, height, width)`` (the paper's ``H x W`` rectangle) or
    ``ReferenceRod(nodes, section=Section.circle(r))`` (any `Section`).

    Attributes:
        nodes: reference nodal directors ``(D0*, D1*, D2*)``, shape (N+1, 3, 3);
            ``D0*`` in m, the section vectors dimensionless.
        section: the cross-section (`Section`).
        elements: per-element reference constants (`ElementReference`).
    """

    nodes: Float[Array, "nodes 3 3"]
    section: Section
    elements: ElementReference

    def __init__(self, nodes, height=None, width=None, *, section: Section | None = None):
        require_x64()
        if section is None:
            if height is None or width is None:
                raise ValueError("give the section as height and width (a rectangle) or as section=")
            section = Section.rectangle(height, width)
        elif height is not None or width is not None:
            raise ValueError("give either height and width or section=, not both")
        if not isinstance(section, Section):
            raise TypeError(f"section must be a Section, got {type(section).__name__}")
        nodes = to_jax(as_float(namespace(nodes), nodes))
        if nodes.ndim != 3 or nodes.shape[1:] != (3, 3) or nodes.shape[0] < 2:
            raise ValueError(
                f"nodes must have shape (N+1, 3, 3) with N >= 1, got {tuple(nodes.shape)}"
            )
        self.nodes = nodes
        self.section = section
        directors, reciprocal, dhalf, volume, v_alpha, inertia, length = to_jax(_element_references(nodes, section))
        self.elements = ElementReference(
            length=length,
            directors=directors,
            reciprocal=reciprocal,
            dhalf=dhalf,
            volume=volume,
            v_alpha=v_alpha,
            inertia=inertia,
            radius=to_jax(namespace(length, section).full(length.shape, contact_radius(section))),
        )
        for name, arr, msg in (
            ("element length L", length, "> 0 (coincident reference centroids)"),
            ("D^{1/2}", dhalf, "> 0 (D_1, D_2, D_3 must be right-handed and independent)"),
            ("D^{1/2} V", dhalf * volume, "> 0 (the element region folds over itself)"),
        ):
            v = concrete(arr)
            if v is not None and not np.all(v > 0):
                bad = int(np.argmin(v))
                raise ValueError(
                    f"reference {name} must be {msg}; element {bad} has {v[bad]!r}"
                )

    @property
    def n_elements(self) -> int:
        return self.nodes.shape[0] - 1

    @property
    def height(self) -> Float[Array, ""]:
        """Section extent ``H`` along ``D1*`` [m] (Eq. 77 for the rectangle)."""
        return self.section.height

    @property
    def width(self) -> Float[Array, ""]:
        """Section extent ``W`` along ``D2*`` [m]."""
        return self.section.width

    @property
    def area(self) -> Float[Array, ""]:
        """Reference cross-sectional area ``A`` [m^2] (``H W`` for the rectangle)."""
        return self.section.area

    @property
    def total_length(self) -> Float[Array, ""]:
        """Sum of the element lengths ``L`` [m]."""
        return jnp.sum(self.elements.length)


def _rod(nodes, height, width, section) -> ReferenceRod:
    """`ReferenceRod` with `section` when given, else the ``height x width`` rectangle."""
    if section is not None:
        return ReferenceRod(nodes, section=section)
    return ReferenceRod(nodes, height, width)


def straight_rod(
    n_elements: int,
    length=PAPER_LENGTH,
    height=PAPER_HEIGHT,
    width=PAPER_HEIGHT,
    *,
    node_positions=None,
    section: Section | None = None,
) -> ReferenceRod:
    """Straight rod along ``e3`` with a rectangular ``H x W`` section (Eqs. 76-78).

    Arguments:
        n_elements: number of elements N >= 1.
        length: reference length ``L0`` [m].
        height: ``H`` [m], along ``D1* = e1``.
        width: ``W`` [m], along ``D2* = e2``.
        node_positions: optional increasing coordinates (N+1,) of the nodes along
            ``e3`` from 0 to ``length``; uniform (Eq. 151) by default.
        section: any `Section` (circle, ellipse, general); then `height`, `width` are unused.

    Returns:
        The `ReferenceRod`; ``D^{1/2} = 1``, ``V = L H W`` and ``V^alpha = 0`` (79).
    """
    check_int_at_least("n_elements", n_elements, 1)
    check_positive("length", length)
    if node_positions is None:
        lc = concrete(length)
        z = (jnp.linspace(0.0, 1.0, n_elements + 1) * jnp.asarray(length, jnp.float64) if lc is None
             else np.linspace(0.0, 1.0, n_elements + 1) * lc)  # the same values as jnp's
    else:
        z = jnp.asarray(node_positions, dtype=jnp.float64)
        if z.shape != (n_elements + 1,):
            raise ValueError(
                f"node_positions must have shape ({n_elements + 1},), got {tuple(z.shape)}"
            )
        zc = concrete(z)
        if zc is not None and not np.all(np.diff(zc) > 0):
            raise ValueError("node_positions must be strictly increasing")
        z = z if zc is None else zc
    # NumPy for concrete positions (`_arrays`)
    xp = namespace(z)
    zero, one = xp.zeros_like(z), xp.ones_like(z)
    nodes = xp.stack([xp.stack([zero, zero, z], -1), xp.stack([one, zero, zero], -1),
                      xp.stack([zero, one, zero], -1)], 1)
    return _rod(nodes, height, width, section)


def curved_rod(
    centerline: Callable,
    frame: Callable,
    node_parameters,
    height=0.1,
    width=0.1,
    *,
    section: Section | None = None,
) -> ReferenceRod:
    """General curved rod from user functions of a curve parameter ``s``.

    Arguments:
        centerline: ``s -> (3,)`` position of the section centroid [m].
        frame: ``s -> (d1, d2)``, the section vectors (each (3,)) at ``s``; they must
            make ``d1 x d2 . t > 0`` with ``t`` the direction of increasing ``s``.
        node_parameters: increasing values of ``s`` at the N+1 nodes.
        height, width: section sizes ``H`` (along ``d1``) and ``W`` (along ``d2``) [m].
        section: any `Section` instead of the ``H x W`` rectangle.

    Returns:
        The `ReferenceRod` whose elements interpolate the nodal directors as in (A.1).
    """
    s = jnp.asarray(node_parameters, dtype=jnp.float64)
    sc = concrete(s)
    if s.ndim != 1 or s.shape[0] < 2:
        raise ValueError(f"node_parameters must be a 1-D array of >= 2 values, got {s.shape}")
    if sc is not None and not np.all(np.diff(sc) > 0):
        raise ValueError("node_parameters must be strictly increasing")
    d0 = jax.vmap(lambda t: jnp.asarray(centerline(t), jnp.float64))(s)
    d1, d2 = jax.vmap(lambda t: tuple(jnp.asarray(v, jnp.float64) for v in frame(t)))(s)
    return _rod(jnp.stack([d0, d1, d2], axis=1), height, width, section)


def sampled_rod(points, d1, height=0.1, width=0.1, *, section: Section | None = None) -> ReferenceRod:
    """Rod whose nodes are sampled centreline points with given section directions.

    Arguments:
        points: (N+1, 3) centroids of the node sections [m], in order along the rod.
        d1: (N+1, 3) the section direction ``d1*`` at each node (need not be unit nor normal
            to the rod: its part normal to the centreline tangent is used, normalised);
            ``d2* = t x d1*`` with ``t`` the tangent (central differences of `points`).
        height, width: section sizes ``H`` (along ``d1*``) and ``W`` (along ``d2*``) [m].
        section: any `Section` instead of the ``H x W`` rectangle.

    Raises:
        ValueError: fewer than 2 points, repeated points, or a ``d1`` along the tangent.
    """
    P = np.asarray(points, float)
    D = np.asarray(d1, float)
    if P.ndim != 2 or P.shape[1] != 3 or P.shape[0] < 2:
        raise ValueError(f"points must have shape (N+1, 3) with N >= 1, got {P.shape}")
    if D.shape != P.shape:
        raise ValueError(f"d1 must have the shape of points {P.shape}, got {D.shape}")
    seg = np.linalg.norm(np.diff(P, axis=0), axis=1)
    if np.any(seg <= 1e-12 * max(seg.max(), 1e-300)):
        raise ValueError("points: consecutive points must be distinct")
    t = np.gradient(P, axis=0)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    n = D - np.sum(D * t, axis=1, keepdims=True) * t
    size = np.linalg.norm(n, axis=1)
    if np.any(size <= 1e-9 * np.linalg.norm(D, axis=1)):
        raise ValueError("d1: every section direction must have a part normal to the centreline")
    n /= size[:, None]
    d2 = np.cross(t, n)
    return _rod(np.stack([P, n, d2], axis=1), height, width, section)


def _plane_basis(plane: str):
    planes = {"xy": (0, 1, 2), "yz": (1, 2, 0), "zx": (2, 0, 1), "xz": (0, 2, 1)}
    if plane not in planes:
        raise ValueError(f"plane must be one of {sorted(planes)}, got {plane!r}")
    i, j, k = planes[plane]
    e = np.eye(3)
    u, v = e[i], e[j]
    w = np.cross(u, v)
    return jnp.asarray(u), jnp.asarray(v), jnp.asarray(w)


def arc_rod(
    n_elements: int,
    radius=1.0,
    angle=np.pi / 2,
    height=0.1,
    width=0.1,
    *,
    plane: str = "xy",
    section: Section | None = None,
) -> ReferenceRod:
    """Circular arc starting at the origin, tangent along the plane's second axis.

    For ``plane="xy"`` the centroid line is ``(R - R cos(s/R), R sin(s/R), 0)``: it
    starts with tangent ``+y`` and curves towards ``+x`` (centre at ``(R, 0, 0)``).
    ``d2*`` is the plane normal (``+z``) and ``d1* = d2* x t`` lies in the plane.

    Arguments:
        n_elements: N >= 1.
        radius: ``R`` [m].
        angle: subtended angle [rad] in (0, 2 pi].
        height, width: ``H`` (in-plane, along ``d1*``) and ``W`` (out of plane) [m].
        plane: ``"xy"``, ``"yz"``, ``"zx"`` or ``"xz"``.
        section: any `Section` instead of the ``H x W`` rectangle.
    """
    check_int_at_least("n_elements", n_elements, 1)
    check_positive("radius", radius)
    a = concrete(angle)
    if a is not None and not (0 < a <= 2 * np.pi):
        raise ValueError(f"angle must lie in (0, 2 pi] rad, got {angle!r}")
    u, v, w = _plane_basis(plane)
    radius = jnp.asarray(radius, jnp.float64)

    def centerline(s):
        phi = s / radius
        return radius * (1 - jnp.cos(phi)) * u + radius * jnp.sin(phi) * v

    def frame(s):
        phi = s / radius
        t = jnp.sin(phi) * u + jnp.cos(phi) * v
        return jnp.cross(w, t), w

    s = jnp.linspace(0.0, 1.0, n_elements + 1) * radius * angle
    return curved_rod(centerline, frame, s, height, width, section=section)


def helix_rod(
    n_elements: int,
    radius=0.1,
    pitch=0.05,
    turns=3.0,
    height=0.01,
    width=0.01,
    *,
    section: Section | None = None,
) -> ReferenceRod:
    """Right-handed helix about ``e3``: ``(R cos phi, R sin phi, pitch phi / 2 pi)``.

    ``d1*`` is the principal normal (towards the axis), ``d2*`` the binormal, so
    ``d1* x d2*`` is the tangent.

    Arguments:
        n_elements: N >= 1.
        radius: coil radius ``R`` [m].
        pitch: rise per turn [m] (> 0).
        turns: number of turns (> 0).
        height, width: wire section sizes [m] along the normal and binormal.
        section: any `Section` instead of the ``H x W`` rectangle (e.g. a round wire).
    """
    check_int_at_least("n_elements", n_elements, 1)
    check_positive("radius", radius)
    check_positive("pitch", pitch)
    check_positive("turns", turns)
    radius = jnp.asarray(radius, jnp.float64)
    c = jnp.asarray(pitch, jnp.float64) / (2 * jnp.pi)

    def centerline(phi):
        return jnp.array([radius * jnp.cos(phi), radius * jnp.sin(phi), c * phi])

    def frame(phi):
        t = jnp.array([-radius * jnp.sin(phi), radius * jnp.cos(phi), c])
        t = t / jnp.linalg.norm(t)
        n = jnp.array([-jnp.cos(phi), -jnp.sin(phi), 0.0])
        return n, jnp.cross(t, n)

    phi = jnp.linspace(0.0, 1.0, n_elements + 1) * 2 * jnp.pi * turns
    return curved_rod(centerline, frame, phi, height, width, section=section)
