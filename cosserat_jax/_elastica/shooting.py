"""The planar elastica cantilever of Appendix E, by shooting with diffrax + optimistix.

``dx1/ds = sin theta``, ``dx3/ds = cos theta``, ``theta'' + (P / E*I*) sin(theta + alpha) = 0``
(E.6 written for a force at angle ``alpha``, consistent with (E.5)); ``x(0) = 0``,
``theta(0) = 0``, ``theta'(L0) = 0`` (E.7).  The unknown clamp curvature ``kappa(0)`` (E.8)
is found by `optimistix.Newton` on the end-moment residual, differentiating through the
`diffrax` solve in forward mode.  Everything is nondimensional internally (``s/L0``,
``q = P L0^2 / E*I*``).
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jaxtyping import Array, Bool, Float

from .._misc.arrays import as_float, namespace, to_jax
from .._misc.buckets import power_of_two_bucket


class ElasticaSolution(eqx.Module):
    """Elastica equilibrium.

    Attributes:
        s: arclength samples (M,) [m].
        x1, x3: centreline coordinates (M,) [m].
        theta: tangent angle (M,) [rad] (E.2a).
        kappa0: clamp curvature ``theta'(0)`` [1/m] (E.8).
        tip: tip position (3,) [m] (``x1 e1 + x3 e3``).
        tip_angle: ``theta(L0)`` [rad].
        converged: the shooting residual converged.
    """

    s: Float[Array, " M"]
    x1: Float[Array, " M"]
    x3: Float[Array, " M"]
    theta: Float[Array, " M"]
    kappa0: Float[Array, ""]
    tip: Float[Array, "3"]
    tip_angle: Float[Array, ""]
    converged: Bool[Array, ""]


def _integrate(k0, q, alpha, ts):
    import diffrax  # on first use: `import cosserat_jax` does not load it (0.25 s)

    def rhs(s, y, args):
        x1, x3, th, dth = y
        return jnp.stack([jnp.sin(th), jnp.cos(th), dth, -q * jnp.sin(th + alpha)])

    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(rhs),
        diffrax.Tsit5(),
        0.0,
        1.0,
        0.01,
        jnp.stack([0.0, 0.0, 0.0, k0]),
        saveat=diffrax.SaveAt(ts=ts),
        stepsize_controller=diffrax.PIDController(rtol=1e-13, atol=1e-13),
        adjoint=diffrax.ForwardMode(),
        max_steps=100_000,
    )
    return sol.ys


@eqx.filter_jit
def _shoot(q, alpha, k_guess, ts):
    def end_moment(k0, args):
        return _integrate(k0, q, alpha, jnp.array([1.0]))[-1, 3]

    sol = optx.root_find(end_moment, optx.Newton(rtol=1e-13, atol=1e-13), k_guess, max_steps=60, throw=False)
    ys = _integrate(sol.value, q, alpha, ts)
    ok = (sol.result == optx.RESULTS.successful) & (jnp.abs(ys[-1, 3]) < 1e-9)
    return sol.value, ys, ok


@eqx.filter_jit
def _clamp_curvature(q, alpha, guess, use_guess, steps):
    """``kappa0 L0`` of the elastica at ``q`` (Newton on the shooting residual) and its flag.

    The load ramp ``q / steps, 2 q / steps, ..., q`` from ``kappa0 = 0``, or with `use_guess`
    one solve at ``q`` from `guess` (its other steps skipped): one scan of one shooting
    solve, so the shooting (diffrax inside optimistix) is compiled once, not once for the
    ramp and once for the last solve.
    """

    def step(carry, frac):
        k, ok, first = carry

        def shoot(k):
            k_new, _, ok_new = _shoot(frac * q, alpha, k, jnp.array([1.0]))
            return jnp.where(ok_new, k_new, k), ok_new

        # `use_guess` is traced: a start from a given kappa(0) and the load ramp share one program
        k, ok = jax.lax.cond(use_guess & ~first, lambda k: (k, ok), shoot, k)
        return (k, ok, jnp.array(False)), None

    fracs = jnp.where(use_guess, 1.0, jnp.linspace(1.0 / steps, 1.0, steps))
    (k0, ok, _), _ = jax.lax.scan(step, (jnp.where(use_guess, guess, 0.0), jnp.array(False), jnp.array(True)), fracs)
    return k0, ok


# The samples are a second, small program, so that the shooting above compiles once for
# every sample count (the paper's figures draw 101 points, Newton starts need N + 1).
_integrate_jit = eqx.filter_jit(_integrate)


def _samples(k0, q, alpha, ts):
    # sample counts padded to a bucket (copies of the last point): one compiled sampling
    # program serves the figures and every N + 1 up to it
    n = ts.shape[0]
    pad = power_of_two_bucket(n) - n
    return _integrate_jit(k0, q, alpha, np.concatenate([ts, np.full(pad, ts[-1])]))[:n]


def elastica(
    P,
    bending_stiffness,
    length=1.0,
    alpha_deg=90.0,
    *,
    n_points: int = 101,
    kappa0_guess=None,
    continuation_steps: int = 20,
) -> ElasticaSolution:
    """Elastica cantilever under an end force ``P (sin a e1 - cos a e3)``.

    Arguments:
        P: force magnitude [N].
        bending_stiffness: ``E* I*`` [N m^2].
        length: ``L0`` [m].
        alpha_deg: force angle [deg] (90: vertical; 0: compressive; 180: tensile).
        n_points: number of equally spaced arclength samples returned.
        kappa0_guess: starting ``kappa(0)`` [1/m] selecting a branch; by default the
            load is ramped from zero in `continuation_steps` steps (branch I).
        continuation_steps: steps of the load ramp when no guess is given.
    """
    # the scalar bookkeeping in NumPy (for concrete arguments): eager jax.numpy would
    # compile each small operation in every new process
    xp = namespace(P, bending_stiffness, length, alpha_deg, kappa0_guess)
    q = as_float(xp, P) * length**2 / bending_stiffness
    alpha = xp.deg2rad(as_float(xp, alpha_deg))
    use_guess = kappa0_guess is not None
    guess = as_float(xp, 0.0 if kappa0_guess is None else kappa0_guess) * length
    k0, ok = _clamp_curvature(q, alpha, guess, np.asarray(use_guess), continuation_steps)
    ys = _samples(k0, q, alpha, np.linspace(0.0, 1.0, n_points))
    xp = namespace(k0, ys)  # (traced when called inside a transformation)
    k0, ys = xp.asarray(k0), xp.asarray(ys)
    x1, x3, th = ys[:, 0] * length, ys[:, 1] * length, ys[:, 2]
    return ElasticaSolution(**to_jax(dict(
        s=xp.linspace(0.0, 1.0, n_points) * length,
        x1=x1,
        x3=x3,
        theta=th,
        kappa0=k0 / length,
        tip=xp.stack([x1[-1], xp.zeros_like(x1[-1]), x3[-1]]),
        tip_angle=th[-1],
        converged=ok,
    )))


def elastica_directors(sol: ElasticaSolution) -> Float[Array, "M 3 3"]:
    """Nodal directors of an elastica state (154) with unit section stretches."""
    xp = namespace(sol)
    theta, x1, x3 = (as_float(xp, v) for v in (sol.theta, sol.x1, sol.x3))
    c, s = xp.cos(theta), xp.sin(theta)
    z = xp.zeros_like(c)
    d0 = xp.stack([x1, z, x3], -1)
    d1 = xp.stack([c, z, -s], -1)
    d2 = xp.stack([z, xp.ones_like(c), z], -1)
    return to_jax(xp.stack([d0, d1, d2], axis=1))


# --------------------------------------------------------------------- branches


def end_moment_residual(u, q, alpha):
    """Shooting residual ``theta'(1)`` (nondimensional) for ``u = [kappa0 L0]`` at
    ``q = P L0^2 / E*I*`` and force angle ``alpha`` [rad]: zero on every equilibrium
    branch.  Shape (1,), for `pseudo_arclength`."""
    return _integrate(u[0], q, alpha, jnp.array([1.0]))[-1, 3:4]


@eqx.filter_jit
def _residual_scan(k_grid, q, alpha):
    return jax.vmap(lambda k: end_moment_residual(jnp.atleast_1d(k), q, alpha)[0])(k_grid)


def elastica_roots(q, alpha_deg=90.0, *, k_max=40.0, n_grid=801):
    """All clamp curvatures ``kappa0 L0`` in ``[-k_max, k_max]`` of elastica equilibria at
    ``q = P L0^2 / E*I*`` (sign changes of the shooting residual on a grid, refined by
    `optimistix.Newton`), ascending.  Returns a list of floats."""
    alpha = jnp.deg2rad(jnp.asarray(alpha_deg, jnp.float64))
    q = jnp.asarray(q, jnp.float64)
    grid = jnp.linspace(-k_max, k_max, n_grid)
    r = np.asarray(_residual_scan(grid, q, alpha))
    roots = []
    ts = jnp.array([1.0])
    for i in np.flatnonzero(np.sign(r[:-1]) * np.sign(r[1:]) < 0):
        k_guess = float(grid[i] - r[i] * (grid[i + 1] - grid[i]) / (r[i + 1] - r[i]))
        k, _, ok = _shoot(q, alpha, jnp.asarray(k_guess), ts)
        if bool(ok):
            roots.append(float(k))
    return sorted(roots)
