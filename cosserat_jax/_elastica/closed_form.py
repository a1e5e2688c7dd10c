"""The elastica cantilever of Appendix E in closed form: elliptic integrals, in NumPy.

The shooting solution (`elastica`, diffrax + optimistix) is general and differentiable;
this one is exact to round-off and compiles nothing, so the figures use it for the
elastica's shapes and branches, and the tests use it as the oracle of the shooting.

With ``phi = theta + alpha`` the equilibrium (E.6) is the pendulum ``phi'' + q sin phi = 0``
(``s`` in units of ``L0``, ``q = P L0^2 / E*I*``), ``phi(0) = alpha``, ``phi'(1) = 0``.  Its
first integral ``phi'^2 = 4 q (k^2 - sin^2(phi/2))`` (``k = sin(phi(1)/2)``, the tip is a
turning point) and ``sin(phi/2) = k sn(u, k^2)``, ``u = sqrt(q) s + u0``, give every
equilibrium: ``phi' = 2 k sqrt(q) cn(u)``, so the tip condition is ``cn(sqrt(q) + u0) = 0``.
With ``F0 = F(psi0, k^2)``, ``sin psi0 = sin(alpha/2) / k``, the start ``u0`` is ``F0`` or
``2K - F0`` and the equilibria are the *modes* ``j = 0, 1, 2, ...``:

    j even:  sqrt(q) = (j + 1) K(k^2) - F0,   kappa0 L0 = +2 k sqrt(q) cos psi0,
    j odd:   sqrt(q) =  j      K(k^2) + F0,   kappa0 L0 = -2 k sqrt(q) cos psi0,

``k`` in ``[sin(alpha/2), 1)``.  Mode 0 is branch I (from zero load); modes ``2n - 1`` and
``2n`` meet at ``kappa0 = 0`` (``k = sin(alpha/2)``) and together form the n-th curled curve,
whose load minimum is its fold (for the vertical force, n = 1: branches II and III of
Figs. 9, 10).  The centreline in closed form: with ``E(.)`` the incomplete integral of the
second kind of the amplitude ``am``,

    int_0^s cos phi = [2 (E(am u) - E(am u0)) - (u - u0)] / sqrt(q),
    int_0^s sin phi = -2 k (cn u - cn u0) / sqrt(q),

rotated by ``alpha`` into ``x1 = int sin theta``, ``x3 = int cos theta`` (E.1).

Integrals by Carlson's symmetric forms ``R_F``, ``R_D`` (duplication), the amplitude by the
arithmetic-geometric mean (Abramowitz & Stegun 16.4); both to round-off.
"""

import numpy as np

from .._misc.arrays import to_jax
from .._misc.search import bisect, golden_min
from .._misc.validate import check_int_at_least, check_positive
from .shooting import ElasticaSolution

_DUPLICATIONS = 32  # each quarters the spread of the arguments: 4^-32 ~ 5e-20


class BeyondRange(ValueError):
    """A load whose equilibria need moduli closer to 1 than float64 resolves (``k' < 1e-6``)."""


def carlson_rf(x, y, z):
    """Carlson's ``R_F(x, y, z)`` (arrays, ``x, y, z >= 0``, at most one zero)."""
    x, y, z = np.broadcast_arrays(*(np.asarray(v, float) for v in (x, y, z)))
    x, y, z = x.copy(), y.copy(), z.copy()
    for _ in range(_DUPLICATIONS):
        sx, sy, sz = np.sqrt(x), np.sqrt(y), np.sqrt(z)
        lam = sx * sy + sx * sz + sy * sz
        x, y, z = 0.25 * (x + lam), 0.25 * (y + lam), 0.25 * (z + lam)
    a = (x + y + z) / 3
    dx, dy, dz = 1 - x / a, 1 - y / a, 1 - z / a
    e2, e3 = dx * dy - dz * dz, dx * dy * dz
    return (1 + (e2 / 24 - 0.1 - 3 * e3 / 44) * e2 + e3 / 14) / np.sqrt(a)


def carlson_rd(x, y, z):
    """Carlson's ``R_D(x, y, z)`` (arrays, ``x, y >= 0`` not both zero, ``z > 0``)."""
    x, y, z = np.broadcast_arrays(*(np.asarray(v, float) for v in (x, y, z)))
    x, y, z = x.copy(), y.copy(), z.copy()
    total, fac = np.zeros_like(x), 1.0
    for _ in range(_DUPLICATIONS):
        sx, sy, sz = np.sqrt(x), np.sqrt(y), np.sqrt(z)
        lam = sx * sy + sx * sz + sy * sz
        total = total + fac / (sz * (z + lam))
        fac *= 0.25
        x, y, z = 0.25 * (x + lam), 0.25 * (y + lam), 0.25 * (z + lam)
    a = 0.2 * (x + y + 3 * z)
    dx, dy, dz = (a - x) / a, (a - y) / a, (a - z) / a
    ea, eb = dx * dy, dz * dz
    ec, ed = ea - eb, ea - 6 * eb
    ee = ed + 2 * ec
    c1, c2, c3, c4 = 3 / 14, 1 / 6, 9 / 22, 3 / 26
    series = 1 + ed * (-c1 + 0.25 * c3 * ed - 1.5 * c4 * dz * ee) + dz * (c2 * ee + dz * (-c3 * ec + dz * c4 * ea))
    return 3 * total + fac * series / (a * np.sqrt(a))


def ellipk(m):
    """Complete elliptic integral of the first kind ``K(m)``, parameter ``m = k^2 < 1``."""
    return carlson_rf(0.0, 1 - np.asarray(m, float), 1.0)


def ellipe(m):
    """Complete elliptic integral of the second kind ``E(m)``, ``m <= 1``."""
    m = np.asarray(m, float)
    return carlson_rf(0.0, 1 - m, 1.0) - m / 3 * carlson_rd(0.0, 1 - m, 1.0)


def _reduced(phi):
    """``phi = j pi + r`` with ``|r| <= pi/2``: the integrals over ``j`` half periods add
    ``2 j K`` (``2 j E``), the rest is the principal value."""
    phi = np.asarray(phi, float)
    j = np.round(phi / np.pi)
    return j, phi - j * np.pi


def ellipkinc(phi, m):
    """Incomplete integral of the first kind ``F(phi, m)`` for any real amplitude."""
    j, r = _reduced(phi)
    s, c = np.sin(r), np.cos(r)
    m = np.asarray(m, float)
    return 2 * j * ellipk(m) + s * carlson_rf(c * c, 1 - m * s * s, 1.0)


def ellipeinc(phi, m):
    """Incomplete integral of the second kind ``E(phi, m)`` for any real amplitude."""
    j, r = _reduced(phi)
    s, c = np.sin(r), np.cos(r)
    m = np.asarray(m, float)
    y = 1 - m * s * s
    return 2 * j * ellipe(m) + s * carlson_rf(c * c, y, 1.0) - m / 3 * s**3 * carlson_rd(c * c, y, 1.0)


def jacobi_am(u, m: float):
    """Jacobi amplitude ``am(u, m)`` (``0 <= m < 1``) by the arithmetic-geometric mean:
    ``sn = sin am``, ``cn = cos am``, ``dn = sqrt(1 - m sn^2)`` (A&S 16.4.3)."""
    u = np.asarray(u, float)
    a, b, c = [1.0], [np.sqrt(1.0 - m)], [np.sqrt(m)]
    while abs(c[-1]) > 1e-17 and len(a) < 40:
        a.append(0.5 * (a[-1] + b[-1]))
        c.append(0.5 * (a[-2] - b[-1]))
        b.append(np.sqrt(a[-2] * b[-1]))
    n = len(a) - 1
    phi = 2.0**n * a[n] * u
    for i in range(n, 0, -1):
        phi = 0.5 * (phi + np.arcsin(c[i] / a[i] * np.sin(phi)))
    return phi


# ------------------------------------------------------------------ the elastica


def _alpha(alpha_deg):
    """Force angle in radians, with the mirror flag: ``alpha`` in ``(-180, 180)`` deg is the
    mirror image (``x1 -> -x1``) of ``|alpha|``."""
    a = (float(alpha_deg) + 180.0) % 360.0 - 180.0
    if a == -180.0:
        raise ValueError("alpha_deg: a tensile end force (180 deg) has only the straight state; "
                         "the closed form covers (-180, 180) deg")
    return np.deg2rad(abs(a)), -1.0 if a < 0 else 1.0


def mode_curve(j: int, k, alpha, kp=None):
    """``(sqrt(q), kappa0 L0 / sqrt(q))`` of mode `j` at the moduli `k` (array in
    ``[sin(alpha/2), 1)``) for the force angle ``alpha`` [rad] in ``[0, pi)``; `kp`, the
    complementary moduli ``sqrt(1 - k^2)`` when known (``K`` near ``k = 1`` from them)."""
    k = np.asarray(k, float)
    s0 = np.sin(alpha / 2)
    # k = 0 only for a compressive force (s0 = 0): the straight state, psi0 = 0
    psi0 = np.arcsin(np.clip(np.divide(s0, k, out=np.zeros_like(k), where=k > 0), -1.0, 1.0))
    m = k * k
    K = ellipk(m) if kp is None else carlson_rf(0.0, np.asarray(kp, float) ** 2, 1.0)
    F0 = ellipkinc(psi0, m)
    root_q = (j + 1) * K - F0 if j % 2 == 0 else j * K + F0
    sign = 1.0 if j % 2 == 0 else -1.0
    return root_q, sign * 2 * k * np.cos(psi0)


def _moduli(alpha, n=4000):
    """Grids ``(k, k')`` from ``k = sin(alpha/2)`` towards 1, dense where ``K`` grows (``k' =
    sqrt(1 - k^2)`` log-spaced down to 1e-6, where ``K ~ 15``: modes up to ``sqrt(q) ~ 14 (j +
    1)``; closer to 1 neighbouring ``k`` are no longer distinct in float64)."""
    s0 = np.sin(alpha / 2)
    kp0 = np.sqrt(max(1.0 - s0 * s0, 0.0))
    kp = np.concatenate([np.linspace(kp0, 0.5 * kp0, n // 4, endpoint=False),
                         np.geomspace(0.5 * kp0, 1e-6, n - n // 4)])
    return np.sqrt(1.0 - kp * kp), kp


def mode_solutions(q, alpha_deg=90.0, *, max_mode=None):
    """Every elastica equilibrium at ``q = P L0^2 / E*I*`` by mode: a list of
    ``(j, k, kappa0 L0)`` ordered by mode, then by ``k``.  For a compressive force
    (``alpha = 0``) the straight state ``kappa0 = 0`` is added as mode ``-1``.

    `max_mode` defaults to every mode that can reach `q` (``j K(sin^2(alpha/2)) <= sqrt(q)``).
    """
    check_positive("q", q)
    alpha, mirror = _alpha(alpha_deg)
    root_q = np.sqrt(float(q))
    k_grid, kp_grid = _moduli(alpha)
    K_min = float(ellipk(np.sin(alpha / 2) ** 2))
    top = int(root_q / K_min) + 1 if max_mode is None else int(max_mode)
    out = [(-1, 0.0, 0.0)] if alpha == 0.0 else []
    for j in range(0, top + 1):
        w = mode_curve(j, k_grid, alpha, kp_grid)[0] - root_q
        if w[-1] < 0:  # sqrt(q) -> infinity as k -> 1: this mode's last crossing lies beyond the grid
            raise BeyondRange(f"q = {float(q)!r} is beyond the closed form's range for mode {j} (sqrt(q) <= "
                             f"{root_q + float(w[-1]):.4g} there, k' >= 1e-6); use the shooting `elastica`")
        for i in np.flatnonzero(np.sign(w[:-1]) * np.sign(w[1:]) < 0):
            k = bisect(lambda kk: mode_curve(j, kk, alpha)[0] - root_q, k_grid[i], k_grid[i + 1])
            out.append((j, float(k), mirror * root_q * float(mode_curve(j, k, alpha)[1])))
    return out


def centreline(q, alpha_deg, j: int, k: float, s):
    """``(x1, x3, theta)`` at ``s/L0`` (array) of mode `j` with modulus `k` (nondimensional)."""
    alpha, mirror = _alpha(alpha_deg)
    root_q, m = np.sqrt(float(q)), k * k
    s0 = np.sin(alpha / 2)
    if k <= 0.0:  # the straight state of a compressive force
        s = np.asarray(s, float)
        return np.zeros_like(s), s.copy(), np.zeros_like(s)
    psi0 = np.arcsin(min(s0 / k, 1.0))
    F0, K = float(ellipkinc(psi0, m)), float(ellipk(m))
    u0 = F0 if j % 2 == 0 else 2 * K - F0
    u = root_q * np.asarray(s, float) + u0
    am, am0 = jacobi_am(u, m), float(jacobi_am(u0, m))
    cos_int = (2 * (ellipeinc(am, m) - ellipeinc(am0, m)) - (u - u0)) / root_q
    sin_int = -2 * k * (np.cos(am) - np.cos(am0)) / root_q
    phi = 2 * np.arcsin(np.clip(k * np.sin(am), -1.0, 1.0))
    ca, sa = np.cos(alpha), np.sin(alpha)
    x1 = ca * sin_int - sa * cos_int
    x3 = ca * cos_int + sa * sin_int
    return mirror * x1, x3, mirror * (phi - alpha)


def elastica_exact(P, bending_stiffness, length=1.0, alpha_deg=90.0, *, n_points: int = 101,
                   kappa0_guess=None, mode=None):
    """Elastica cantilever under an end force ``P (sin a e1 - cos a e3)``, in closed form.

    Arguments as `elastica` (SI: ``P`` [N], ``E*I*`` [N m^2], ``L0`` [m], angle [deg]).  The
    equilibrium returned: mode `mode` when given (the one of smallest ``k`` where a mode
    has two), else the one whose ``kappa0`` is nearest `kappa0_guess` [1/m], else the state
    continued from zero load: branch I (mode 0), for a compressive force the straight one.

    Returns:
        An `ElasticaSolution` (``converged`` False when no equilibrium of the mode exists at
        this load).

    Raises:
        ValueError: bad arguments, or a load beyond the moduli the closed form resolves in
            float64 (``k' >= 1e-6``: ``q = P L0^2 / E*I*`` up to ~200 on branch I).
    """
    check_positive("P", P)
    check_positive("bending_stiffness", bending_stiffness)
    check_positive("length", length)
    check_int_at_least("n_points", n_points, 2)
    q = float(P) * float(length) ** 2 / float(bending_stiffness)
    sols = mode_solutions(q, alpha_deg)
    if mode is not None:
        sols = [t for t in sols if t[0] == mode]
    elif kappa0_guess is not None:
        g = float(kappa0_guess) * float(length)
        sols = sorted(sols, key=lambda t: abs(t[2] - g))[:1]
    else:  # the state continued from zero load, as `elastica` without a guess
        sols = [t for t in sols if t[0] == (-1 if sols and sols[0][0] == -1 else 0)]
    s = np.linspace(0.0, 1.0, n_points)
    if not sols:
        nan = np.full(n_points, np.nan)
        return ElasticaSolution(**to_jax(dict(s=s * length, x1=nan, x3=nan, theta=nan, kappa0=np.float64(np.nan),
                                              tip=np.full(3, np.nan), tip_angle=np.float64(np.nan),
                                              converged=np.bool_(False))))
    j, k, k0 = sols[0]
    x1, x3, th = centreline(q, alpha_deg, j, k, s)
    L = float(length)
    return ElasticaSolution(**to_jax(dict(
        s=s * L, x1=x1 * L, x3=x3 * L, theta=th, kappa0=np.float64(k0 / L),
        tip=np.array([x1[-1] * L, 0.0, x3[-1] * L]), tip_angle=np.float64(th[-1]), converged=np.bool_(True))))


def curve_position(j: int, k, alpha_deg=90.0):
    """Position ``tau`` of mode `j`'s equilibrium with modulus `k` along its curled curve
    (`branch_curves`): ``-(k - sin(alpha/2))`` on the odd mode, ``+(k - ...)`` on the even
    one, so that ``tau`` runs from the odd mode's far end through ``kappa0 = 0`` to the even
    mode's."""
    s0 = np.sin(_alpha(alpha_deg)[0] / 2)
    return -(k - s0) if j % 2 else k - s0


def branch_curves(q_top, alpha_deg=90.0, *, n: int = 4000):
    """The elastica's equilibrium curves in the ``(kappa0 L0, q)`` plane up to `q_top`, in
    closed form: branch I (mode 0) from zero load, and each curled curve n (modes ``2n - 1``
    and ``2n`` joined at ``kappa0 = 0``) whose lowest load lies below `q_top`.

    Returns:
        ``{"I": {"kappa0", "q"}, "curled": [{"kappa0", "q", "tau", "folds": [{"kappa0", "q",
        "tau"}]}, ...]}``: arrays along each curve (branch I by increasing load; a curled
        curve by ``tau``, ``-(k - sin(alpha/2))`` on mode ``2n - 1`` and ``+(k - ...)`` on
        mode ``2n``, kept where ``q <= q_top``), and its folds (interior load minima).
    """
    check_positive("q_top", q_top)
    alpha, mirror = _alpha(alpha_deg)
    s0 = np.sin(alpha / 2)
    k, kp = _moduli(alpha, n)
    top = float(q_top)

    def along(j, kk, kkp=None):
        rq, f = mode_curve(j, kk, alpha, kkp)
        return rq * rq, mirror * rq * f

    q0, k0 = along(0, k, kp)
    if q0[-1] < top:
        raise BeyondRange(f"q_top = {top!r} is beyond the closed form's range (q <= {float(q0[-1]):.4g} on "
                         "branch I, k' >= 1e-6)")
    keep = q0 <= top
    out = {"I": {"kappa0": k0[keep], "q": q0[keep]}, "curled": []}
    K_min = float(ellipk(s0 * s0))
    for c in range(1, int(np.sqrt(top) / (2 * K_min)) + 2):
        # (mode, moduli, q, kappa0, tau) of the odd mode from its far end in, then the even one
        parts = [(j, kk, *along(j, kk, kkp), curve_position(j, kk, alpha_deg)) for j, kk, kkp in
                 ((2 * c - 1, k[::-1], kp[::-1]), (2 * c, k, kp))]
        q, kap, tau = (np.concatenate([part[i] for part in parts]) for i in (2, 3, 4))
        if q.min() > top:
            break
        folds = []
        for j, kk, qj, _, _ in parts:
            for i in np.flatnonzero((qj[1:-1] < qj[:-2]) & (qj[1:-1] <= qj[2:])) + 1:
                lo, hi = sorted((kk[i - 1], kk[i + 1]))
                kf = golden_min(lambda x: float(along(j, x)[0]), lo, hi)
                qf, kapf = along(j, kf)
                folds.append({"kappa0": float(kapf), "q": float(qf), "tau": float(curve_position(j, kf, alpha_deg))})
        keep = q <= top
        out["curled"].append({"kappa0": kap[keep], "q": q[keep], "tau": tau[keep], "folds": folds})
    return out
