"""Contact geometry and barrier (issue 28): distances against independent formulas, the
mollifier's smoothness through parallel segments, the barrier's derivatives against finite
differences, and conservative advancement never crossing a gap."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import cosserat_jax as cj
from cosserat_jax._contact import Contact, Cylinder, Plane, Sphere, contact_gaps, feasible_fraction
from cosserat_jax._model.contact import (PARALLEL_EPS, barrier, finite_cylinder_segment_distance,
                                         line_segment_distance, mollified_segment_distance,
                                         point_segment_distance, segment_distance)


def _point_segment(x, a, b):
    t = np.clip(np.dot(x - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0)
    return np.linalg.norm(x - a - t * (b - a))


def _segment_segment_oracle(p0, p1, q0, q1):
    """The minimum of a convex quadratic over the unit square: at the unconstrained
    minimiser when it lies inside, else on an edge, i.e. an end point against the other
    segment (four point-segment distances)."""
    cands = [_point_segment(p0, q0, q1), _point_segment(p1, q0, q1),
             _point_segment(q0, p0, p1), _point_segment(q1, p0, p1)]
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    A = np.array([[d1 @ d1, -d1 @ d2], [-d1 @ d2, d2 @ d2]])
    if abs(np.linalg.det(A)) > 1e-12 * (d1 @ d1) * (d2 @ d2):
        s, t = np.linalg.solve(A, [-d1 @ r, d2 @ r])
        if 0 <= s <= 1 and 0 <= t <= 1:
            cands.append(np.linalg.norm(p0 + s * d1 - q0 - t * d2))
    return min(cands)


def test_segment_distance_equals_the_candidate_minimum():
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(400, 4, 3))
    # include touching-end and T configurations
    pts[:50, 2] = pts[:50, 0] + 0.3 * rng.normal(size=(50, 3))
    ours = np.asarray(jax.vmap(segment_distance)(*(jnp.asarray(pts[:, k]) for k in range(4))))
    oracle = np.array([_segment_segment_oracle(*p) for p in pts])
    # both are closed forms in float64: round-off of O(1) coordinates
    np.testing.assert_allclose(ours, oracle, rtol=0, atol=1e-12)
    # the mollified distance is the exact one wherever the segments are not nearly parallel
    moll = np.asarray(jax.vmap(mollified_segment_distance)(*(jnp.asarray(pts[:, k]) for k in range(4))))
    e1, e2 = pts[:, 1] - pts[:, 0], pts[:, 3] - pts[:, 2]
    sin2 = np.sum(np.cross(e1, e2) ** 2, -1) / (np.sum(e1**2, -1) * np.sum(e2**2, -1))
    away = sin2 > PARALLEL_EPS
    assert away.sum() > 390
    np.testing.assert_allclose(moll[away], oracle[away], rtol=0, atol=1e-12)


def test_parallel_segments_exact_and_point_and_line_distances():
    # parallel, overlapping: the perpendicular separation; collinear, apart: the end gap
    p0, p1 = jnp.array([0.0, 0, 0]), jnp.array([1.0, 0, 0])
    for q0, q1, d in (([0.3, 0.2, 0], [1.5, 0.2, 0], 0.2), ([2.0, 0, 0], [3.0, 0, 0], 1.0),
                      ([1.5, 0.0, 0.4], [2.5, 0.0, 0.4], np.hypot(0.5, 0.4))):
        q0, q1 = jnp.array(q0), jnp.array(q1)
        assert float(segment_distance(p0, p1, q0, q1)) == pytest.approx(d, abs=1e-15)
        assert float(mollified_segment_distance(p0, p1, q0, q1)) == pytest.approx(d, abs=1e-15)
    rng = np.random.default_rng(1)
    for x, a, b in rng.normal(size=(50, 3, 3)):
        assert float(point_segment_distance(jnp.array(x), jnp.array(a), jnp.array(b))) == pytest.approx(
            _point_segment(x, a, b), abs=1e-13)
    # line-segment against a long segment on the line (the line's distance is the limit)
    for pt, ax, a, b in rng.normal(size=(50, 4, 3)):
        ax = ax / np.linalg.norm(ax)
        far = _segment_segment_oracle(pt - 1e4 * ax, pt + 1e4 * ax, a, b)
        assert float(line_segment_distance(jnp.array(pt), jnp.array(ax), jnp.array(a), jnp.array(b))) == \
            pytest.approx(far, abs=1e-9)


def _rotated_pair(phi):
    """Two unit segments 0.2 apart, overlapping by half, the second turned by phi about
    the axis normal to both: parallel at phi = 0, where the exact distance has a kink."""
    c, s = jnp.cos(phi), jnp.sin(phi)
    p0, p1 = jnp.array([0.0, 0, 0]), jnp.array([1.0, 0, 0])
    mid = jnp.array([1.0, 0.2, 0])
    half = 0.5 * jnp.array([c, s, 0.0])
    return p0, p1, mid - half, mid + half


def test_mollified_distance_is_c1_through_parallel_where_the_exact_one_is_not():
    exact = jax.grad(lambda f: segment_distance(*_rotated_pair(f)))
    moll = jax.grad(lambda f: mollified_segment_distance(*_rotated_pair(f)))
    band = float(np.sqrt(PARALLEL_EPS))  # the nearly parallel band: |phi| < ~1e-4 rad
    for ratio in (1e-1, 1e-2, 1e-3):
        delta = ratio * band
        jump_exact = float(exact(delta) - exact(-delta))
        jump_moll = float(moll(delta) - moll(-delta))
        # the exact distance's slope jumps by 0.5 (the end of the overlap, half a unit from
        # the turn's centre, approaches on one side only), however small delta is
        assert abs(jump_exact) == pytest.approx(0.5, rel=1e-2)
        # the mollified slope is continuous: the kink is spread over the band, so its jump
        # falls like (delta / band)^2 (the mollifier ~ 2 x / eps with x ~ phi^2)
        assert abs(jump_moll) < 4 * ratio**2
    # and its derivative is continuous at the band's edge sin^2 = PARALLEL_EPS as well
    edge = float(np.arcsin(np.sqrt(PARALLEL_EPS)))
    g_in, g_out = float(moll(edge * (1 - 1e-7))), float(moll(edge * (1 + 1e-7)))
    assert abs(g_in - g_out) < 1e-4
    # the full gradient (12 coordinates) is finite at exactly parallel segments
    g = jax.grad(lambda q: mollified_segment_distance(q[0], q[1], q[2], q[3]))(jnp.stack(_rotated_pair(0.0)))
    assert bool(jnp.all(jnp.isfinite(g)))


# a finite cylinder off the origin with a skew axis (radius 0.5, half-length 0.8)
_CYL = (np.array([0.1, -0.2, 0.3]), np.array([1.0, 2.0, 2.0]) / 3.0, 0.5, 0.8)


def _cylinder_oracle(a, b):
    """The least signed distance of ``[a, b]`` from the solid `_CYL`, written apart from the
    library: the point distance in closed form (radial and axial excess), sampled along
    the segment and refined by ternary search around the best sample (a convex function
    of the parameter), with the region of the minimiser: rim, face, mantle or inside."""
    c, ax, R, h = _CYL

    def parts(t):
        r = a + np.multiply.outer(t, b - a) - c
        z = r @ ax
        return np.linalg.norm(r - z[..., None] * ax, axis=-1) - R, np.abs(z) - h

    def sd(t):
        dr, dz = parts(np.asarray(t, float))
        out = (dr > 0) | (dz > 0)
        return np.where(out, np.hypot(np.maximum(dr, 0), np.maximum(dz, 0)), np.maximum(dr, dz))

    ts = np.linspace(0, 1, 2001)
    k = int(np.argmin(sd(ts)))
    lo, hi = ts[max(k - 1, 0)], ts[min(k + 1, ts.size - 1)]
    for _ in range(80):
        m1, m2 = lo + (hi - lo) / 3, hi - (hi - lo) / 3
        lo, hi = (lo, m2) if sd(m1) <= sd(m2) else (m1, hi)
    t = 0.5 * (lo + hi)
    dr, dz = parts(t)
    region = "inside" if dr <= 0 and dz <= 0 else "rim" if dr > 0 and dz > 0 else "face" if dz > 0 else "mantle"
    return float(sd(t)), region


def test_finite_cylinder_distance_equals_the_oracle_with_exact_derivatives():
    c, ax, R, h = _CYL
    dist = lambda q: finite_cylinder_segment_distance(c, ax, R, h, q[:3], q[3:])
    rng = np.random.default_rng(0)
    # about the cylinder, and 100 short ones above its end faces
    face = c + np.sign(rng.normal(size=(100, 1, 1))) * (h + 0.3) * ax + 0.3 * rng.normal(size=(100, 2, 3))
    segs = np.concatenate([c + 1.2 * rng.normal(size=(300, 2, 3)), face]).reshape(-1, 6)
    ours = np.asarray(jax.jit(jax.vmap(dist))(jnp.asarray(segs)))
    oracle = [_cylinder_oracle(q[:3], q[3:]) for q in segs]
    want = np.array([d for d, _ in oracle])
    regions = np.array([r for _, r in oracle])
    # the golden-section minimiser to 1e-13 of the segment (refined by Newton outside), the
    # oracle's by ternary search: both distances to float64 round-off of O(1) coordinates
    np.testing.assert_allclose(ours, want, rtol=0, atol=1e-12)
    assert np.sum(regions == "inside") >= 20 and np.all(ours[regions == "inside"] < 0)  # cutting segments
    # gradient and Hessian against central differences of the value and of the gradient,
    # at segments clear of the cylinder (h = 1e-6: truncation ~h^2 x the third derivative
    # ~ 1e-12 at gaps >= 0.05, round-off eps/h ~ 1e-10) in each region of the nearest point
    out = np.array([d > 0.05 for d, _ in oracle])
    for region in ("rim", "face", "mantle"):
        assert np.sum(out & (regions == region)) >= 8, region
    q = jnp.asarray(segs[out])
    grad, hess = jax.jit(jax.vmap(jax.grad(dist))), jax.jit(jax.vmap(jax.hessian(dist)))
    step = 1e-6 * np.eye(6)
    g, H = np.asarray(grad(q)), np.asarray(hess(q))
    value = jax.jit(jax.vmap(jax.vmap(dist)))
    plus, minus = q[:, None] + step, q[:, None] - step
    fd_g = (np.asarray(value(plus)) - np.asarray(value(minus))) / 2e-6
    fd_H = (np.asarray(jax.vmap(grad)(plus)) - np.asarray(jax.vmap(grad)(minus))) / 2e-6
    np.testing.assert_allclose(g, fd_g, rtol=0, atol=1e-8)
    np.testing.assert_allclose(H, fd_H, rtol=0, atol=1e-6 * max(1.0, float(np.max(np.abs(H)))))
    assert np.max(np.abs(H)) > 0.1  # curved: the Hessian is not trivially zero


def test_finite_cylinder_distance_is_c1_through_a_segment_parallel_to_the_mantle_or_a_face():
    c, ax, R, h = _CYL
    perp = np.cross(ax, [1.0, 0.0, 0.0])
    perp /= np.linalg.norm(perp)
    dist = lambda q: finite_cylinder_segment_distance(c, ax, R, h, q[:3], q[3:])
    grad = jax.jit(jax.grad(dist))
    # beside the mantle, 0.1 from it and parallel to the axis, tilted towards the axis;
    # over an end face, 0.1 above it and parallel to it, tilted towards the face
    for mid, along, tilt in ((c + (R + 0.1) * perp, ax, perp), (c + (h + 0.1) * ax + 0.1 * perp, perp, ax)):

        def tilted(angle, mid=mid, along=along, tilt=tilt):
            u = np.cos(angle) * along + np.sin(angle) * tilt
            return jnp.asarray(np.concatenate([mid - 0.2 * u, mid + 0.2 * u]))

        # exact at parallel: every point of the segment 0.1 from the surface
        assert float(dist(tilted(0.0))) == pytest.approx(0.1, abs=1e-14)
        # the gradient (six coordinates) continuous through parallel: over +-1e-7 rad it
        # changes by O(that angle), where the exact distance's nearest end point switches
        # (an O(1) jump in the weights of the two ends)
        jump = np.max(np.abs(np.asarray(grad(tilted(1e-7))) - np.asarray(grad(tilted(-1e-7)))))
        assert jump < 1e-5
        assert bool(jnp.all(jnp.isfinite(grad(tilted(0.0)))))


def test_barrier_derivatives_match_finite_differences_and_vanish_at_d_hat():
    d_hat = 1e-3
    b = lambda g: barrier(g, d_hat)
    db, d2b = jax.grad(b), jax.grad(jax.grad(b))
    for g in (1e-6, 1e-5, 2e-4, 7e-4, 9.9e-4):
        # central differences with h = 1e-6 g: truncation h^2 b'''/6 <= 1e-12 relative (b''' ~ 6/d_hat
        # near d_hat, ~ d_hat^2/g^3 near 0) and round-off eps b/h <= 2e-9 relative
        h = 1e-6 * g
        fd1 = (b(g + h) - b(g - h)) / (2 * h)
        fd2 = (db(g + h) - db(g - h)) / (2 * h)
        assert float(db(g)) == pytest.approx(float(fd1), rel=1e-6)
        assert float(d2b(g)) == pytest.approx(float(fd2), rel=1e-6)
        assert float(b(g)) > 0 and float(db(g)) < 0 and float(d2b(g)) > 0
    # C^2 at d_hat: value, slope and curvature all -> 0 from below, and are 0 above
    below = d_hat * (1 - 1e-6)
    assert abs(float(b(below))) < 1e-20 and abs(float(db(below))) < 1e-14 and abs(float(d2b(below))) < 1e-5
    assert float(b(2 * d_hat)) == 0 and float(db(2 * d_hat)) == 0
    # infinite at contact and beyond, with a finite (zero) derivative there
    assert float(b(0.0)) == np.inf and float(b(-1e-3)) == np.inf
    assert float(db(-1e-3)) == 0


def _near_rod():
    """A straight rod of 8 elements along z and one obstacle of each kind near it (a
    finite cylinder on the rod's axis beyond its tip, its end face 0.02 away)."""
    ref = cj.straight_rod(8, 1.0, 0.02, 0.02)
    rod = cj.make_rod(ref)
    obstacles = (Plane([-0.03, 0, 0], [1, 0, 0]), Sphere([0.0, 0.06, 0.5], 0.04),
                 Cylinder([0.05, 0.0, 0.0], [0, 1, 0], 0.03), Cylinder([0.0, 0.0, 1.07], [0, 0, 1], 0.03, length=0.1))
    return rod, Contact(obstacles=obstacles, self_contact=True, d_hat=0.005)


def test_sweep_and_prune_finds_every_overlapping_pair_or_says_it_overflowed():
    rng = np.random.default_rng(5)
    n = 60
    brute = lambda c, r: {(a, b) for a in range(n) for b in range(a + 1, n)
                          if np.linalg.norm(c[a] - c[b]) <= r[a] + r[b]}
    found = lambda out: {(int(a), int(b)) for a, b, m in zip(*out[:3]) if m}
    for trial in range(6):
        # spread along a random direction, so the sweep axis varies
        c = rng.uniform(0, 1, (n, 3)) * rng.permutation([1.0, 0.3, 0.1])
        r = rng.uniform(0.005, 0.05, n)
        want = brute(c, r)
        out = cj.sweep_and_prune(jnp.asarray(c), jnp.asarray(r), n - 1)  # a window of all
        assert not bool(out[3]) and found(out) == want and len(want) > 10
        # a window too small: the candidates it keeps are real, and it says it overflowed
        small = cj.sweep_and_prune(jnp.asarray(c), jnp.asarray(r), 1)
        assert found(small) <= want
        assert bool(small[3]) or found(small) == want
    # spheres that take part in nothing are left out
    c, r = rng.uniform(0, 0.1, (n, 3)), np.full(n, 0.2)  # all overlap
    skip = np.arange(n) % 2 == 0
    out = cj.sweep_and_prune(jnp.asarray(c), jnp.asarray(r), n - 1, skip=jnp.asarray(skip))
    assert found(out) == {(a, b) for a, b in brute(c, r) if not (skip[a] or skip[b])}


def _advancement_keeps_the_gaps(rod, contact, checked, moves, min_cut):
    """`feasible_fraction` under `checked` on `moves` large random moves (up to 10x the
    gaps, some folding the rod onto itself) from the straight rod: every fraction in
    (0, 1], every state along it with a positive gap of all pairs and obstacles (the
    oracle, `contact`), more than `min_cut` moves cut, and a move away taken whole."""
    x0 = rod.reference.nodes[:, 0]
    frac = jax.jit(lambda a, b: feasible_fraction(rod, checked, a, b))
    min_gap = jax.jit(lambda x: jnp.min(jnp.concatenate(
        [g for g, _ in contact_gaps(rod, contact, x, exact=True).obstacle]
        + [contact_gaps(rod, contact, x, exact=True).pairs[0]])))
    rng = np.random.default_rng(2)
    cut = 0
    for k in range(moves):
        dx = jnp.asarray(rng.normal(scale=0.05 * (1 + k % 4), size=x0.shape))
        a = float(frac(x0, x0 + dx))
        assert 0 < a <= 1
        cut += a < 1
        for t in np.linspace(0, a, 41):
            assert float(min_gap(x0 + t * dx)) > 0
    assert cut > min_cut
    away = jnp.zeros_like(x0).at[:, 0].set(0.001)
    assert float(frac(x0, x0 + away)) == 1.0


def test_swept_advancement_keeps_every_gap_of_all_pairs_positive():
    rod, contact = _near_rod()
    # a window of 4 per element: large moves overflow it and are halved until they fit
    sweep = dataclasses.replace(contact, broad_phase="sweep", neighbours=4)
    _advancement_keeps_the_gaps(rod, contact, sweep, moves=30, min_cut=15)


def test_conservative_advancement_never_crosses_a_gap():
    rod, contact = _near_rod()
    gaps0 = contact_gaps(rod, contact, rod.reference.nodes[:, 0], exact=True)
    assert min(float(jnp.min(g)) for g, _ in gaps0.obstacle) > 0
    _advancement_keeps_the_gaps(rod, contact, contact, moves=40, min_cut=20)  # most moves cut


def test_contact_inputs_are_checked():
    with pytest.raises(ValueError, match="plane normal"):
        Plane([0, 0, 0], [0, 0, 0])
    with pytest.raises(ValueError, match="sphere radius"):
        Sphere([0, 0, 0], -1.0)
    with pytest.raises(ValueError, match="cylinder axis"):
        Cylinder([0, 0, 0], [0, 0, float("nan")], 1.0)
    with pytest.raises(ValueError, match="cylinder length must be finite and > 0"):
        Cylinder([0, 0, 0], [0, 0, 1], 1.0, length=0.0)
    with pytest.raises(ValueError, match="friction must be finite and >= 0"):
        Plane([0, 0, 0], [0, 0, 1], friction=-0.1)
    with pytest.raises(ValueError, match="contact friction must be finite and >= 0"):
        Contact(friction=-0.3)
    with pytest.raises(ValueError, match="contact eps_d must be finite and > 0"):
        Contact(eps_d=0.0)
    with pytest.raises(ValueError, match="contact increments"):
        Contact(increments=0)
    with pytest.raises(ValueError, match="contact d_hat must be finite and > 0"):
        Contact(d_hat=0.0)
    with pytest.raises(TypeError, match="obstacles must be a tuple"):
        Contact(obstacles=[Plane([0, 0, 0], [0, 0, 1])])
    rod = cj.make_rod(cj.straight_rod(4, 1.0, 0.1, 0.1))
    b = cj.Boundary.free(rod.reference).clamp(0).with_contact(Contact(obstacles=(Plane([0.02, 0, 0], [1, 0, 0]),)))
    with pytest.raises(ValueError, match=r"obstacles\[0\] \(plane\) overlaps the start state"):
        cj.solve_equilibrium(rod, b)
