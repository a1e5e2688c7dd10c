"""Scalar searches on the host: bisection, regula falsi (Illinois), bracketing, golden section.

Every one-dimensional search of the library is one of these.  They run in Python, not in
`optimistix` (whose `Bisection` and root finders trace the function into one compiled
program), because what they search over is itself a host-side computation: a
`solve_equilibrium` call warm-started from the previous state (the critical load of
Fig. 12, the limit load of a branch, the couples of Figs. 4-5), or NumPy elliptic integrals
that must compile nothing.  A function that cannot be evaluated (a solve that did not
converge) returns NaN, or ``ok = False``; each search says what it does with that.
"""

from collections.abc import Callable

import numpy as np


def bisect(f: Callable, lo: float, hi: float, *, xtol: float = 0.0, max_iter: int = 200) -> float:
    """A zero of ``f`` in ``[lo, hi]`` where ``f(lo)`` and ``f(hi)`` differ in sign, by
    bisection until the bracket is at most `xtol` wide, the midpoint is no longer distinct
    in float64, or after `max_iter` halvings.  Returns the bracket's midpoint."""
    f_lo = f(lo)
    for _ in range(max_iter):
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi) or hi - lo <= xtol:
            break
        f_mid = f(mid)
        if np.sign(f_mid) == np.sign(f_lo):
            lo, f_lo = mid, f_mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def bisect_predicate(ok: Callable, lo: float, hi: float, *, rtol: float) -> tuple[float, float]:
    """The bracket ``(lo, hi)`` of the switch of a predicate that holds at `lo` and fails at
    `hi`, halved until ``hi - lo <= rtol |hi|``.  ``ok(x)`` is evaluated in the order the
    bisection visits, so it may record its successes (a warm start for the next call)."""
    while hi - lo > rtol * abs(hi):
        mid = 0.5 * (lo + hi)
        if ok(mid):
            lo = mid
        else:
            hi = mid
    return lo, hi


def illinois(f: Callable, a: float, fa: float, b: float, fb: float, *, stop: Callable,
             max_iter: int = 100):
    """Regula falsi with the Illinois modification on a bracket ``[a, b]`` (either order)
    where ``fa = f(a)`` and ``fb = f(b)`` have opposite signs.

    ``f(x)`` returns ``(value, ok)``; where ``ok`` is False the midpoint of the bracket is
    evaluated instead and its value used as it comes (a NaN counts as the side of `b`).
    After each evaluation the bracket end on the same side is replaced; an end kept twice
    in a row has its value halved (Illinois), so the bracket closes from both sides.
    ``stop(a, b, x, fx)`` ends the search after each update.

    Returns:
        ``(a, fa, b, fb, x, fx)``: the final bracket and the last point evaluated.
    """
    side = 0
    x, fx = b, fb
    for _ in range(max_iter):
        x = b - fb * (b - a) / (fb - fa) if fb != fa else 0.5 * (a + b)
        if not min(a, b) < x < max(a, b):
            x = 0.5 * (a + b)
        fx, ok = f(x)
        if not ok:
            x = 0.5 * (a + b)
            fx, _ = f(x)
        if np.sign(fx) == np.sign(fa):
            a, fa = x, fx
            if side == -1:
                fb *= 0.5
            side = -1
        else:
            b, fb = x, fx
            if side == 1:
                fa *= 0.5
            side = 1
        if stop(a, b, x, fx):
            break
    return a, fa, b, fb, x, fx


def root_of_increasing(f: Callable, x0: float, x1: float, tol: float, max_iter: int = 80):
    """A root of a function that increases through zero for ``x > 0``, ``f(0) < 0``:
    bracket it by stepping up from `x0` (to `x1`, then doubling), then refine with
    `illinois` until ``|f| < tol``.  A NaN (a failed evaluation) while bracketing halves the
    step back towards the bracket's lower end.

    Returns:
        ``(x, f(x), converged)``.
    """
    lo, flo = 0.0, -np.inf
    hi, fhi = None, None
    x = x0
    for _ in range(max_iter):
        fx = f(x)
        if np.isnan(fx):
            x = 0.5 * (lo + x)
            continue
        if abs(fx) < tol:
            return x, fx, True
        if fx < 0:
            lo, flo = x, fx
            x = x1 if x < x1 else 2 * x
        else:
            hi, fhi = x, fx
            break
    if hi is None:
        return x, fx, False
    if not np.isfinite(flo):
        flo = f(lo)

    def value(v):
        w = f(v)
        return w, not np.isnan(w)

    *_, x, fx = illinois(value, lo, flo, hi, fhi, stop=lambda a, b, v, fv: abs(fv) < tol, max_iter=max_iter)
    return x, fx, abs(fx) < tol


def golden_min(f: Callable, a: float, b: float, iterations: int = 120) -> float:
    """Minimiser of a unimodal ``f`` on ``[a, b]`` by golden-section search."""
    g = 0.5 * (np.sqrt(5.0) - 1.0)
    c, d = b - g * (b - a), a + g * (b - a)
    fc, fd = f(c), f(d)
    for _ in range(iterations):
        if fc < fd:
            b, d, fd = d, c, fc
            c = b - g * (b - a)
            fc = f(c)
        else:
            a, c, fc = c, d, fd
            d = a + g * (b - a)
            fd = f(d)
    return 0.5 * (a + b)
