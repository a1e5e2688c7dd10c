"""Contact geometry: distances between element segments and obstacles, and the IPC barrier.

Each element is the segment between its two end centroids ``d0*`` with a tube of radius
`contact_radius` around it, so the surface gap of two elements is the distance of their
segments less the two radii.  The distances here are pure functions of the end points,
vmapped by the callers over pairs; the barrier turns a gap into an energy density.

The exact segment-segment distance is C^1 wherever its closest points are unique, which
fails only for parallel segments whose projections overlap: there the closest points slide
along the overlap and the distance has a kink in the relative angle (two ropes lying along
each other).  `mollified_segment_distance` blends it, for nearly parallel segments, with
the distance of the parallel pair (perpendicular separation and axial gap of the two
intervals), which equals the exact distance at parallel and is smooth through it.  The blend
weight is IPC's mollifier ``m(x) = 2 x/eps - x^2/eps^2`` (x < eps, else 1) of
``x = |e_p x e_q|^2 / (|e_p|^2 |e_q|^2)``, the squared sine of their angle, so that away from
``x = PARALLEL_EPS`` it is the exact distance and it is C^1 everywhere.
"""

import math

import jax
import jax.numpy as jnp

from .._misc.arrays import as_float, namespace

# sin^2 of the angle below which two segments count as nearly parallel (angle < 1e-4 rad):
# inside, the mollified and the exact distance differ by at most ~ angle x segment length
PARALLEL_EPS = 1e-8


def barrier(gap, d_hat):
    """IPC's log barrier ``b(g) = -(g - d_hat)^2 ln(g / d_hat)`` for ``0 < g < d_hat``, zero
    beyond ``d_hat`` and ``+inf`` at ``g <= 0`` [m^2].

    C^2 at ``g = d_hat`` (``b = b' = b'' = 0`` there), infinite at zero gap: an energy
    ``kappa b(g)`` keeps every state of finite energy free of interpenetration.
    """
    active = (gap > 0) & (gap < d_hat)
    g = jnp.where(active, gap, 0.5 * d_hat)  # keeps the unused branch's derivative finite
    b = jnp.where(active, -((g - d_hat) ** 2) * jnp.log(g / d_hat), 0.0)
    return jnp.where(gap <= 0, jnp.inf, b)


def point_segment_distance(x, a, b):
    """Distance [m] of the point ``x`` (3,) from the segment ``[a, b]`` (C^1 in all three
    away from zero distance: the closest point is unique)."""
    return _norm(x - a - point_segment_parameter(x, a, b) * (b - a))


def _norm(v):
    # |v| with a finite derivative at v = 0 (never reached at a positive gap)
    sq = jnp.dot(v, v)
    safe = sq > 0
    return jnp.where(safe, jnp.sqrt(jnp.where(safe, sq, 1.0)), 0.0)


def _crossing(d1, d2):
    # whether segments along d1, d2 are not parallel (their closest points are unique)
    a, e, b = jnp.dot(d1, d1), jnp.dot(d2, d2), jnp.dot(d1, d2)
    return a * e - b * b > 1e-14 * a * e


def segment_distance(p0, p1, q0, q1):
    """Exact smallest distance [m] between the segments ``[p0, p1]`` and ``[q0, q1]`` (3,):
    the minimum of ``|p(s) - q(t)|`` over the unit square, by clamped closest points
    (Ericson, Real-Time Collision Detection, 5.1.9); for parallel segments, where the
    minimiser need not be unique, the least of the four end-point distances (one of the
    minimisers is an end point)."""
    d1, d2 = p1 - p0, q1 - q0
    general = _crossing(d1, d2)
    s, t = segment_closest_parameters(p0, p1, q0, q1)
    crossing = _norm(p0 + s * d1 - q0 - t * d2)
    ends = jnp.min(jnp.stack([point_segment_distance(p0, q0, q1), point_segment_distance(p1, q0, q1),
                              point_segment_distance(q0, p0, p1), point_segment_distance(q1, p0, p1)]))
    return jnp.where(general, crossing, ends)


def _mollifier(x, eps):
    """IPC's C^1 step: 0 at x = 0, 1 (with zero slope) from x = eps on."""
    return jnp.where(x < eps, (2.0 - x / eps) * x / eps, 1.0)


def _parallel_distance(p0, p1, q0, q1):
    """Distance of the two segments taken as parallel to their mean direction ``u``: the
    separation of their midpoints normal to ``u`` and the gap between their intervals along
    it (``sqrt(perp^2 + relu(|axial| - (l_p + l_q)/2)^2)``; equal to `segment_distance` for
    parallel segments, smooth in the end points)."""
    ep, eq = p1 - p0, q1 - q0
    eq = jnp.where(jnp.dot(ep, eq) < 0, -eq, eq)  # the same sense (nearly parallel: no flip nearby)
    u = ep / _norm(ep) + eq / _norm(eq)
    u = u / _norm(u)
    r = 0.5 * (q0 + q1) - 0.5 * (p0 + p1)
    axial = jnp.dot(r, u)
    perp = r - axial * u
    half = 0.5 * (jnp.abs(jnp.dot(ep, u)) + jnp.abs(jnp.dot(eq, u)))
    gap = jnp.maximum(jnp.abs(axial) - half, 0.0)
    return jnp.sqrt(jnp.dot(perp, perp) + gap**2)


def mollified_segment_distance(p0, p1, q0, q1, eps=PARALLEL_EPS):
    """`segment_distance`, made C^1 through parallel configurations (module docstring):
    equal to it where the squared sine of the segments' angle is at least `eps`."""
    ep, eq = p1 - p0, q1 - q0
    c = jnp.cross(ep, eq)
    x = jnp.dot(c, c) / (jnp.dot(ep, ep) * jnp.dot(eq, eq))
    m = _mollifier(x, eps)
    exact = segment_distance(p0, p1, q0, q1)
    near = x < eps
    parallel = _parallel_distance(p0, p1, q0, q1)
    return jnp.where(near, m * exact + (1.0 - m) * parallel, exact)


def line_segment_distance(point, axis, a, b, eps=PARALLEL_EPS):
    """Distance [m] of the segment ``[a, b]`` from the infinite line through `point` along
    the unit vector `axis`, C^1 through a segment parallel to the line (the same mollifier:
    there every point of the segment is equally far)."""
    perp = lambda v: v - jnp.dot(v, axis) * axis
    pa, pe = perp(a - point), perp(b - a)
    x = jnp.dot(pe, pe) / jnp.dot(b - a, b - a)  # sin^2 of the angle between segment and axis
    exact = _norm(pa + line_segment_parameter(point, axis, a, b) * pe)
    parallel = _norm(pa + 0.5 * pe)
    m = _mollifier(x, eps)
    return jnp.where(x < eps, m * exact + (1.0 - m) * parallel, exact)


# golden-section iterations of `finite_cylinder_segment_distance`'s minimiser along a
# segment: the bracket shrinks by 0.618 each, to 1e-13 of the segment after 64
GOLDEN_ITERATIONS = 64


def finite_cylinder_point_distance(x, center, axis, radius, half_length):
    """Signed distance [m] of the point ``x`` (3,) from the solid cylinder of `radius`
    about `axis` (unit) through `center`, closed by flat ends at ``+-half_length`` along
    it: outside, ``sqrt(relu(rho - R)^2 + relu(|z| - h)^2)`` with ``rho, z`` the point's
    radial and axial coordinates; inside, ``max(rho - R, |z| - h) < 0``.  Convex in ``x``
    (a convex solid's signed distance), C^1 outside."""
    r = x - center
    z = jnp.dot(r, axis)
    dr, dz = _norm(r - z * axis) - radius, jnp.abs(z) - half_length
    out = (dr > 0) | (dz > 0)
    both = (dr > 0) & (dz > 0)
    # one form per region, so each branch's derivative is that of a smooth function
    rim = jnp.sqrt(jnp.where(both, dr**2 + dz**2, 1.0))
    outside = jnp.where(both, rim, jnp.maximum(dr, dz))
    return jnp.where(out, outside, jnp.maximum(dr, dz))


def finite_cylinder_closest_point(x, center, axis, radius, half_length):
    """The point of the finite cylinder's surface nearest to ``x`` (3,) outside it: the
    axial coordinate clamped to the ends, the radial one to the radius."""
    r = x - center
    z = jnp.dot(r, axis)
    radial = r - z * axis
    rho = _norm(radial)
    radial = jnp.where(rho > radius, radial * (radius / jnp.where(rho > radius, rho, 1.0)), radial)
    return center + jnp.clip(z, -half_length, half_length) * axis + radial


def _convex_minimiser(f):
    """The minimiser in [0, 1] of a convex ``f`` by golden-section search (not
    differentiated; for a flat ``f`` any point of the flat set)."""
    shrink = 0.5 * (math.sqrt(5.0) - 1.0)

    def narrow(_, bracket):
        lo, hi = bracket
        x1, x2 = hi - shrink * (hi - lo), lo + shrink * (hi - lo)
        left = f(x1) <= f(x2)
        return jnp.where(left, lo, x1), jnp.where(left, x2, hi)

    lo, hi = jax.lax.fori_loop(0, GOLDEN_ITERATIONS, narrow, (jnp.zeros(()), jnp.ones(())))
    return 0.5 * (lo + hi)


def _finite_cylinder_parts(center, axis, radius, half_length, a, b, eps):
    """``(distance, s)`` of `finite_cylinder_segment_distance` and the parameter of the
    segment's contact point."""
    e = b - a
    sd = lambda s, a=a, e=e: finite_cylinder_point_distance(a + s * e, center, axis, radius, half_length)
    a0, e0 = jax.lax.stop_gradient(a), jax.lax.stop_gradient(e)
    s_star = jax.lax.stop_gradient(_convex_minimiser(lambda s: sd(s, a0, e0)))
    # where the segment's distance from the axis line is least at a point beside the
    # mantle, the distance is the line's (`line_segment_distance`, mollified through a
    # segment parallel to the axis): there ``sd = rho - R`` and ``sd >= rho - R`` everywhere
    s_line = jax.lax.stop_gradient(line_segment_parameter(center, axis, a0, a0 + e0))
    p_line = a0 + s_line * e0 - center
    z_line = jnp.dot(p_line, axis)
    beside = (jnp.abs(z_line) <= half_length) & (_norm(p_line - z_line * axis) >= radius)
    mantle = line_segment_distance(center, axis, a, b, eps) - radius
    # where the least height over the end face on the nearer side is at an end point above
    # the face, the distance is that height (``sd >= sigma z - h`` everywhere), mollified
    # with the midpoint's for a segment (nearly) parallel to the face, both ends above it
    za, zb = jnp.dot(a - center, axis), jnp.dot(b - center, axis)
    sigma = jax.lax.stop_gradient(jnp.where(jnp.dot(a0 + s_star * e0 - center, axis) >= 0, 1.0, -1.0))
    lower = sigma * za <= sigma * zb
    radial = lambda p: _norm(p - center - jnp.dot(p - center, axis) * axis)
    over = jax.lax.stop_gradient(jnp.stack([radial(a) <= radius, radial(b) <= radius]))
    end_over = jnp.where(lower, over[0], over[1])
    exact_face = jnp.minimum(sigma * za, sigma * zb) - half_length
    x = jnp.dot(e, axis) ** 2 / jnp.dot(e, e)  # sin^2 of the segment's angle with the face
    m = _mollifier(x, eps)
    flat = (x < eps) & over[0] & over[1]
    face = jnp.where(flat, m * exact_face + (1.0 - m) * (0.5 * sigma * (za + zb) - half_length), exact_face)
    on_face = end_over & (jnp.minimum(sigma * za, sigma * zb) >= half_length)
    # elsewhere (the minimiser by a rim, or the segment inside): the signed distance at one
    # Newton step in s from the minimiser, whose derivative is the implicit function's, so
    # the distance's gradient and Hessian are exact (clamped: an end point stays there)
    # (only outside: inside, the signed distance has kinks and the minimiser is a state
    # of infinite barrier energy anyway)
    f_s, f_ss = jax.grad(sd)(s_star), jax.grad(jax.grad(sd))(s_star)
    curved = (f_ss > 1e-12 * jnp.dot(e0, e0) / jnp.maximum(radius, half_length)) & (sd(s_star) > 0)
    step = jnp.where(curved, f_s / jnp.where(curved, f_ss, 1.0), 0.0)
    s_ref = jnp.clip(s_star - step, 0.0, 1.0)
    rim = sd(s_ref)
    s_face = jnp.where(flat, 0.5, jnp.where(lower, 0.0, 1.0))
    d = jnp.where(beside, mantle, jnp.where(on_face, face, rim))
    s = jnp.where(beside, s_line, jnp.where(on_face, s_face, s_star))
    return d, jax.lax.stop_gradient(s)


def finite_cylinder_segment_distance(center, axis, radius, half_length, a, b, eps=PARALLEL_EPS):
    """Signed distance [m] of the segment ``[a, b]`` from the solid finite cylinder of
    `finite_cylinder_point_distance`: ``min_s sd(a + s (b - a))``, a convex minimisation
    solved by golden-section search.  Beside the mantle it is `line_segment_distance`
    less the radius and over an end face the least height of the end points (both exact,
    and mollified for a segment parallel to the axis or to the face); by a rim, the signed
    distance at the minimiser, refined by one Newton step in the parameter so that its
    gradient and Hessian are exact.  C^1 wherever the nearest point is unique; not
    mollified: a segment lying flat across a face's rim (a kink in its tilt)."""
    return _finite_cylinder_parts(center, axis, radius, half_length, a, b, eps)[0]


def finite_cylinder_segment_parameter(center, axis, radius, half_length, a, b):
    """Parameter ``s`` in [0, 1] of the point of ``[a, b]`` nearest to the finite cylinder
    (0.5 for a segment parallel to the axis beside the mantle, or to a face above it)."""
    return _finite_cylinder_parts(center, axis, radius, half_length, a, b, PARALLEL_EPS)[1]


def contact_radius(section) -> jax.Array:
    """The radius [m] of the tube that stands for a section in contact: ``r`` for a circle,
    the larger semi-axis for an ellipse, half the larger extent ``max(H, W)/2`` for a
    rectangle or a general section.

    For a rectangle this is exact where faces meet (contact in the plane of ``d1*`` or
    ``d2*``: the paper's planar problems, cosseratbench's ropes) and lets a corner-on contact
    overlap by at most ``(sqrt(2) - 1) max(H, W)/2``; give `Contact`'s ``radius`` (e.g. the
    circumscribed ``sqrt(H^2 + W^2)/2``) for a strictly conservative tube.
    """
    xp = namespace(section.height, section.width)  # NumPy for a concrete section: no compilation
    return 0.5 * xp.maximum(as_float(xp, section.height), as_float(xp, section.width))


def segment_closest_parameters(p0, p1, q0, q1):
    """Parameters ``(s, t)`` in [0, 1] of closest points ``p0 + s (p1 - p0)`` and
    ``q0 + t (q1 - q0)`` of two segments (`segment_distance`'s clamped minimiser; for
    parallel segments the middle of their overlap, or the nearest ends).  Piecewise smooth;
    `segment_distance` differentiates it where the segments are not parallel."""
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a, e, f = jnp.dot(d1, d1), jnp.dot(d2, d2), jnp.dot(d2, r)
    b, c = jnp.dot(d1, d2), jnp.dot(d1, r)
    den = a * e - b * b
    general = _crossing(d1, d2)
    # parallel: the projection of q's midpoint onto p, clamped (the middle of an overlap)
    s_par = jnp.clip(jnp.dot(0.5 * (q0 + q1) - p0, d1) / a, 0.0, 1.0)
    s = jnp.where(general, jnp.clip((b * f - c * e) / jnp.where(general, den, 1.0), 0.0, 1.0), s_par)
    t = (b * s + f) / e
    # t outside [0, 1]: clamp it and recompute s for that end
    t_c = jnp.clip(t, 0.0, 1.0)
    s = jnp.where(t == t_c, s, jnp.clip((b * t_c - c) / a, 0.0, 1.0))
    return s, t_c


def point_segment_parameter(x, a, b):
    """Parameter ``s`` in [0, 1] of the point of ``[a, b]`` closest to ``x``."""
    e = b - a
    return jnp.clip(jnp.dot(x - a, e) / jnp.dot(e, e), 0.0, 1.0)


def line_segment_parameter(point, axis, a, b):
    """Parameter ``s`` in [0, 1] of the point of ``[a, b]`` closest to the line through
    `point` along the unit `axis` (0.5 for a segment parallel to it)."""
    perp = lambda v: v - jnp.dot(v, axis) * axis
    pa, pe = perp(a - point), perp(b - a)
    pp = jnp.dot(pe, pe)
    general = pp > 1e-14 * jnp.dot(b - a, b - a)
    return jnp.where(general, jnp.clip(-jnp.dot(pa, pe) / jnp.where(general, pp, 1.0), 0.0, 1.0), 0.5)


def slip_potential(slip_sq, eps):
    """IPC's smoothed Coulomb dissipation ``f0(y)`` of a tangential slip ``y`` [m], from
    ``y^2`` (`slip_sq`): ``y^2/eps - y^3/(3 eps^2) + eps/3`` below ``eps``, ``y`` above.
    C^2 in the slip vector, also at zero slip (``f0'' = 2/eps``: a stick spring), with
    ``f0' = f1`` (`slip_weight`), so ``mu N f0`` exerts at most ``mu N``."""
    small = slip_sq < eps**2
    y2 = jnp.where(small, slip_sq, eps**2)
    # y^3 = (y^2)^(3/2), whose Hessian at 0 is 0: the safe branch keeps it finite there
    pos = y2 > 0
    y3 = jnp.where(pos, jnp.where(pos, y2, 1.0) ** 1.5, 0.0)
    inner = y2 / eps - y3 / (3.0 * eps**2) + eps / 3.0
    big = jnp.where(small, eps**2, slip_sq)
    return jnp.where(small, inner, jnp.sqrt(big))


def slip_weight(slip_sq, eps):
    """``f1(y) / y`` of a slip (or slip velocity) ``y`` from ``y^2``: the factor that turns a
    tangential velocity ``v`` into the smoothed Coulomb force ``-mu N f1(|v|) v / |v|``
    (``f1(y) = 2 y/eps - y^2/eps^2`` below ``eps``, 1 above): ``2/eps - y/eps^2`` or ``1/y``,
    finite and continuous at ``y = 0``."""
    small = slip_sq < eps**2
    y2 = jnp.where(small, slip_sq, eps**2)
    # (the force y v/eps^2 has zero derivative at v = 0: the safe branch keeps it so)
    pos = y2 > 0
    y = jnp.where(pos, jnp.sqrt(jnp.where(pos, y2, 1.0)), 0.0)
    return jnp.where(small, 2.0 / eps - y / eps**2, 1.0 / jnp.sqrt(jnp.where(small, eps**2, slip_sq)))


def sweep_and_prune(centers, radii, window: int, skip=None):
    """Candidate pairs of spheres that may overlap, by sweep and prune along one axis.

    The spheres' shadows ``[c - r, c + r]`` on the axis of the centres' largest spread are
    sorted by their lower ends; a sphere's candidates are the next `window` in that order
    whose shadows overlap its own and whose spheres overlap (``|c_e - c_f| <= r_e + r_f``).
    Two overlapping spheres always have overlapping shadows, and the shadows that overlap a
    given one's from above are a contiguous run of the sorted order, so the pairs are all
    the overlapping pairs unless a run is longer than `window`: ``overflow`` says so.
    O(n log n) (the sort) plus O(n window); static shapes, so it jits and rebuilds per call.

    Arguments:
        centers: (n, 3) sphere centres [m].
        radii: (n,) sphere radii [m].
        window: candidates kept per sphere (static; at most ``n - 1`` are used).
        skip: optional (n,) bool, spheres that take part in no pair.

    Returns:
        ``(i, j, maybe, overflow)``: sphere indices (n w,) with ``i < j`` where ``maybe``,
        whether the pair's spheres overlap (n w,), and whether some sphere had more
        overlapping shadows above it than `window` ('' , bool).
    """
    n = centers.shape[0]
    w = max(1, min(int(window), n - 1))
    axis = jnp.argmax(jnp.max(centers, axis=0) - jnp.min(centers, axis=0))
    c = jnp.take(centers, axis, axis=1)
    lo, hi = c - radii, c + radii
    if skip is not None:
        # skipped spheres sort last and overlap nothing (lo > hi)
        lo, hi = jnp.where(skip, jnp.inf, lo), jnp.where(skip, -jnp.inf, hi)
    order = jnp.argsort(lo)
    lo_s, hi_s = lo[order], hi[order]
    rank = jnp.arange(n)
    partner = rank[:, None] + jnp.arange(1, w + 1)[None, :]
    inside = partner < n
    partner = jnp.minimum(partner, n - 1)
    e = jnp.broadcast_to(order[:, None], partner.shape)
    f = order[partner]
    gap = jnp.linalg.norm(centers[e] - centers[f], axis=-1)
    maybe = inside & (lo_s[partner] <= hi_s[:, None]) & (gap <= radii[e] + radii[f])
    beyond = rank + w
    overflow = jnp.any((beyond < n) & (lo_s[jnp.minimum(beyond, n - 1)] <= hi_s))
    return jnp.minimum(e, f).reshape(-1), jnp.maximum(e, f).reshape(-1), maybe.reshape(-1), overflow
