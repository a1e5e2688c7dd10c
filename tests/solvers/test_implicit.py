"""The implicit integrators (issue 26): generalized-alpha and the energy-momentum scheme.

Oracles: the closed-form amplification matrix of generalized-alpha on ``q'' + w^2 q = 0``
(from the scheme's defining equations, with Chung and Hulbert's limit ``rho_inf`` at
``w h -> inf``), the eigen-analysis of `natural_frequencies` for the first period, exact
conservation laws of a free rod, the dissipation integral (39) and central differences.
The rods are small (N = 4 to 16) and the runs short, and the problems share compiled
programs (the step is traced, so the three step sizes of the order test compile once).
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import cosserat_jax as cj
from cosserat_jax import _dynamics as D
from cosserat_jax.paper import cantilever_boundary, paper_rod
from implicit_cases import cantilever as _cantilever, free_modes as _free_modes, mode_start as _mode_start
from implicit_cases import problem as _problem


def _amplification_closed_form(wh, rho):
    """The 3x3 map of ``(q, h q', h^2 a)`` over one step of generalized-alpha on
    ``q'' + w^2 q = 0`` (forces at the ``1 - alpha_f`` point)."""
    am, af = (2 * rho - 1) / (rho + 1), rho / (rho + 1)
    g, b = 0.5 - am + af, 0.25 * (1 - am + af) ** 2
    w2 = wh * wh
    # unknown z1 = h^2 a1; u1 = u0 + v0 + (1/2 - b) z0 + b z1, v1 = v0 + (1 - g) z0 + g z1
    # (1 - am) z1 + am z0 + w2 ((1 - af) u1 + af u0) = 0
    lhs = (1 - am) + w2 * (1 - af) * b
    z1 = np.array([-w2 * ((1 - af) + af), -w2 * (1 - af), -am - w2 * (1 - af) * (0.5 - b)]) / lhs
    u1 = np.array([1.0, 1.0, 0.5 - b]) + b * z1
    v1 = np.array([0.0, 1.0, 1 - g]) + g * z1
    return np.stack([u1, v1, z1])


@eqx.filter_jit
def _linearised_step(solver, term, h, u0, phi, M):
    """The 3x3 action of one step, linearised at ``(u0, 0, 0)``, on ``phi`` in the
    coordinates ``(q, h q', h^2 a)`` (``q = phi^T M u``)."""
    zero = jnp.zeros_like(u0)

    def step(du, dv, da):
        state = D.implicit._ImplicitState(a=da, iterations=jnp.zeros((), jnp.int32))
        (u1, v1, _), a1, _, _ = solver._step(term, 0.0, h, (u0 + du, dv, jnp.zeros(())), state)
        return u1 - u0, v1, a1

    scale = jnp.array([1.0, h, h * h])
    seeds = jnp.stack([phi, phi / h, phi / h**2])
    columns = []
    for j in range(3):
        tangent = tuple(seeds[j] if i == j else zero for i in range(3))
        _, out = jax.jvp(step, (zero, zero, zero), tangent)
        columns.append(jnp.stack([phi @ M @ o for o in out]) * scale)
    return jnp.stack(columns, axis=1)


@pytest.mark.parametrize("rho", [0.0, 0.5, 0.9, 1.0])
def test_generalized_alpha_amplifies_the_highest_mode_as_the_closed_form(rho):
    # The step linearised about the unstressed reference (jax.jvp through the Newton solve,
    # i.e. the implicit function theorem: exactly the linear scheme) maps the highest mode
    # phi into itself; its 3x3 action on (q, h q', h^2 a) has the eigenvalues of the
    # closed form at that mode's w h.  Tolerance 1e-6 (the issue's): the Newton tolerance
    # 1e-12 and the M-orthogonality of phi to round-off bound the discrepancy far below it.
    rod, b = _cantilever()
    w2, Phi, M = _free_modes(rod, b)
    w, phi = np.sqrt(w2[-1]), Phi[:, -1]
    h = 40.0 / w  # w h = 40: far beyond the explicit limit of 2
    term = D.MechanicalTerm.of(_problem(rod, b))
    # rho traced: the four cases share one compiled program
    solver = cj.GeneralizedAlpha(rho_inf=jnp.asarray(rho), tol=1e-12)
    A = np.asarray(_linearised_step(solver, term, jnp.asarray(h), b.reduce(rod.reference.nodes, 1.0),
                                    jnp.asarray(phi), jnp.asarray(M)))
    expected = _amplification_closed_form(w * h, rho)
    measured_radius = np.max(np.abs(np.linalg.eigvals(A)))
    radius = np.max(np.abs(np.linalg.eigvals(expected)))
    assert abs(measured_radius - radius) < 1e-6
    np.testing.assert_allclose(A, expected, atol=1e-6 * np.abs(expected).max())
    # Chung and Hulbert's design: the radius tends to rho_inf as w h grows
    far = np.max(np.abs(np.linalg.eigvals(_amplification_closed_form(1e5, rho))))
    assert abs(far - rho) < 1e-3


def _mean_period(ts, q):
    """Mean period from the upward zero crossings of ``q(t)`` (linear interpolation: near a
    crossing the signal is a sine through zero, whose curvature vanishes there)."""
    i = np.nonzero((q[:-1] < 0) & (q[1:] >= 0))[0]
    tc = ts[i] - q[i] * (ts[i + 1] - ts[i]) / (q[i + 1] - q[i])
    return np.mean(np.diff(tc))


@pytest.mark.parametrize("material", ["paper", "incompressible"])
def test_released_cantilever_keeps_the_first_frequency_at_80_steps_per_period(material):
    # The paper's rod (L0/H = 100, N = 16) and a nearly incompressible one (G = E/3, penalty
    # bulk 1000 G), released from its first mode shape (tip 1e-3 L0: the nonlinear shift is
    # ~1e-6), trapezoidal rule (rho_inf = 1) at h = T1/80: the period error of the
    # trapezoidal rule is (w h)^2 / 12 = 5.1e-4, inside the 1e-3 asked; h is far above the
    # explicit limit 2 / w_max.
    rod = paper_rod(16, 100.0)
    if material == "incompressible":
        E = float(rod.material.young)
        rod = cj.make_rod(rod.reference, cj.MooneyRivlin.from_moduli(E, E / 3.0))
    b = cantilever_boundary(rod.reference, 0.0, 90.0)
    L0 = float(rod.reference.total_length)
    X0, w, _ = _mode_start(rod, b, 0, 1e-3 * L0)
    w1, w_max = w[0], w[-1]
    T1 = 2 * np.pi / w1
    h = T1 / 80
    assert h * w_max > 100.0  # far above the explicit limit 2
    steps = 4 * 80
    tr = cj.simulate(rod, b, t1=steps * h, X0=X0, dt0=h, solver=cj.GeneralizedAlpha(rho_inf=1.0),
                     ts=jnp.arange(steps + 1) * h)
    assert tr.method == "generalized-alpha" and int(tr.steps) == steps
    q = np.asarray(tr.X[:, -1, 0, 0] - rod.reference.nodes[-1, 0, 0])
    w_measured = 2 * np.pi / _mean_period(np.asarray(tr.ts), q)
    assert abs(w_measured / w1 - 1.0) < 1e-3
    # and the error is the trapezoidal rule's: its period is longer by (w h)^2 / 12
    assert abs((w1 / w_measured - 1.0) - (w1 * h) ** 2 / 12) < 1e-4


def test_generalized_alpha_is_second_order():
    # Tip history of a released cantilever at h = T1/16, T1/32, T1/64 against h = T1/512;
    # rho_inf = 0.8.  The fitted slope of log(error) against log(h) must be 1.8-2.2 (the
    # issue's band for order 2).  Released from its first mode shape (tip 1e-3 L): the
    # section and higher bending modes are excited only by the nonlinearity, ~1e-6 of
    # the motion, whose h-dependent numerical damping (rho_inf < 1 at w h >> 1) would
    # otherwise keep the error from converging until h resolves them.
    rod, b = _cantilever()
    X0, w, _ = _mode_start(rod, b, 0, 1e-3 * float(rod.reference.total_length))
    T1 = 2 * np.pi / w[0]
    t1 = T1 / 2
    ts = jnp.linspace(0.0, t1, 9)
    solver = cj.GeneralizedAlpha(rho_inf=0.8, tol=1e-12)
    tips = {}
    for m in (16, 32, 64, 512):
        tr = cj.simulate(rod, b, t1=t1, X0=X0, dt0=T1 / m, solver=solver, ts=ts)
        tips[m] = np.asarray(tr.X[:, -1, 0, :])
    err = [np.max(np.abs(tips[m] - tips[512])) for m in (16, 32, 64)]
    slope = np.polyfit(np.log([1 / 16, 1 / 32, 1 / 64]), np.log(err), 1)[0]
    assert 1.8 <= slope <= 2.2, (err, slope)


def test_triple_jump_is_fourth_order():
    # The released cantilever of the second-order test, at a tip amplitude of 1e-4 L (the
    # higher modes its nonlinearity excites grow like the amplitude squared, and the
    # composition does not resolve them at these steps: at 1e-3 L they set a floor near the
    # finest run's error), its tip at T1/4 and T1/2 for h = T1/16, T1/24, T1/32 against
    # h = T1/128 (error (1/4)^4 of the finest): slope 3.6-4.4 (measured 3.9).  Tolerance
    # 1e-12: the finest run's error is ~1e-8 of L.
    rod, b = _cantilever()
    X0, w, _ = _mode_start(rod, b, 0, 1e-4 * float(rod.reference.total_length))
    T1 = 2 * np.pi / w[0]
    t1 = T1 / 2
    ts = jnp.linspace(0.0, t1, 3)  # save intervals T1/4: no step is cut short to meet them
    solver = cj.TripleJump(tol=1e-12)
    tips = {m: np.asarray(cj.simulate(rod, b, t1=t1, X0=X0, dt0=T1 / m, solver=solver, ts=ts).X[:, -1, 0, :])
            for m in (16, 24, 32, 128)}
    err = [np.max(np.abs(tips[m] - tips[128])) for m in (16, 24, 32)]
    slope = np.polyfit(np.log([1 / 16, 1 / 24, 1 / 32]), np.log(err), 1)[0]
    assert 3.6 <= slope <= 4.4, (err, slope)
    assert cj.solver_named("triple-jump") == cj.TripleJump()


def _tip_after(load, rod, b, h, steps):
    tr = cj.simulate(rod, b, t1=steps * h, dt0=h, load=load, solver=cj.GeneralizedAlpha(rho_inf=0.8, tol=1e-12),
                     n_save=2, throw=False)
    return tr.X[-1, -1, 0, 0]


def test_gradient_through_50_implicit_steps_equals_central_differences():
    # d(tip x-displacement after 50 steps)/d(load factor) of a suddenly loaded cantilever
    # (static tip deflection 1.5% of L; the dynamic response overshoots it),
    # reverse mode through diffrax and the implicit function theorem at each Newton solve,
    # against central differences with a relative step 1e-3 (truncation ~1e-6 * f''' /
    # f', the Newton tolerance 1e-12 / 1e-3 = 1e-9): 1e-6 relative.
    rod = paper_rod(4, 10.0)
    b = cantilever_boundary(rod.reference, 1e4, 90.0)
    _, w, _ = _mode_start(rod, b, 0, 1.0)
    h = 2 * np.pi / w[0] / 40
    f = jax.jit(lambda lam: _tip_after(lam, rod, b, h, 50))
    g = float(jax.grad(f)(1.0))
    d = 1e-3
    fd = (float(f(1.0 + d)) - float(f(1.0 - d))) / (2 * d)
    assert g == pytest.approx(fd, rel=1e-6)
    assert abs(g) > 0


def test_vmap_over_initial_conditions_equals_separate_runs():
    rod, b = _cantilever()
    X0, w, _ = _mode_start(rod, b, 0, 0.01 * float(rod.reference.total_length))
    h = 2 * np.pi / w[0] / 40
    ref = rod.reference.nodes
    run = lambda c: cj.simulate(rod, b, t1=10 * h, X0=ref + c * (X0 - ref), dt0=h, solver=cj.GeneralizedAlpha(),
                                n_save=2, throw=False).X[-1]
    cs = jnp.array([0.5, 1.0, 2.0])
    batched = jax.vmap(run)(cs)
    for i, c in enumerate(cs):
        np.testing.assert_allclose(np.asarray(batched[i]), np.asarray(run(c)), rtol=0, atol=1e-12)


def test_auto_picks_an_implicit_step_for_a_long_stiff_run():
    # 1 s of the paper's rod: ~3e4 explicit steps at its highest frequency, so "auto" takes
    # generalized-alpha at T1 / 40 and says so; a run of a few highest periods stays Tsit5.
    rod, b = _cantilever()
    X0, w, _ = _mode_start(rod, b, 0, 1e-3 * float(rod.reference.total_length))
    tr = cj.simulate(rod, b, t1=1.0, X0=X0, n_save=3)
    assert tr.method == "generalized-alpha" and bool(tr.completed)
    # T1 from the tangent at X0 (deflected 1e-3 L: its frequencies differ by O(1e-3))
    assert float(tr.dt) == pytest.approx(2 * np.pi / w[0] / 40, rel=1e-2)
    short = cj.simulate(rod, b, t1=20 * 2 * np.pi / w[-1], X0=X0, n_save=3)
    assert short.method == "tsit5"


def test_auto_step_keeps_a_slender_rods_first_mode():
    # L0/H = 100: the first bending mode's w^2 is 1e-8 of the highest (a section mode); the
    # auto step is a fortieth of its period (dense eigen-analysis as the oracle), not of the
    # second mode's, which an earlier rigid-mode threshold of 1e-8 took for the first
    from cosserat_jax._dynamics import simulation

    rod, b = _cantilever(4, 100.0)
    w2, _, _ = _free_modes(rod, b)
    assert w2[0] < 1e-8 * w2[-1]  # the case the test is about
    dt = simulation._auto_step(rod, b, rod.reference.nodes, 0.0, 1.0, float(np.sqrt(w2[-1])))
    # w2[0] is 1e-8 of the largest eigenvalue, so each eigensolver's round-off in it is
    # ~eps / 1e-8 ~ 1e-8 relative (measured 2e-8 in dt); the bug it catches is a factor 6.5
    assert dt == pytest.approx(2 * np.pi / np.sqrt(w2[0]) / simulation.STEPS_PER_PERIOD, rel=1e-6)


def test_damped_run_under_an_end_moment_settles_on_the_static_equilibrium():
    # An end moment's couples turn with the section (its work is nonlinear): the dynamics
    # once applied them as dead couples at the reference orientation, and a damped run
    # under M = 0.5 EI settled 9 % short of the static tip.  Mass-proportional damping
    # (damping ratio ~0.5 of the first mode) leaves e^-50 of the start after 1 s, so the
    # end state is the equilibrium to the Newton tolerances (1e-8 relative per step).
    rod = paper_rod(4, 10.0, k=cj.HOURGLASS_CONTROL_K)
    M = 0.5 * float(cj.bending_stiffness(rod))
    b = cj.Boundary.free(rod.reference).clamp(0).moment(4, [0.0, M, 0.0])
    static = cj.solve_equilibrium(rod, b, load=1.0)
    tr = cj.simulate(rod, b, t1=1.0, n_save=2, solver=cj.GeneralizedAlpha(), dt0=5e-3,
                     rayleigh=cj.Rayleigh(alpha=200.0, beta=0.0))
    np.testing.assert_allclose(tr.X[-1], static.X, atol=1e-8)
    with pytest.raises(ValueError, match="end moments"):
        cj.simulate(rod, b, t1=1.0, solver=cj.EnergyMomentum(), dt0=5e-3)


def _assert_hessian_blocks_equal_the_probes(args, x, n):
    from cosserat_jax._dynamics import implicit as I

    jvp = lambda t: jax.jvp(lambda z: I._alpha_residual(z, args)[0], (x,), (t,))[1]
    probes = cj.tangent_blocks(jvp, n, np.arange(x.shape[0]), np.zeros((n, 3, 3), bool))
    hess = I._alpha_blocks(x, args)
    scale = float(jnp.max(jnp.abs(probes.diag)))
    for name in ("diag", "upper", "lower"):
        np.testing.assert_allclose(getattr(hess, name), getattr(probes, name), rtol=0, atol=1e-11 * scale)


def test_hessian_effective_tangent_equals_the_probes():
    # The generalized-alpha step's tangent from element Hessians and the mass blocks
    # (`_alpha_blocks`) against 27 coloured JVPs of the step residual, at a strained state
    # with a partial clamp, a rotated local frame, a tip force and an end moment (whose work
    # is nonlinear): equal to round-off of the effective tangent (1e-11 of its largest block).

    rod = paper_rod(6, 10.0, k=cj.HOURGLASS_CONTROL_K)
    M = 0.3 * float(cj.bending_stiffness(rod))
    b = (cantilever_boundary(rod.reference, 1e6, 60.0).moment(6, [0.0, M, 0.2 * M])
         .with_frame(3, "d1", np.asarray(cj.rotation_matrix(jnp.array([0.3, -0.2, 0.5])))))
    terms = cj.MechanicalTerm.of(_problem(rod, b))
    rng = np.random.default_rng(3)
    u = terms.padded(b.reduce(rod.reference.nodes, 1.0)) + 1e-3 * jnp.asarray(rng.normal(size=b.start.size))
    u, v, a = (jnp.where(terms.free, w, 0.0) for w in (u, 1e-2 * u, 1e2 * u))
    am, af, beta, gamma = cj.GeneralizedAlpha(rho_inf=0.6).coefficients
    h, ta = 1e-3, 0.4e-3
    row = jnp.where(terms.free, (1 - am) / (beta * h * h) * 7800.0 * terms.scale, 1.0)
    args = (terms, (am, af, beta, gamma), (u, v, a, u + h * v, v + h * a, ta, h, row))
    x = jnp.where(terms.free, (u + 0.3 * h * v) / terms.scale, 0.0)
    n = b.n_nodes
    _assert_hessian_blocks_equal_the_probes(args, x, n)

    # moving: the tip clamp turned and lifted in time (rotating frames of fully prescribed
    # directors, a sliding centroid) and mass-proportional Rayleigh damping, where
    # `hessian_tangent_applies` takes the Hessian path; the probes see the inertia of the
    # moving clamp and the damping's rate terms.  A rotating frame of a free director is
    # refused (its inertia terms depend on the state).
    from cosserat_jax._dynamics import problem as P

    turned = (cj.Boundary.free(rod.reference).clamp(0).fix(6, "d1").fix(6, "d2").fix(6, "d0", [0, 1])
              .rotate(6, [0.0, 0.0, 0.7]).load(6, "d0", [0.0, 0.0, 1e5]))
    ray = cj.Rayleigh(alpha=3.0)
    assert P.hessian_tangent_applies(turned, moving=True, damped=False, rayleigh=ray)
    assert not P.hessian_tangent_applies(turned.rotate(3, [0.1, 0.0, 0.0]), moving=True, damped=False, rayleigh=ray)
    assert not P.hessian_tangent_applies(turned, moving=False, damped=False, rayleigh=cj.Rayleigh(beta=1e-4))
    factor = cj.PiecewiseLinear(ts=jnp.asarray([0.0, 1e-3]), values=jnp.asarray([0.0, 1.0]))
    one = P._Constant(jnp.asarray(1.0))
    moving = P._Problem(rod=rod, boundary=turned, damping=cj.Damping(), load=one, motion=factor, moving=True,
                        damped=False, scalar_mass=False, rayleigh=ray, rayleigh_damped=True)
    terms = cj.MechanicalTerm.of(moving)
    u = terms.padded(turned.reduce(rod.reference.nodes, 0.4)) + 1e-3 * jnp.asarray(rng.normal(size=b.start.size))
    u, v, a = (jnp.where(terms.free, w, 0.0) for w in (u, 1e-2 * u, 1e2 * u))
    args = (terms, (am, af, beta, gamma), (u, v, a, u + h * v, v + h * a, ta, h, row))
    x = jnp.where(terms.free, (u + 0.3 * h * v) / terms.scale, 0.0)
    _assert_hessian_blocks_equal_the_probes(args, x, n)


def test_bad_input_and_newton_failure():
    rod, b = _cantilever()
    with pytest.raises(ValueError, match="rho_inf"):
        cj.GeneralizedAlpha(rho_inf=1.5)
    with pytest.raises(ValueError, match="method"):
        cj.simulate(rod, b, t1=1.0, dt0=1e-3, solver="rk4")
    with pytest.raises(ValueError, match="dt0"):
        cj.simulate(rod, b, t1=1.0, dt0=-1e-3, solver="generalized-alpha")
    with pytest.raises(ValueError, match="progress must be"):
        cj.simulate(rod, b, t1=1.0, dt0=1e-3, solver="generalized-alpha", progress="tdqm")
    with pytest.raises(ValueError, match="dt0 is required"):
        cj.simulate(rod, b, t1=1.0, solver=cj.GeneralizedAlpha())
    with pytest.raises(ValueError, match="X0 must be finite"):
        cj.simulate(rod, b, t1=1.0, dt0=1e-3, X0=rod.reference.nodes.at[1, 0, 0].set(jnp.nan),
                    solver="generalized-alpha")
    with pytest.raises(ValueError, match="fixed constraints"):
        cj.simulate(rod, b, t1=1.0, dt0=1e-3, solver=cj.EnergyMomentum(), motion=lambda t: 1.0)
    # one Newton iteration never meets the tolerance: every step fails, halves down to the
    # smallest step and the run stops at t0 with its reason; nothing past it is reported
    Xd = rod.reference.nodes.at[-1, 0, 0].add(0.01)
    tr = cj.simulate(rod, b, t1=1e-2, dt0=1e-3, X0=Xd, solver=cj.GeneralizedAlpha(max_iterations=1), throw=False,
                     n_save=5)
    assert not bool(tr.completed) and tr.reason == cj.DYNAMICS_RESULTS[cj.DYNAMICS_RESULTS.newton_failed]
    assert float(tr.t_reached) == 0.0 and not np.any(np.asarray(tr.saved)[1:-1])
    with pytest.raises(RuntimeError, match="did not converge"):
        cj.simulate(rod, b, t1=1e-2, dt0=1e-3, X0=Xd, solver=cj.GeneralizedAlpha(max_iterations=1), n_save=5)
