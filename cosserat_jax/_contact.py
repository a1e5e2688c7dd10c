"""Contact as an energy: rigid obstacles and self-contact by IPC's barrier (issue 28).

A rod in contact is a chain of tubes (`_model.contact`): element ``e`` is the segment between
its end centroids with the radius ``r`` of `contact_radius` (or `Contact.radius`).  Each
gap ``g`` -- of a node from a `Plane`, of an element from a `Sphere` or a `Cylinder`, of two
elements of the rod that are not neighbours -- adds ``kappa w b(g)`` to the potential
(`contact_energy`), with `barrier` ``b`` (zero beyond ``d_hat``, infinite at contact) and
``w`` a reference length (a node's half of its two elements, an element's length, the mean
of a pair's), so the barrier acts per unit length and its equilibrium gap under a given line
load does not depend on N.  Statics, continuation, stability and the gradients see it as
part of `total_potential`; the Newton iterations stay in the feasible set by
`feasible_fraction` (conservative advancement), so no accepted state has a negative gap.

The contact forces are the barrier's gradient: at equilibrium the gap is where
``kappa w |b'(g)|`` balances the load, between 0 and ``d_hat``; the model differs from hard
contact by at most ``d_hat`` in every gap.

Defaults (`Contact`): ``d_hat = r / 10``; ``stiffness kappa = max(E I / L^3, rho A g0) /
d_hat`` [N/m^2] (``I`` the smaller second moment of area, ``L`` the rods' length, ``g0``
standard gravity): the barrier's pressure at ``g = d_hat / 2`` is then ``~1.2`` times the
line load that bends the rod by O(its length) or its own weight per length, whichever is
larger, so typical loads settle at gaps of a fraction of ``d_hat`` with a well-conditioned
tangent (it reaches 12 times that at ``d_hat / 10``); self-contact pairs are those at least ``exclude = 4 r`` apart in reference arclength
(nearest ends), which a rod cannot bring into contact without bending tighter than its
radius, and whose gap at rest (straight) is ``2 r > d_hat``.

Friction is IPC's smoothed Coulomb friction against obstacles and between elements: in
statics a term of the potential per contact with its slip measured from a quasi-static
increment's start (`FrictionLag`, `solve_load_history`), in dynamics a force against the
tangential velocity (`friction_forces`); both with the barrier's normal force at the
current state.

Candidate element pairs come from a broad phase (`Contact.broad_phase`): all pairs, O(N^2),
up to `ALL_PAIRS_LIMIT` elements, and above it sweep and prune (`sweep_and_prune`): each
element's bounding sphere, padded by half the distance at which a pair's barrier starts
(``r + d_hat / 2``), sorted along the axis of largest spread, with `Contact.neighbours`
candidates kept per element, O(N log N).  It is rebuilt from the state at every evaluation
(no list goes stale); a Newton step's continuous collision check builds it from the spheres
swept by the step, halving the step until they fit.  A state where more pairs may touch than
the list holds is reported (`neighbour_overflow`): its solve does not count as converged.

Not yet: triangle meshes.
"""

import dataclasses
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ._custom_types import Directors
from ._misc.arrays import to_jax
from ._misc.validate import check_int_at_least, check_nonnegative, check_positive, concrete
from ._model.contact import (barrier, finite_cylinder_closest_point, finite_cylinder_segment_distance,
                             finite_cylinder_segment_parameter, line_segment_distance, line_segment_parameter,
                             mollified_segment_distance, point_segment_distance, point_segment_parameter,
                             segment_closest_parameters, segment_distance, slip_potential, slip_weight,
                             sweep_and_prune)
from ._model.rod import Rod

# conservative advancement keeps this fraction of each gap (IPC's 0.9 of the time of impact)
SAFETY = 0.9
STANDARD_GRAVITY = 9.80665  # m/s^2, the load scale of the default barrier stiffness
# at most this many advancements per step, stopped early once one gains less than STALL of
# the fraction reached (the step is then cut there: Newton's next iteration goes on)
ADVANCE_ITERATIONS = 100
STALL = 1e-3
# above this many elements the "auto" broad phase sweeps and prunes instead of taking all
# pairs (benchmarks/bench_contact.py: the two steps cost alike at 2 x 16 elements, the
# sweep's is 1.5x faster at 2 x 64 and 3.4x at 2 x 256)
ALL_PAIRS_LIMIT = 128
BROAD_PHASES = ("auto", "all", "sweep")
# a swept candidate list that overflows is rebuilt for half the step, at most this often
SWEEP_HALVINGS = 30


def _unit(v, name):
    v = np.asarray(v, float)
    n = np.linalg.norm(v)
    if v.shape != (3,) or not np.isfinite(n) or n == 0:
        raise ValueError(f"{name} must be a nonzero 3-vector, got {v.tolist()!r}")
    return v / n


def _point(v, name):
    v = np.asarray(v, float)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ValueError(f"{name} must be a finite 3-vector, got {v.tolist()!r}")
    return v


class Plane(eqx.Module):
    """The half-space ``(x - point) . normal >= 0`` (the rod on the side `normal` points to).

    Attributes:
        point: (3,) a point of the plane [m]; normal: (3,) its normal (normalised).
        friction: Coulomb coefficient ``mu >= 0`` between rod and plane (0: frictionless).
    """

    point: Float[Array, "3"]
    normal: Float[Array, "3"]
    friction: float = eqx.field(static=True, default=0.0)

    def __init__(self, point, normal, friction=0.0):
        self.point = to_jax(_point(point, "plane point"))
        self.normal = to_jax(_unit(normal, "plane normal"))
        self.friction = _friction(friction)

    def node_distances(self, x: Float[Array, "nodes 3"]) -> Float[Array, " nodes"]:
        """Signed distances [m] of the centroids ``x`` from the plane."""
        return (x - self.point) @ self.normal

    def frame(self, p: Float[Array, "1 3"]):
        """The contact point's weights on the node (1,) and the unit normal (3,)."""
        return jnp.ones(1), self.normal


class Sphere(eqx.Module):
    """A rigid ball (the rod outside it).

    Attributes:
        center: (3,) [m]; radius: [m]; friction: as for `Plane`.
    """

    center: Float[Array, "3"]
    radius: Float[Array, ""]
    friction: float = eqx.field(static=True, default=0.0)

    def __init__(self, center, radius, friction=0.0):
        check_positive("sphere radius", radius)
        self.center = to_jax(_point(center, "sphere center"))
        self.radius = to_jax(np.asarray(radius, float))
        self.friction = _friction(friction)

    def segment_distance(self, a, b):
        """Distance [m] of the segment ``[a, b]`` from the sphere's surface (negative inside)."""
        return point_segment_distance(self.center, a, b) - self.radius

    def frame(self, p: Float[Array, "2 3"]):
        """The closest point's weights on the element's end centroids (2,) and the unit
        normal from the sphere to it (3,)."""
        s = point_segment_parameter(self.center, p[0], p[1])
        return jnp.stack([1.0 - s, s]), _direction((1.0 - s) * p[0] + s * p[1] - self.center)


class Cylinder(eqx.Module):
    """A rigid cylinder about the line through `point` along `axis` (the rod outside it):
    infinite, or with `length` a solid one of that length centred on `point`, closed by
    flat ends (cosseratbench's).

    Attributes:
        point: (3,) a point of the axis [m] (with `length`, the centre); axis: (3,) its
        direction (normalised); radius: [m]; length: None (infinite) or the length
        [m] > 0; friction: as for `Plane`.
    """

    point: Float[Array, "3"]
    axis: Float[Array, "3"]
    radius: Float[Array, ""]
    length: Float[Array, ""] | None = None
    friction: float = eqx.field(static=True, default=0.0)

    def __init__(self, point, axis, radius, friction=0.0, length=None):
        check_positive("cylinder radius", radius)
        self.point = to_jax(_point(point, "cylinder point"))
        self.axis = to_jax(_unit(axis, "cylinder axis"))
        self.radius = to_jax(np.asarray(radius, float))
        if length is not None:
            check_positive("cylinder length", length)
            length = to_jax(np.asarray(length, float))
        self.length = length
        self.friction = _friction(friction)

    def _finite(self):
        return self.point, self.axis, self.radius, 0.5 * self.length

    def segment_distance(self, a, b):
        """Distance [m] of the segment ``[a, b]`` from the cylinder's surface (negative
        where it cuts into a finite one: `finite_cylinder_segment_distance`)."""
        if self.length is not None:
            return finite_cylinder_segment_distance(*self._finite(), a, b)
        return line_segment_distance(self.point, self.axis, a, b) - self.radius

    def frame(self, p: Float[Array, "2 3"]):
        """The closest point's weights on the element's end centroids (2,) and the unit
        normal from the cylinder to it (3,)."""
        if self.length is not None:
            s = finite_cylinder_segment_parameter(*self._finite(), p[0], p[1])
            x = (1.0 - s) * p[0] + s * p[1]
            return jnp.stack([1.0 - s, s]), _direction(x - finite_cylinder_closest_point(x, *self._finite()))
        s = line_segment_parameter(self.point, self.axis, p[0], p[1])
        r = (1.0 - s) * p[0] + s * p[1] - self.point
        return jnp.stack([1.0 - s, s]), _direction(r - jnp.dot(r, self.axis) * self.axis)


OBSTACLES = (Plane, Sphere, Cylinder)


def _friction(mu) -> float:
    check_nonnegative("friction", mu)
    return float(mu)


def _direction(v):
    # a unit vector, finite (and any) at v = 0: a frame is only read at a positive gap
    n = jnp.sqrt(jnp.dot(v, v))
    return jnp.where(n > 0, v / jnp.where(n > 0, n, 1.0), jnp.array([0.0, 0.0, 1.0]))


class Contact(eqx.Module):
    """What a rod may touch, and the barrier that keeps it off (module docstring).

    Attributes:
        obstacles: a tuple of `Plane`, `Sphere`, `Cylinder`.
        self_contact: whether elements of a rod that are not neighbours repel (static).
        between_rods: whether elements of different rods of a `RodSystem` repel (static;
            `join_rods` sets it).
        coupled_pairs: how many of the nearest element pairs enter the Newton tangent
            (static; `pair_hessians`) and the continuation corrector's, whose eigenvalues
            then miss the stiffness of any further pair inside ``d_hat``: keep it at least
            the number of such pairs.
        d_hat: the barrier's activation distance [m] (default ``r / 10``).
        stiffness: the barrier's ``kappa`` [N/m^2] (default ``max(E I / L^3, rho A g0) / d_hat``).
        radius: the tube radius ``r`` of every element [m] (default: each element's own,
            `ElementReference.radius`, the `contact_radius` of its rod's section).
        exclude: self-contact leaves out pairs closer than this in reference arclength
            between their nearest ends [m] (default ``4 r``).
        friction: Coulomb coefficient ``mu >= 0`` between elements (self-contact and
            between rods; static; the obstacles carry their own).
        eps_d: quasi-static friction's smoothing slip [m] (default ``r / 10``): within an
            increment a contact sticks as a spring until it has slipped ``eps_d``, so a held
            contact creeps by less than ``eps_d`` per increment.
        eps_v: dynamic friction's smoothing velocity [m/s] (default ``1e-4``): a held
            contact creeps at less than ``eps_v``.
        increments: load increments of a frictional quasi-static path (static; friction
            is lagged over each: `FrictionLag`).
        lag_iterations: re-solves of each increment with the contact frames of its last
            solution (static; 0: those of its start).
        lag: the lagged state of the increment being solved (`friction_lag`; set by
            `solve_equilibrium`), or None: no friction in the potential.
        broad_phase: how element pairs are found (static): ``"all"`` every pair, O(N^2);
            ``"sweep"`` sweep and prune, O(N log N) (module docstring); ``"auto"`` (default)
            all pairs up to `ALL_PAIRS_LIMIT` elements, sweep above.
        neighbours: the sweep's candidates per element (static, default 32); a state with
            more is reported (`neighbour_overflow`).
        joined: node pairs whose centroids a joint ties (static; `join_rods` sets them):
            pairs of elements that are together closer than ``exclude`` to such a joint,
            in reference arclength along their rods, are left out, as along one rod.
    """

    obstacles: tuple = ()
    self_contact: bool = eqx.field(static=True, default=False)
    between_rods: bool = eqx.field(static=True, default=False)
    coupled_pairs: int = eqx.field(static=True, default=32)
    d_hat: Float[Array, ""] | None = None
    stiffness: Float[Array, ""] | None = None
    radius: Float[Array, ""] | None = None
    exclude: Float[Array, ""] | None = None
    friction: float = eqx.field(static=True, default=0.0)
    eps_d: Float[Array, ""] | None = None
    eps_v: Float[Array, ""] | None = None
    increments: int = eqx.field(static=True, default=16)
    lag_iterations: int = eqx.field(static=True, default=1)
    lag: "FrictionLag | None" = None
    broad_phase: str = eqx.field(static=True, default="auto")
    neighbours: int = eqx.field(static=True, default=32)
    joined: tuple = eqx.field(static=True, default=())

    def __check_init__(self):
        if not isinstance(self.obstacles, tuple) or not all(isinstance(o, OBSTACLES) for o in self.obstacles):
            raise TypeError("obstacles must be a tuple of Plane, Sphere or Cylinder")
        for name in ("d_hat", "stiffness", "radius", "exclude", "eps_d", "eps_v"):
            value = getattr(self, name)
            if value is not None:
                check_positive(f"contact {name}", value)
        check_nonnegative("contact friction", self.friction)
        check_int_at_least("contact increments", self.increments, 1)
        check_int_at_least("contact lag_iterations", self.lag_iterations, 0)
        check_int_at_least("contact neighbours", self.neighbours, 1)
        if self.broad_phase not in BROAD_PHASES:
            raise ValueError(f"contact broad_phase must be one of {BROAD_PHASES}, got {self.broad_phase!r}")
        if self.lag is not None and not isinstance(self.lag, FrictionLag):
            raise TypeError(f"contact lag must be a FrictionLag or None, got {type(self.lag).__name__}")

    @property
    def has_friction(self) -> bool:
        """Whether an obstacle or the element pairs have friction (``mu > 0``)."""
        return any(ob.friction > 0 for ob in self.obstacles) or (self.pairs and self.friction > 0)

    def smoothing(self, rod: Rod):
        """``(eps_d, eps_v)`` for `rod` (the defaults filled in)."""
        r = self.settings(rod)[0]
        eps_d = 0.1 * r if self.eps_d is None else jnp.asarray(self.eps_d)
        eps_v = jnp.asarray(1e-4 if self.eps_v is None else self.eps_v)
        return eps_d, eps_v

    @property
    def pairs(self) -> bool:
        """Whether element pairs are checked (self-contact or contact between rods): the
        tangent then couples nodes that are not neighbours."""
        return self.self_contact or self.between_rods

    def sweeps(self, rod: Rod) -> bool:
        """Whether element pairs of `rod` come from sweep and prune (`broad_phase`)."""
        return self.pairs and (self.broad_phase == "sweep"
                               or (self.broad_phase == "auto" and rod.n_elements > ALL_PAIRS_LIMIT))

    def suggested_neighbours(self, rod: Rod) -> int:
        """A sweep window (`neighbours`) that holds two strands of `rod` lying side by side
        along the sweep axis: ``2 ceil(2 R / L_e) + 8``, at least 32, with ``L_e`` the
        shortest real element of the (concrete) rod and ``R = L_e / 2 + r + d_hat / 2`` its
        padded sphere's radius (each element's sphere overlaps ``~2 R / L_e`` of its own
        strand's further along the axis, and as many of a strand beside it).  A rope of
        elements much shorter than its radius needs more than the default 32."""
        r, d_hat, _, _ = self.settings(rod)
        Le = concrete(jnp.where(rod.reference.elements.inert, jnp.inf, rod.reference.elements.length))
        if Le is None:
            raise ValueError("suggested_neighbours needs a concrete rod (not traced)")
        L = float(np.min(Le))
        return max(32, 2 * math.ceil(2.0 * (0.5 * L + float(r) + 0.5 * float(d_hat)) / L) + 8)

    def radii(self, rod: Rod) -> Float[Array, " elements"]:
        """The tube radius of every element (N,) [m]: `radius`, or each element's own."""
        el = rod.reference.elements
        return el.radius if self.radius is None else jnp.broadcast_to(jnp.asarray(self.radius), el.radius.shape)

    def settings(self, rod: Rod):
        """``(r, d_hat, kappa, exclude)`` for `rod` (the defaults filled in), ``r`` the
        largest tube radius (that of every element for one rod)."""
        r = jnp.asarray(self.radius) if self.radius is not None else jnp.max(rod.reference.elements.radius)
        d_hat = 0.1 * r if self.d_hat is None else jnp.asarray(self.d_hat)
        if self.stiffness is None:
            L = jnp.sum(jnp.where(rod.reference.elements.inert, 0.0, rod.reference.elements.length))
            kappa = default_stiffness(rod.material.young, rod.reference.section, rod.density, L) / d_hat
        else:
            kappa = jnp.asarray(self.stiffness)
        exclude = 4.0 * r if self.exclude is None else jnp.asarray(self.exclude)
        return r, d_hat, kappa, exclude


def default_stiffness(young, section, density, length):
    """The line load [N/m] the default barrier balances at ``g ~ d_hat / 2`` (module
    docstring): the larger of the bending scale ``E I / L^3`` (``I`` the smaller second
    moment) and the weight per length under standard gravity -- a rope (``E I / L^3 ~
    1e-4`` of its weight) then still rests on a barrier of a sensible stiffness.  With
    several materials (`ElementMaterials`) or densities, the largest."""
    return jnp.maximum(jnp.max(young) * jnp.minimum(section.I1, section.I2) / length**3,
                       jnp.max(density) * section.area * STANDARD_GRAVITY)


def _weights(rod: Rod):
    """Reference lengths of the elements (0 for padding) and the nodes' halves of them [m]."""
    el = rod.reference.elements
    Le = jnp.where(el.inert, 0.0, el.length)
    zero = jnp.zeros(1)
    return Le, 0.5 * (jnp.concatenate([zero, Le]) + jnp.concatenate([Le, zero]))


_FAR = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 10.0, 0.0], [0.0, 10.0, 1.0]])


def self_pairs(rod: Rod, exclude, *, within: bool = True, across: bool = False, candidates=None, joined=()):
    """The element pairs ``(i, j)`` (i < j - 1, static) and which of them contact checks:
    both real (not padding or the links of a `RodSystem`), and either of one rod and at
    least `exclude` apart in reference arclength (`within`) or of two rods (`across`).
    The rods of a joined system are the runs of real elements between inert ones.
    ``candidates``: ``(i, j, maybe)`` of a broad phase (`sweep_and_prune`) instead of all
    pairs; only its ``maybe`` pairs of non-neighbours are checked.  ``joined``: node pairs
    ``(p, q)`` a joint ties (`Contact.joined`): a pair of elements is left out where its
    reference arclengths to ``p`` and ``q`` (along their own rods) add up to less than
    `exclude`, as if the joint joined the two rods into one."""
    n = rod.n_elements
    if candidates is None:
        i, j = np.triu_indices(n, k=2)
        maybe = True
    else:
        i, j, maybe = candidates
        maybe = maybe & (j - i >= 2)
    Le, _ = _weights(rod)
    s = jnp.concatenate([jnp.zeros(1), jnp.cumsum(Le)])
    between = s[j] - s[i + 1]
    inert = rod.reference.elements.inert
    real = ~inert
    rod_id = jnp.cumsum(inert.astype(jnp.int32))
    same = rod_id[i] == rod_id[j]
    checked = jnp.where(same, within & (between >= exclude), across)
    if joined:
        # a node's rod: that of its element on the right, or on the left at a rod's end
        node_rod = jnp.concatenate([jnp.where(real, rod_id, jnp.roll(rod_id, 1)), rod_id[-1:]])

        def along(e, node):
            # arclength from element e's nearer end to the node, on the node's rod only
            d = jnp.maximum(0.0, jnp.maximum(s[e] - s[node], s[node] - s[e + 1]))
            return jnp.where(rod_id[e] == node_rod[node], d, jnp.inf)

        for p, q in joined:
            near = (along(i, p) + along(j, q) < exclude) | (along(i, q) + along(j, p) < exclude)
            checked = checked & ~near
    return i, j, real[i] & real[j] & checked & maybe


def _element_spheres(rod: Rod, contact: Contact, x, x_to=None, pad=0.0):
    """Per element a sphere ``(centres (N, 3), radii (N,))`` around its segment at ``x``
    (and all along the straight move to ``x_to``), padded by ``r + d_hat / 2 + pad``: two
    elements whose barrier is on (or comes on during the move) have overlapping spheres."""
    d_hat = contact.settings(rod)[1]
    r = contact.radii(rod)

    def spheres(y):
        return 0.5 * (y[:-1] + y[1:]), 0.5 * jnp.linalg.norm(y[1:] - y[:-1], axis=-1)

    m, h = spheres(x)
    if x_to is not None:
        # a point of the moving segment stays within |m1 - m0| + max(h0, h1) of m0 (its
        # midpoint moves on a line, its half length is convex in the move's parameter)
        m1, h1 = spheres(x_to)
        h = jnp.maximum(h, h1) + jnp.linalg.norm(m1 - m, axis=-1)
    return m, h + r + 0.5 * d_hat + pad


def _swept_candidates(rod: Rod, contact: Contact, x, x_to=None, pad=0.0):
    """`sweep_and_prune` of the element spheres: ``((i, j, maybe), overflow)``."""
    m, radii = _element_spheres(rod, contact, x, x_to, pad)
    i, j, maybe, overflow = sweep_and_prune(m, radii, contact.neighbours, skip=rod.reference.elements.inert)
    return (i, j, maybe), overflow


def _contact_pairs(rod: Rod, contact: Contact, x=None, candidates=None):
    """`self_pairs` of `contact`: within the rod with self-contact, across rods between
    rods; from the broad phase at centroids ``x`` where it sweeps (or the `candidates` given)."""
    exclude = contact.settings(rod)[3]
    if candidates is None and contact.sweeps(rod):
        candidates = _swept_candidates(rod, contact, x)[0]
    return self_pairs(rod, exclude, within=contact.self_contact, across=contact.between_rods,
                      candidates=candidates, joined=contact.joined)


def neighbour_overflow(rod: Rod, contact: Contact | None, X: Directors) -> jax.Array:
    """Whether the broad phase at state ``X`` (N+1, 3, 3) holds fewer candidates than may
    touch (more than `Contact.neighbours` per element): pairs may then be missed, and a
    solve that ends there does not count as converged.  False without sweeping."""
    if contact is None or not contact.sweeps(rod):
        return jnp.array(False)
    overflow = _swept_candidates(rod, contact, X[:, 0])[1]
    if contact.lag is not None and contact.lag.pairs:
        overflow = overflow | contact.lag.pairs[3]
    return overflow


def coupling_overflow(rod: Rod, contact: Contact | None, X: Directors) -> jax.Array:
    """Whether more element pairs are inside ``d_hat`` at state ``X`` (N+1, 3, 3) than the
    `Contact.coupled_pairs` nearest ones that the block tangent couples (`pair_hessians`):
    that tangent then misses the others' barrier stiffness, so its eigenvalues -- the
    stability check -- are not those of the equilibrium.  False without element pairs."""
    if contact is None or not contact.pairs:
        return jnp.array(False)
    g = contact_gaps(rod, contact, X[:, 0]).pairs[0]  # the gaps the barrier sees (`contact_report`'s)
    return jnp.sum(g < contact.settings(rod)[1]) > contact.coupled_pairs


def _pair_points(x, i, j, on):
    """The end centroids ``(x_i, x_{i+1}, x_j, x_{j+1})`` of each pair (pairs, 4, 3); pairs
    left out get a far, well-posed configuration, so that their (masked) distance and its
    derivative stay finite (a padding element is a zero-length segment)."""
    pts = jnp.stack([x[i], x[i + 1], x[j], x[j + 1]], axis=1)
    return jnp.where(on[:, None, None], pts, _FAR)


def _pair_distances(x, i, j, on, distance):
    pts = _pair_points(x, i, j, on)
    return jax.vmap(distance)(pts[:, 0], pts[:, 1], pts[:, 2], pts[:, 3])


class ContactGaps(eqx.Module):
    """Every gap of a state [m] and the weight [m] of its barrier: the nodes' from each
    plane, the elements' from each sphere or cylinder, the checked self-contact pairs'."""

    obstacle: tuple  # per obstacle: (gaps (nodes or elements,), weights)
    pairs: tuple  # (gaps (pairs,), weights) or ()


def contact_gaps(rod: Rod, contact: Contact, x: Float[Array, "nodes 3"], *, exact: bool = False,
                 pairs=None) -> ContactGaps:
    """The surface gaps of centroids ``x`` (N+1, 3) (`ContactGaps`); ``exact``: the exact
    segment distance for self-contact instead of the mollified one the barrier uses;
    ``pairs``: the element pairs ``(i, j, on)`` to take (default `_contact_pairs` at ``x``).
    Entries that do not count (padding, excluded pairs) have weight 0 and gap ``inf``."""
    out = []
    for points, gap, w in _obstacle_gaps(rod, contact):
        p = local_points(x, points)
        out.append((jnp.where(w > 0, jax.vmap(gap)(p, jnp.arange(p.shape[0])), jnp.inf), w))
    if not contact.pairs:
        return ContactGaps(obstacle=tuple(out), pairs=())
    pairs = _contact_pairs(rod, contact, x) if pairs is None else pairs
    return ContactGaps(obstacle=tuple(out), pairs=_pair_gaps(rod, contact, x, pairs, exact))


def _pair_gaps(rod: Rod, contact: Contact, x, pairs, exact: bool = False):
    """``(gaps, weights)`` of the element pairs ``(i, j, on)`` at centroids ``x``
    (`contact_gaps`: ``inf`` and 0 where not ``on``)."""
    r = contact.radii(rod)
    Le, _ = _weights(rod)
    i, j, on = pairs
    d = _pair_distances(x, i, j, on, segment_distance if exact else mollified_segment_distance)
    return jnp.where(on, d - r[i] - r[j], jnp.inf), jnp.where(on, 0.5 * (Le[i] + Le[j]), 0.0)


def _obstacle_gaps(rod: Rod, contact: Contact) -> list:
    """Per obstacle ``(points, gap, weights)``: a plane's gap per node (``points`` 1), a
    sphere's or cylinder's per element (2: its end centroids); ``gap(p (points, 3), i)`` [m]
    of node or element ``i``, and the barrier's weights (0 for padding) [m]."""
    r = contact.radii(rod)
    Le, w_node = _weights(rod)
    # a node's tube is the larger of its real elements' (the rods of a system differ)
    r_real = jnp.where(Le > 0, r, 0.0)
    r_node = jnp.maximum(jnp.concatenate([r_real[:1], r_real]), jnp.concatenate([r_real, r_real[-1:]]))
    out = []
    for ob in contact.obstacles:
        if isinstance(ob, Plane):
            out.append((1, lambda p, i, ob=ob: ob.node_distances(p)[0] - r_node[i], w_node))
        else:
            def element(p, i, ob=ob):
                # a padding element is a zero-length segment: a well-posed stand-in instead
                b = jnp.where(Le[i] > 0, p[1], p[0] + jnp.array([1.0, 0.0, 0.0]))
                return ob.segment_distance(p[0], b) - r[i]
            out.append((2, element, Le))
    return out


def _weighted_barrier(g, w, kappa, d_hat):
    """``kappa w b(g)`` [J], 0 where the weight is 0 (its gap never evaluated)."""
    on = w > 0
    return jnp.where(on, kappa * w * barrier(jnp.where(on, g, d_hat), d_hat), 0.0)


class FrictionLag(eqx.Module):
    """Friction lagged over one quasi-static increment (IPC's lagged friction): the slip of
    a contact is measured from the increment's start, in a contact frame held fixed while
    the increment is solved, so friction is the term ``mu N (f0(|P_n u|) - eps_d/3)``
    (`slip_potential`) of the state.  The normal force ``N`` is the barrier's at the
    current state, not lagged (a normal force lagged from an increment's start would
    underrate the friction that holds its end, where a load path raises it); the term's
    derivative leaves ``N`` out (`_coulomb_slip`), so its gradient is Coulomb's force and
    the Newton tangent is that force's exact, unsymmetric Jacobian.

    Attributes:
        x: (N+1, 3) the centroids at the increment's start [m].
        obstacles: per obstacle ``(weights (terms, points), normals (terms, 3))``: the
            contact point's weights on the term's centroids and the unit normal.
        pairs: ``(weights (pairs, 4), normals (pairs, 3), (i, j, on), overflow)`` of the
            element pairs in contact at the lag (the weights give ``q_i - q_j`` from
            ``(x_i, x_{i+1}, x_j, x_{j+1})``; the pairs are all pairs, or the broad phase's
            with a margin of ``r``, whose ``overflow`` flag is kept), or ``()`` without
            friction between elements.  Friction acts between the pairs of this list (IPC's
            lagged contact set); the barrier between those of the current state.
    """

    x: Float[Array, "nodes 3"]
    obstacles: tuple
    pairs: tuple


def _normal_force(g, w, kappa, d_hat):
    # the barrier term's normal force -d(kappa w b)/dg >= 0 [N] (0 outside d_hat)
    return -jax.grad(_weighted_barrier)(g, w, kappa, d_hat)


def _normal_forces(g, w, kappa, d_hat):
    """`_normal_force` of every gap ``g`` with its weight ``w``."""
    return jax.vmap(_normal_force, in_axes=(0, 0, None, None))(g, w, kappa, d_hat)


def _obstacle_points(rod: Rod, x, points):
    # the term's centroids; a padding element (zero length) gets a well-posed stand-in
    p = local_points(x, points)
    if points == 2:
        Le, _ = _weights(rod)
        p = p.at[:, 1].set(jnp.where((Le > 0)[:, None], p[:, 1], p[:, 0] + jnp.array([1.0, 0.0, 0.0])))
    return p


def _pair_frames(pts):
    """Closest-point weights (pairs, 4) and unit normals (pairs, 3) of element pairs."""
    s, t = jax.vmap(segment_closest_parameters)(pts[:, 0], pts[:, 1], pts[:, 2], pts[:, 3])
    c = jnp.stack([1.0 - s, s, t - 1.0, -t], axis=1)
    return c, jax.vmap(_direction)(jnp.einsum("pa,pak->pk", c, pts))


def friction_lag(rod: Rod, contact: Contact, X_start: Directors, X_now: Directors | None = None) -> FrictionLag:
    """The `FrictionLag` of an increment starting at ``X_start`` (N+1, 3, 3), with the
    contact frames of ``X_now`` (default ``X_start``; a later iterate of the increment
    refines them: `Contact.lag_iterations`).  Not differentiated."""
    x = (X_start if X_now is None else X_now)[:, 0]
    obstacles = []
    for ob, (points, _, _) in zip(contact.obstacles, _obstacle_gaps(rod, contact)):
        obstacles.append(jax.vmap(ob.frame)(_obstacle_points(rod, x, points)))
    pairs = ()
    if contact.pairs and contact.friction > 0:
        overflow, candidates = jnp.array(False), None
        if contact.sweeps(rod):
            # the pairs that may touch from either state, with a margin of r
            candidates, overflow = _swept_candidates(rod, contact, X_start[:, 0], x, pad=contact.settings(rod)[0])
        index = _contact_pairs(rod, contact, candidates=candidates)
        pairs = _pair_frames(_pair_points(x, *index)) + (tuple(jnp.asarray(a) for a in index), overflow)
    return jax.lax.stop_gradient(FrictionLag(x=X_start[:, 0], obstacles=tuple(obstacles), pairs=pairs))


@jax.custom_jvp
def _coulomb_slip(mu_n, slip_sq, eps_d):
    """``mu N (f0(y) - eps_d/3)`` [J] from ``mu N`` and ``y^2`` (`slip_potential`), whose
    derivative leaves ``N`` out: its gradient is the Coulomb force ``mu N f0'(y)`` at the
    current normal force, and the derivative of that gradient (the Newton tangent, by
    forward over reverse mode) has the normal force's own change in it -- the exact,
    unsymmetric Jacobian of friction's force, which no potential has."""
    return mu_n * (slip_potential(slip_sq, eps_d) - eps_d / 3.0)


@_coulomb_slip.defjvp
def _coulomb_slip_jvp(primals, tangents):
    mu_n, slip_sq, eps_d = primals
    d_slip_sq = tangents[1]
    # d f0 / d(y^2) = f1(y) / (2 y)
    return _coulomb_slip(mu_n, slip_sq, eps_d), 0.5 * mu_n * slip_weight(slip_sq, eps_d) * d_slip_sq


def _slip_energy(mu, c, n, force, u, eps_d):
    """``mu N (f0(|P_n u_c|) - eps_d/3)`` [J] of one contact (`_coulomb_slip`): ``u``
    (points, 3) the displacements of its centroids since the increment's start, ``c`` their
    weights, ``N`` (`force`) the current normal force."""
    uc = jnp.einsum("a,ak->k", c, u)
    ut = uc - jnp.dot(uc, n) * n
    return _coulomb_slip(mu * force, jnp.dot(ut, ut), eps_d)


def obstacle_terms(rod: Rod, contact: Contact) -> list:
    """The obstacles' barrier energy as local terms: a list of ``(points, energy)`` with
    ``points`` 1 (a plane's term per node) or 2 (a sphere's or cylinder's per element, its
    two end centroids) and ``energy(p (points, 3), i) -> J`` the term of node or element
    ``i``; their sum over all nodes or elements is the obstacles' part of `contact_energy`.
    Local terms keep the tangent block tridiagonal and give the energy-momentum method a
    discrete gradient per term."""
    _, d_hat, kappa, _ = contact.settings(rod)
    terms = [(points, lambda p, i, gap=gap, w=w: _weighted_barrier(gap(p, i), w[i], kappa, d_hat))
             for points, gap, w in _obstacle_gaps(rod, contact)]
    lag = contact.lag
    if lag is not None:
        # quasi-static friction of the increment being solved: a local term per contact,
        # with the normal force of the same term's barrier
        eps_d = contact.smoothing(rod)[0]
        for ob, (c, n), (points, gap, w) in zip(contact.obstacles, lag.obstacles, _obstacle_gaps(rod, contact)):
            if ob.friction > 0:
                p0 = local_points(lag.x, points)

                def slip(p, i, ob=ob, c=c, n=n, p0=p0, gap=gap, w=w):
                    N = _normal_force(jnp.where(w[i] > 0, gap(p, i), jnp.inf), w[i], kappa, d_hat)
                    return _slip_energy(ob.friction, c[i], n[i], N, p - p0[i], eps_d)
                terms.append((points, slip))
    return terms


def local_points(x: Float[Array, "nodes 3"], points: int):
    """The centroids of every node (points = 1: (N+1, 1, 3)) or element (2: (N, 2, 3))."""
    return x[:, None] if points == 1 else jnp.stack([x[:-1], x[1:]], axis=1)


def contact_energy(rod: Rod, contact: Contact | None, X: Directors) -> Float[Array, ""]:
    """The barrier energy ``kappa sum w b(g)`` of a state (N+1, 3, 3) [J]; ``+inf`` where a
    gap is <= 0; 0 without `contact`."""
    if contact is None:
        return jnp.zeros(())
    x = X[:, 0]
    total = jnp.zeros(())
    for points, energy in obstacle_terms(rod, contact):
        p = local_points(x, points)
        total = total + jnp.sum(jax.vmap(energy)(p, jnp.arange(p.shape[0])))
    if contact.pairs:
        _, d_hat, kappa, _ = contact.settings(rod)
        g, w = contact_gaps(rod, contact, x).pairs
        total = total + jnp.sum(_weighted_barrier(g, w, kappa, d_hat))
        if contact.lag is not None and contact.lag.pairs:
            c, n, pairs, _ = contact.lag.pairs
            u = _pair_points(x, *pairs) - _pair_points(contact.lag.x, *pairs)
            eps_d = contact.smoothing(rod)[0]
            N = _normal_forces(*_pair_gaps(rod, contact, x, pairs), kappa, d_hat)
            total = total + jnp.sum(jax.vmap(_slip_energy, in_axes=(None, 0, 0, 0, 0, None))(
                contact.friction, c, n, N, u, eps_d))
    return total


def _nearest_pairs(rod: Rod, contact: Contact, x, index):
    """The `Contact.coupled_pairs` pairs of `index` ``(i, j, on)`` with the smallest gaps
    at centroids ``x``: ``(top, nodes (k, 4), live (k,), wr (k, 2), points (k, 4, 3))`` --
    their positions in `index`, end nodes, whether inside ``d_hat``, weight and radius sum
    ``(w, r_i + r_j)``, and end points (far where not live)."""
    i, j, _ = index
    g, w = _pair_gaps(rod, contact, x, index)
    top, live = _nearest_of(rod, contact, g)
    nodes, wr, points = _pair_rows(rod, contact, jnp.asarray(i)[top], jnp.asarray(j)[top], w[top], live, x)
    return top, nodes, live, wr, points


def _nearest_of(rod: Rod, contact: Contact, g):
    # the positions of the `coupled_pairs` smallest gaps g (inf for pairs not checked) and
    # whether each is inside d_hat
    _, top = jax.lax.top_k(-g, min(contact.coupled_pairs, g.shape[0]))
    return top, g[top] < contact.settings(rod)[1]


def _pair_rows(rod: Rod, contact: Contact, i, j, w, live, *xs):
    # per pair: end nodes (k, 4), (w, r_i + r_j) (k, 2), with w zero where not live, and the
    # end centroids of each state in xs (k, 4, 3), far where not live
    nodes = jnp.stack([i, i + 1, j, j + 1], 1)
    r = contact.radii(rod)
    wr = jnp.stack([jnp.where(live, w, 0.0), r[i] + r[j]], axis=1)
    return (nodes, wr) + tuple(jnp.where(live[:, None, None], x[nodes], _FAR) for x in xs)


def pair_friction_jacobians(rod: Rod, contact: Contact, X: Directors, Xdot: Directors):
    """The Jacobians of dynamic friction's force between elements (`friction_forces`) on
    the `Contact.coupled_pairs` nearest pairs: ``(nodes (k, 4), d f / d x, d f / d v)``,
    each (k, 12, 12) in the pairs' end centroids and their velocities (global components)
    [N/m, N s/m]; zero for a pair outside ``d_hat``.  The implicit integrators' tangent
    part from friction between rods (`implicit._alpha_coupling`)."""
    _, d_hat, kappa, _ = contact.settings(rod)
    eps_v = contact.smoothing(rod)[1]
    x, v = X[:, 0], Xdot[:, 0]
    _, nodes, live, wr, pts = _nearest_pairs(rod, contact, x, _contact_pairs(rod, contact, x))
    vp = jnp.where(live[:, None, None], v[nodes], 0.0)

    def force(p, vq, wr_k):
        c, n = _pair_frames(p[None])
        g = mollified_segment_distance(p[0], p[1], p[2], p[3]) - wr_k[1]
        return _pair_point_force(contact.friction, c[0], n[0], _normal_force(g, wr_k[0], kappa, d_hat), vq, eps_v)

    k = nodes.shape[0]
    Jx, Jv = (J.reshape(k, 12, 12) for J in jax.vmap(jax.jacfwd(force, argnums=(0, 1)))(pts, vp, wr))
    live = live[:, None, None]
    return nodes, jnp.where(live, Jx, 0.0), jnp.where(live, Jv, 0.0)


def _pair_point_force(mu, c, n, N, vp, eps_v):
    """Smoothed Coulomb friction ``-mu N f1(|v_t|) v_t / |v_t|`` of one contact point on its
    centroids (points, 3), from their velocities ``vp``, weights ``c`` and unit normal ``n``."""
    vc = jnp.einsum("a,ak->k", c, vp)
    vt = vc - jnp.dot(vc, n) * n
    return -mu * N * slip_weight(jnp.dot(vt, vt), eps_v) * c[:, None] * vt


def pair_hessians(rod: Rod, contact: Contact, X: Directors):
    """The `Contact.coupled_pairs` element pairs with the smallest gaps and the Hessians of
    their barrier terms: ``(nodes (k, 4), H (k, 12, 12))``, ``nodes`` the two elements' end
    nodes ``(i, i+1, j, j+1)`` and ``H`` in their centroids (global components) [J/m^2];
    zero for a pair outside ``d_hat`` or not checked.  The part of the tangent that self-
    contact and contact between rods add, outside the block tridiagonal (`CoupledFactor`);
    pairs inside ``d_hat`` beyond the ``k`` nearest leave it (Newton then converges, more
    slowly, on the tangent without them).  With friction between elements and the swept
    broad phase, the friction terms of the lag's pairs (`FrictionLag`) add ``k`` more."""
    _, d_hat, kappa, _ = contact.settings(rod)
    x = X[:, 0]
    eps_d = contact.smoothing(rod)[0]

    nearest = lambda index: _nearest_pairs(rod, contact, x, index)

    gap = _pair_gap
    barrier_term = lambda p, wr: _pair_barrier(p, wr, kappa, d_hat)

    def slip_term(p, wr, ck, nk, p0):
        return _slip_energy(contact.friction, ck, nk, _normal_force(gap(p, wr), wr[0], kappa, d_hat), p - p0, eps_d)

    def hessians(term, nodes, live, *args):
        H = jax.vmap(jax.hessian(term))(*args).reshape(nodes.shape[0], 12, 12)
        return jnp.where(live[:, None, None], H, 0.0)

    lag = contact.lag
    slipping = lag is not None and bool(lag.pairs)
    index = _contact_pairs(rod, contact, x)
    top, nodes, live, w, pts = nearest(index)
    if not slipping:
        return nodes, hessians(barrier_term, nodes, live, pts, w)
    c, n, lag_index, _ = lag.pairs
    if not contact.sweeps(rod):
        # all pairs: the lag's are the current ones, and each of the k nearest carries both
        pts0 = jnp.where(live[:, None, None], lag.x[nodes], _FAR)
        return nodes, hessians(lambda p, wk, ck, nk, p0: barrier_term(p, wk) + slip_term(p, wk, ck, nk, p0),
                               nodes, live, pts, w, c[top], n[top], pts0)
    H = hessians(barrier_term, nodes, live, pts, w)
    top_f, nodes_f, live_f, w_f, pts_f = nearest(lag_index)
    pts0 = jnp.where(live_f[:, None, None], lag.x[nodes_f], _FAR)
    H_f = hessians(slip_term, nodes_f, live_f, pts_f, w_f, c[top_f], n[top_f], pts0)
    return jnp.concatenate([nodes, nodes_f]), jnp.concatenate([H, H_f])


def _pair_gap(p, wr):
    # the surface gap of one pair from its end centroids (4, 3) and ``wr = (w, r_i + r_j)``
    return mollified_segment_distance(p[0], p[1], p[2], p[3]) - wr[1]


def _pair_barrier(p, wr, kappa, d_hat):
    """One element pair's barrier term ``kappa w b(g)`` [J] (`contact_energy`'s)."""
    return _weighted_barrier(_pair_gap(p, wr), wr[0], kappa, d_hat)


def midpoint_discrete_gradient(V, pa, pb):
    """Gonzalez's (1996) midpoint discrete gradient of the scalar ``V`` between the points
    ``pa`` and ``pb`` (any shape): ``g = dV(m) + (V(pb) - V(pa) - dV(m) . dp) dp / |dp|^2``,
    so that ``sum(g * (pb - pa)) = V(pb) - V(pa)`` exactly (``dV(m)`` where they coincide)."""
    dp = pb - pa
    gm = jax.grad(V)(0.5 * (pa + pb))
    dd = jnp.sum(dp * dp)
    moved = dd > 1e-28 * (1.0 + jnp.sum(pa * pa))
    corr = (V(pb) - V(pa) - jnp.sum(gm * dp)) / jnp.where(moved, dd, 1.0)
    return jnp.where(moved, gm + corr * dp, gm)


def _pairs_between(rod: Rod, contact: Contact, xa, xb):
    # the pairs that may touch at either of two states (the broad phase of the spheres each
    # element sweeps from one to the other): a pair outside it is beyond d_hat at both
    candidates = _swept_candidates(rod, contact, xa, xb)[0] if contact.sweeps(rod) else None
    return _contact_pairs(rod, contact, candidates=candidates)


def _pair_terms_between(rod: Rod, contact: Contact, xa, xb, nearest: bool = False):
    """The element pairs of `_pairs_between`, or (``nearest``) its `Contact.coupled_pairs`
    with the smallest gap at either state: ``(nodes (k, 4), live (k,), wr (k, 2), pa, pb
    (k, 4, 3))`` -- end nodes, whether checked (and, for the nearest, inside ``d_hat`` at
    either state), ``(w, r_i + r_j)`` and the end centroids at both states (far where not
    live)."""
    index = _pairs_between(rod, contact, xa, xb)
    i, j, on = (jnp.asarray(a) for a in index)
    ga, _ = _pair_gaps(rod, contact, xa, index)
    gb, w = _pair_gaps(rod, contact, xb, index)
    live = on
    if nearest:
        top, live = _nearest_of(rod, contact, jnp.minimum(ga, gb))
        i, j, w = i[top], j[top], w[top]
    nodes, wr, pa, pb = _pair_rows(rod, contact, i, j, w, live, xa, xb)
    return nodes, live, wr, pa, pb


def _pair_discrete_gradient_term(pa, pb, wr, kappa, d_hat):
    """One pair's `midpoint_discrete_gradient` (4, 3) from end centroids ``pa`` to ``pb``
    (4, 3), taken in its relative positions ``p_k - p_0``: the term does not change under a
    translation, and neither does this gradient, whose four forces then sum to zero (the
    pairs keep the total momentum, as the barrier's own gradient does)."""
    V = lambda q: _pair_barrier(jnp.concatenate([jnp.zeros((1, 3)), q]), wr, kappa, d_hat)
    gq = midpoint_discrete_gradient(V, pa[1:] - pa[0], pb[1:] - pb[0])
    return jnp.concatenate([-jnp.sum(gq, axis=0, keepdims=True), gq])


def pair_discrete_gradient(rod: Rod, contact: Contact, Xa: Directors, Xb: Directors):
    """The discrete gradient (N+1, 3) on the centroids [N] of the element pairs' barrier
    (self-contact, between rods) from state ``Xa`` to ``Xb`` (N+1, 3, 3): each pair's term
    by `midpoint_discrete_gradient` in its relative positions (its forces sum to zero), so
    that its work over the move is the change of the pairs' part of `contact_energy`, term
    by term (every pair inside ``d_hat`` at either state is in the list)."""
    _, d_hat, kappa, _ = contact.settings(rod)
    nodes, live, wr, pa, pb = _pair_terms_between(rod, contact, Xa[:, 0], Xb[:, 0])
    g = jax.vmap(_pair_discrete_gradient_term, in_axes=(0, 0, 0, None, None))(pa, pb, wr, kappa, d_hat)
    return jnp.zeros_like(Xa[:, 0]).at[nodes].add(jnp.where(live[:, None, None], g, 0.0))


def pair_discrete_gradient_jacobians(rod: Rod, contact: Contact, Xa: Directors, Xb: Directors):
    """``(nodes (k, 4), J (k, 12, 12))``: the Jacobians of `pair_discrete_gradient`'s terms
    in the end centroids at ``Xb`` [N/m] for the `Contact.coupled_pairs` pairs nearest at
    either state (zero for a pair beyond ``d_hat`` at both): the part of the energy-momentum
    step's tangent outside the block tridiagonal (not symmetric in general)."""
    _, d_hat, kappa, _ = contact.settings(rod)
    nodes, live, wr, pa, pb = _pair_terms_between(rod, contact, Xa[:, 0], Xb[:, 0], nearest=True)

    term = lambda b, a, w: _pair_discrete_gradient_term(a, b, w, kappa, d_hat)
    J = jax.vmap(jax.jacfwd(term))(pb, pa, wr).reshape(nodes.shape[0], 12, 12)
    return nodes, jnp.where(live[:, None, None], J, 0.0)


def _without_pairs(contact: Contact) -> Contact:
    return dataclasses.replace(contact, self_contact=False, between_rods=False)


def obstacle_hessians(rod: Rod, contact: Contact, X: Directors):
    """Hessians of the obstacles' barrier energy [J/m^2]: per node (N+1, 3, 3) (planes) and
    per element (N, 6, 6) in ``(x_I, x_{I+1})`` (spheres, cylinders): the terms it adds to
    the block-tridiagonal tangent (self-contact couples distant nodes and adds none here)."""
    x = X[:, 0]
    H_node = jnp.zeros((x.shape[0], 3, 3))
    H_elem = jnp.zeros((x.shape[0] - 1, 6, 6))
    for points, energy in obstacle_terms(rod, contact):
        p = local_points(x, points)
        h = jax.vmap(jax.hessian(energy))(p, jnp.arange(p.shape[0])).reshape(p.shape[0], 3 * points, 3 * points)
        if points == 1:
            H_node = H_node + h
        else:
            H_elem = H_elem + h
    return H_node, H_elem


def friction_forces(rod: Rod, contact: Contact | None, X: Directors, Xdot: Directors):
    """Smoothed Coulomb friction in dynamics: on each contact point the force
    ``-mu N f1(|v_t|) v_t / |v_t|`` (`slip_weight`, smoothing velocity ``eps_v``) against
    its tangential velocity ``v_t`` relative to the obstacle (at rest) or to the other
    element, with the normal force ``N`` of the barrier at ``X``, carried to the nodes by
    the point's weights.

    Returns:
        ``(f, rate)``: nodal forces (N+1, 3, 3) (on the centroids) [N] and the power they
        dissipate, ``-f . Xdot >= 0`` [W]; zeros without friction.
    """
    f = jnp.zeros_like(X)
    if contact is None or not contact.has_friction:
        return f, jnp.zeros((), X.dtype)
    _, d_hat, kappa, _ = contact.settings(rod)
    eps_v = contact.smoothing(rod)[1]
    x, v = X[:, 0], Xdot[:, 0]
    fx = jnp.zeros_like(x)

    point_force = lambda mu, c, n, N, vp: _pair_point_force(mu, c, n, N, vp, eps_v)

    for ob, (points, gap, w) in zip(contact.obstacles, _obstacle_gaps(rod, contact)):
        if ob.friction == 0:
            continue
        p = _obstacle_points(rod, x, points)
        c, n = jax.vmap(ob.frame)(p)
        g = jnp.where(w > 0, jax.vmap(gap)(p, jnp.arange(p.shape[0])), jnp.inf)
        N = _normal_forces(g, w, kappa, d_hat)
        fp = jax.vmap(point_force, in_axes=(None, 0, 0, 0, 0))(ob.friction, c, n, N, local_points(v, points))
        fx = fx.at[:fp.shape[0]].add(fp[:, 0])
        if points == 2:
            fx = fx.at[1:].add(fp[:, 1])
    if contact.pairs and contact.friction > 0:
        i, j, on = index = _contact_pairs(rod, contact, x)
        c, n = _pair_frames(_pair_points(x, i, j, on))
        g, w = _pair_gaps(rod, contact, x, index)
        vp = jnp.where(on[:, None, None], jnp.stack([v[i], v[i + 1], v[j], v[j + 1]], axis=1), 0.0)
        fp = jax.vmap(point_force, in_axes=(None, 0, 0, 0, 0))(contact.friction, c, n,
                                                              _normal_forces(g, w, kappa, d_hat), vp)
        for a, idx in enumerate((i, i + 1, j, j + 1)):
            fx = fx.at[idx].add(fp[:, a])
    f = f.at[:, 0].set(fx)
    return f, -jnp.sum(fx * v)


def feasible_fraction(rod: Rod, contact: Contact | None, x0: Float[Array, "nodes 3"],
                      x1: Float[Array, "nodes 3"]) -> Float[Array, ""]:
    """The largest ``alpha`` in (0, 1] that conservative advancement certifies for the move
    ``x0 -> x0 + alpha (x1 - x0)`` of the centroids: every gap stays above ``1 - SAFETY`` of
    its start (1 without `contact`; 0 if ``x0`` is already infeasible).

    A plane's gap is linear along the move (exact); an element's distance from a sphere or
    cylinder, and two elements' distance, change at most by the largest motion of their end
    points, so each advancement by ``SAFETY x gap / bound`` is safe; it is repeated from the
    point reached (up to `ADVANCE_ITERATIONS` times, until it stalls) to approach the time
    of impact.  With the swept broad phase the element pairs are those whose spheres swept
    by the move overlap; where they overflow the list the move is halved until they fit
    (0 if even the state ``x0`` overflows it: `neighbour_overflow`).
    """
    if contact is None:
        return jnp.ones(())
    dx = x1 - x0
    real = ~rod.reference.elements.inert
    pair_index, part = None, jnp.ones(())
    if contact.sweeps(rod):
        def halve(c):
            part, k, _, _ = c
            return (0.5 * part, k + 1) + _swept_candidates(rod, contact, x0, x0 + 0.5 * part * dx)

        # the candidates of the part of the move that fits, carried out of the loop
        part, _, candidates, overflow = jax.lax.while_loop(
            lambda c: c[3] & (c[1] < SWEEP_HALVINGS), halve,
            (jnp.ones(()), jnp.zeros((), jnp.int32)) + _swept_candidates(rod, contact, x0, x1))
        part = jnp.where(overflow, 0.0, part)
        dx = part * dx
        pair_index = _contact_pairs(rod, contact, candidates=candidates)
    elif contact.pairs:
        pair_index = _contact_pairs(rod, contact)
    move = jnp.linalg.norm(dx, axis=-1)
    elem_move = jnp.where(real, jnp.maximum(move[:-1], move[1:]), 0.0)

    def allowed(t):
        # the fraction of the remaining move (1 - t) each gap allows from x0 + t dx
        x = x0 + t * dx
        gaps = contact_gaps(rod, contact, x, exact=True, pairs=pair_index)
        frac = jnp.ones(())
        for ob, (g, _) in zip(contact.obstacles, gaps.obstacle):
            if isinstance(ob, Plane):
                rate = -(dx @ ob.normal)
            else:
                rate = elem_move
            frac = jnp.minimum(frac, jnp.min(jnp.where((rate > 0) & jnp.isfinite(g), SAFETY * g / jnp.where(rate > 0, rate, 1.0), jnp.inf)))
        if gaps.pairs:
            i, j, on = pair_index
            rate = elem_move[i] + elem_move[j]
            g = gaps.pairs[0]
            frac = jnp.minimum(frac, jnp.min(jnp.where(on & (rate > 0), SAFETY * g / jnp.where(rate > 0, rate, 1.0), jnp.inf)))
        return frac

    def advance(c):
        t, _, k = c
        dt = jnp.maximum(allowed(t), 0.0)
        return jnp.minimum(1.0, t + dt), dt, k + 1

    def going(c):
        t, dt, k = c
        # sliding along a contact advances by ~SAFETY gap / bound per iteration: go on
        # until the move is certified whole, the advancement stalls, or the cap
        return (t < 1.0) & (dt > STALL * jnp.maximum(t, 1e-3)) & (k < ADVANCE_ITERATIONS)

    zero = jnp.zeros(())
    t, _, _ = jax.lax.while_loop(going, advance, (zero, jnp.ones(()), jnp.zeros((), jnp.int32)))
    # each advancement keeps (1 - SAFETY) of the gap it starts from; a move certified to 1
    # is taken whole
    return part * jnp.where(t >= 1.0, 1.0, SAFETY * t)


class ContactReport(eqx.Module):
    """The contact state of an equilibrium or a saved state.

    Attributes:
        min_gap: smallest surface gap over all checked pairs and obstacles [m] (exact
            distances; ``inf`` where nothing is checked).
        active_contacts: gaps inside ``d_hat`` (nodes, elements, pairs).
        contact_force: (3,) vector sum of the obstacles' forces on the rod [N].
        rod_contact_force: sum of the magnitudes of the self-contact normal forces [N].
        active_pairs: element pairs (self-contact, between rods) inside ``d_hat``, by the
            gap the barrier sees: keep `Contact.coupled_pairs` at least this
            (`coupling_overflow`).
    """

    min_gap: Float[Array, ""]
    active_contacts: jax.Array
    contact_force: Float[Array, "3"]
    rod_contact_force: Float[Array, ""]
    active_pairs: jax.Array

    def to_json(self) -> dict:
        gap = float(self.min_gap)
        return {"min_gap": gap if np.isfinite(gap) else None, "active_contacts": int(self.active_contacts),
                "contact_force": np.asarray(self.contact_force).tolist(),
                "rod_contact_force": float(self.rod_contact_force) + 0.0,  # (no "-0.0")
                "active_pairs": int(self.active_pairs)}


@eqx.filter_jit
def contact_report(rod: Rod, contact: Contact, X: Directors, start: Directors | None = None) -> ContactReport:
    """`ContactReport` of a state ``X`` (N+1, 3, 3) of `rod` under `contact`; with friction,
    ``start`` (the state its quasi-static increment started from: `solve_load_history`)
    adds the obstacles' friction to `contact_force` (without it: the normal forces only)."""
    _, d_hat, kappa, _ = contact.settings(rod)
    if start is not None and contact.has_friction and contact.lag is None:
        contact = dataclasses.replace(contact, lag=friction_lag(rod, contact, start, X))
    x = X[:, 0]
    gaps = contact_gaps(rod, contact, x, exact=True)
    all_gaps = [g for g, _ in gaps.obstacle] + ([gaps.pairs[0]] if gaps.pairs else [])
    min_gap = jnp.min(jnp.concatenate([jnp.full(1, jnp.inf)] + all_gaps))
    active = sum((jnp.sum(g < d_hat) for g in all_gaps), jnp.zeros((), jnp.int32))
    obstacles_only = _without_pairs(contact)
    # the obstacles' force on the rod is minus the gradient of their barrier energy
    force = -jnp.sum(jax.grad(lambda y: contact_energy(rod, obstacles_only, X.at[:, 0].set(y)))(x), axis=0)
    rod_force, pairs = jnp.zeros(()), jnp.zeros((), jnp.int32)
    if gaps.pairs:
        # each pair's normal force: the derivative of its barrier term in its (mollified) gap
        g, w = contact_gaps(rod, contact, x).pairs
        rod_force = jnp.sum(_normal_forces(g, w, kappa, d_hat))
        pairs = jnp.sum(g < d_hat).astype(jnp.int32)
    return ContactReport(min_gap=min_gap, active_contacts=active, contact_force=force, rod_contact_force=rod_force,
                         active_pairs=pairs)


def check_feasible(rod: Rod, contact: Contact | None, X: Directors, what: str = "the initial state") -> None:
    """Raise `ValueError` if a concrete state ``X`` has a gap <= 0 (an obstacle overlapping
    the rod, or the rod interpenetrating itself), or more element pairs may touch than the
    broad phase keeps (`neighbour_overflow`)."""
    if contact is None:
        return
    overflow = concrete(neighbour_overflow(rod, contact, jnp.asarray(X)))
    if overflow is not None and bool(overflow):
        raise ValueError(f"contact neighbours={contact.neighbours} is too few for {what}: more element pairs may "
                         "touch per element than the broad phase keeps; raise Contact.neighbours (two strands "
                         f"side by side need {contact.suggested_neighbours(rod)}: Contact.suggested_neighbours)")
    gaps = contact_gaps(rod, contact, jnp.asarray(X)[:, 0], exact=True)
    for k, (ob, (g, _)) in enumerate(zip(contact.obstacles, gaps.obstacle)):
        v = concrete(g)
        if v is not None and np.min(v) <= 0:
            kind = type(ob).__name__.lower()
            raise ValueError(f"obstacles[{k}] ({kind}) overlaps {what}: its smallest gap is {float(np.min(v))!r} m "
                             f"(node or element {int(np.argmin(v))})")
    if gaps.pairs:
        v = concrete(gaps.pairs[0])
        if v is not None and np.min(v) <= 0:
            i, j, _ = _contact_pairs(rod, contact, jnp.asarray(X)[:, 0])
            p = int(np.argmin(v))
            raise ValueError(f"elements {int(i[p])} and {int(j[p])} interpenetrate in {what} (self-contact or "
                             f"contact between rods): their gap is {float(v[p])!r} m")
