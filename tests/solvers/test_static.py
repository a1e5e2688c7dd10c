"""Issue 3: boundary conditions, Newton with the exact tangent, elastica, paper's static problems."""

import json
import logging

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
import pytest
from scipy.optimize import brentq

import cosserat_jax as cj
from cosserat_jax import RESULTS, Boundary, elastica, paper as problems
from cosserat_jax._static import (
    default_scales,
    residual,
    solve_equilibrium,
    tangent,
    to_unknowns,
)
from cosserat_jax.cli import main
from helpers import REPO, exact_vertical_elastica, figure_summary, run_notebook, uniaxial_closed_form

MAT = cj.MooneyRivlin()
K, MU, E = float(MAT.bulk), float(MAT.mu), float(MAT.young)


# ----------------------------------------------------------------------------- Fig. 7


@pytest.mark.parametrize("tension", [True, False])
def test_fig7_uniform_state_equals_closed_form(tension):
    rod, b, sol = problems.uniaxial(10, 0.3, tension=tension)
    assert bool(sol.converged)
    # the figures' summary holds this state's stretch (to Newton's tolerance, 1e-10)
    key = "fig7_tension_stretch" if tension else "fig7_compression_stretch"
    assert float(sol.X[-1, 0, 2]) == pytest.approx(figure_summary()[key], rel=1e-9)
    # 0.3 E*A is ~150 times the Euler load of this L0/H = 10 column (164): the straight
    # compressed state is an equilibrium, but an unstable one; in tension it is stable.
    assert bool(sol.stable) == tension
    P_A = 0.3 * E * (1 if tension else -1)
    eps3 = brentq(lambda e: uniaxial_closed_form(e, K, MU)[1] - P_A, -0.6, 0.9, xtol=1e-15)
    l1, _ = uniaxial_closed_form(eps3, K, MU)
    X = np.asarray(sol.X)
    # Newton tolerance 1e-10 on the scaled residual -> states to ~1e-12; 1e-8 as required
    np.testing.assert_allclose(X[:, 0, 2], (1 + eps3) * np.linspace(0, 1, 11), atol=1e-8)
    np.testing.assert_allclose(np.linalg.norm(X[:, 1], axis=1), l1, rtol=1e-8)
    np.testing.assert_allclose(np.linalg.norm(X[:, 2], axis=1), l1, rtol=1e-8)
    if tension:
        assert eps3 > 0.3
    else:
        assert -0.3 < eps3 < 0


@pytest.mark.parametrize("tension", [True, False])
def test_fig7_k_zero_tangent_is_singular_and_reported(tension):
    rod, b, sol = problems.uniaxial(10, 0.3, tension=tension, k=0.0)
    assert not bool(sol.converged)
    assert sol.reason == RESULTS[RESULTS.singular_tangent]
    if not tension:
        # compressed 150 times past the Euler load the uniform state is also unstable, so
        # the undetermined increments drift along the unstable directions as round-off
        # decides: only the report is checked; the null modes are checked in tension
        return
    w = np.asarray(sol.min_eigenvalues)
    # exact zero-energy modes: zero to the eigensolver's round-off, O(n eps max|w|)
    # (an absolute bound would depend on the tangent's scale, ~4e8 here)
    zero = np.abs(w) <= 1e-14 * float(sol.tangent_scale)
    assert np.array_equal(zero, np.asarray(sol.zero_modes()))
    assert zero.sum() >= 2
    assert zero.sum() == figure_summary()["fig7_k0_zero_eigenvalues"]
    # the null modes are the hour-glass (alternating) section stretches kappa^1_1, kappa^2_2
    for mode in np.asarray(sol.null_modes)[zero]:
        a1 = mode[:, 1, 0]
        a2 = mode[:, 2, 1]
        amp = a1 if np.abs(a1).max() > np.abs(a2).max() else a2
        nz = amp[np.abs(amp) > 1e-3 * np.abs(amp).max()]
        assert np.all(np.sign(nz[1:]) != np.sign(nz[:-1]))


# ----------------------------------------------------------------------------- elastica


@pytest.mark.parametrize("q", [1.0, 2.0, 5.0, 10.0])
def test_elastica_matches_elliptic_integrals(q):
    el = elastica(q, 1.0, 1.0, 90.0)
    x1, x3, thL, k0 = exact_vertical_elastica(q)
    assert bool(el.converged)
    # shooting with rtol = atol = 1e-13 in diffrax: 1e-6 required, 1e-9 observed
    assert abs(float(el.tip[0]) - x1) < 1e-6
    assert abs(float(el.tip[2]) - x3) < 1e-6
    assert abs(float(el.tip_angle) - thL) < 1e-6
    assert abs(float(el.kappa0) - k0) < 1e-6


# ----------------------------------------------------------------------------- Newton


def _tension_problem(N=4):
    rod, b, _ = None, None, None
    rod = problems.paper_rod(N, 10.0)
    b = problems.cantilever_boundary(rod.reference, 0.2 * E * 0.01, 45.0)
    return rod, b


def test_jacfwd_tangent_equals_finite_differences():
    rod, b = _tension_problem(3)
    sc = default_scales(rod)
    rng = np.random.default_rng(0)
    X = rod.reference.nodes + 0.01 * jnp.asarray(rng.normal(size=rod.reference.nodes.shape))
    u = to_unknowns(b, sc, X, 0.7)
    args = (rod, b, jnp.asarray(0.7), sc)
    Kt = np.asarray(jax.jit(tangent)(u, args))
    res = jax.jit(residual)
    h = 1e-6  # central differences: error O(h^2 * r''') ~ 1e-12, round-off ~ eps/h ~ 1e-10
    fd = np.stack([
        (np.asarray(res(u + h * e, args)) - np.asarray(res(u - h * e, args))) / (2 * h)
        for e in np.eye(u.shape[0])
    ], axis=1)
    assert np.max(np.abs(Kt - fd)) < 1e-7 * np.max(np.abs(Kt))
    assert np.max(np.abs(Kt - Kt.T)) < 1e-12 * np.max(np.abs(Kt))  # Hessian of the potential


def test_newton_converges_quadratically():
    rod, b = _tension_problem(4)
    sc = default_scales(rod)
    args = (rod, b, jnp.asarray(0.002), sc)
    solver = optx.Newton(rtol=1e-14, atol=1e-14)
    u = to_unknowns(b, sc, rod.reference.nodes, 0.002)
    fn = lambda y, a: (residual(y, a), None)
    state = solver.init(fn, u, args, {}, jax.eval_shape(lambda: u), None, frozenset())
    step = eqx.filter_jit(lambda y, st: solver.step(fn, y, args, {}, st, frozenset())[:2])
    rnorm = jax.jit(lambda y: jnp.max(jnp.abs(residual(y, args))))
    history = [float(rnorm(u))]
    for _ in range(20):
        u, state = step(u, state)
        history.append(float(rnorm(u)))
        if history[-1] < 1e-14:
            break
    r = np.array(history)
    assert r[-1] < 1e-13
    # quadratic rate: the last step whose result lies above the residual's round-off floor
    # (~1e-14) squares the residual, r_{k+1} <= C r_k^2 (observed: 1.9e-6 -> 6.2e-11); a
    # linearly convergent method would give r_{k+1} ~ r_k.
    tail = [(a, c) for a, c in zip(r[:-1], r[1:]) if c > 1e-14 and c < a]
    a, c = tail[-1]
    assert a < 1e-4 and c < 1e2 * a**2, r
    assert len(r) <= 12, r


# slow: outside the default run (15-minute CI budget); `pytest -m slow` runs it
@pytest.mark.slow
def test_unconvergeable_request_reports_failure():
    rod, b, _ = problems.uniaxial(4, 0.3, tension=True)
    sol = solve_equilibrium(rod, b, load=1.0, stepping=cj.LoadStepping(steps=1, adaptive=False, max_newton=2), throw=False)
    assert not bool(sol.converged)
    assert sol.reason == RESULTS[RESULTS.not_adaptive]
    assert float(sol.load_factor) < 1.0
    with pytest.raises(Exception, match="adaptive load stepping is disabled"):
        solve_equilibrium(rod, b, load=1.0, stepping=cj.LoadStepping(steps=1, adaptive=False, max_newton=2), throw=True)


def _solve_compilations(fn):
    """Run `fn` and return how many new `_solve` programs it needed (JAX's compile log).

    Counted at tracing, which happens for every program the jit has not seen in this
    process, whether XLA then compiles it or finds it in the persistent cache."""
    seen = []

    class Grab(logging.Handler):
        def emit(self, record):
            msg = record.getMessage()
            if msg.startswith("Finished tracing _solve "):
                seen.append(msg)

    log = logging.getLogger("jax")
    grab = Grab()
    log.addHandler(grab)
    try:
        with jax.log_compiles(True):
            out = fn()
    finally:
        log.removeHandler(grab)
    return out, len(seen)


def test_direct_solve_shares_the_continuation_program():
    # `continuation` and `adaptive` are data, not compile-time settings: the paper's direct
    # Newton solve (from a guess at the full load) reuses the load-stepping program.
    def _solve(x):  # the counter sees a new program of that name (so it can see none)
        return x + 1.0

    assert _solve_compilations(lambda: jax.jit(_solve)(1.0))[1] == 1
    rod, b, sol = problems.uniaxial(4, 0.3, tension=True)  # compiles it (if not yet)
    direct, n = _solve_compilations(
        lambda: solve_equilibrium(rod, b, load=1.0, X0=sol.X, stepping=cj.DirectSolve(), throw=False))
    assert n == 0
    assert bool(direct.converged) and int(direct.load_steps) == 1
    # started at the equilibrium: at most one Newton step (tolerance 1e-10 on the residual)
    assert int(direct.iterations) <= 1
    # same equilibrium to the Newton tolerance (1e-10 scaled residual, tangent O(1))
    np.testing.assert_allclose(direct.X, sol.X, rtol=0, atol=1e-10)
    # a direct solve that fails reaches no load: it returns its start, flagged, at load 0
    X0 = np.asarray(rod.reference.nodes).copy()
    X0[2, 1] *= -1.0  # d1* of a free node reversed: J < 0 in both its elements
    failed, n = _solve_compilations(
        lambda: solve_equilibrium(rod, b, load=1.0, X0=X0, stepping=cj.DirectSolve(), throw=False))
    assert n == 0
    assert not bool(failed.converged)
    assert failed.reason == RESULTS[RESULTS.not_adaptive]
    assert float(failed.load_factor) == 0.0 and int(failed.load_steps) == 0
    np.testing.assert_array_equal(failed.X, X0)


def test_boundaries_of_one_rod_size_share_the_solve_program():
    # Which components a boundary prescribes is data of the compiled solve (a traced mask):
    # the planar cantilever (5 (N+1) unknowns, Section 10) reuses the 3-D one's program.
    rod, _, _ = problems.uniaxial(4, 0.3, tension=True)  # the 3-D cantilever: compiles it
    unit = problems.load_unit(rod)
    b = problems.cantilever_boundary(rod.reference, 0.001 * unit, 90.0, planar=True)
    sol, n = _solve_compilations(lambda: solve_equilibrium(rod, b, load=1.0))
    assert n == 0
    assert b.n_free == 2 + 5 * 4 and bool(sol.converged)  # clamp: d1* . e1, d2* . e2 free
    # The free components' equilibrium and stability are those of the free-space problem:
    # its residual vanishes to Newton's tolerance (1e-10), and the reported lowest
    # eigenvalues are those of its own tangent (eigvalsh of jacfwd, an independent path):
    # equal to round-off of the O(1)-scaled tangent (1e-9 of its largest eigenvalue).
    args = (rod, b, 1.0, default_scales(rod))
    u = to_unknowns(b, args[3], sol.X, 1.0)
    assert float(jnp.max(jnp.abs(eqx.filter_jit(residual)(u, args)))) < 1e-10
    K = np.asarray(eqx.filter_jit(tangent)(u, args))  # jitted: op by op it compiles for minutes
    w = np.linalg.eigvalsh(0.5 * (K + K.T))
    np.testing.assert_allclose(sol.min_eigenvalues, w[:6], rtol=0, atol=1e-9 * np.abs(w).max())
    np.testing.assert_allclose(sol.tangent_scale, np.abs(w).max(), rtol=1e-9)
    # the prescribed components hold their values exactly
    fixed = b.fixed
    np.testing.assert_array_equal(np.asarray(sol.X)[fixed], np.asarray(b.start)[fixed])


def test_rod_sizes_of_one_bucket_share_the_solve_program():
    # N = 1..8 are solved as N = 8 (`_padding`: inert elements of zero volume, held nodes),
    # so after one of them compiled the bucket's program the others compile no solve; the
    # padded rod's equilibrium is the rod's own: the closed-form uniform state (87).
    assert [cj.padded_elements(n) for n in (1, 4, 5, 8, 9, 16, 17, 64)] == [8, 8, 8, 8, 16, 16, 24, 64]
    problems.uniaxial(4, 0.3, tension=True)  # compiles it (if not yet)
    eps3 = brentq(lambda e: uniaxial_closed_form(e, K, MU)[1] - 0.3 * E, -0.6, 0.9, xtol=1e-15)
    l1, _ = uniaxial_closed_form(eps3, K, MU)
    for n in (1, 2, 3, 6):
        (rod, b, sol), count = _solve_compilations(lambda: problems.uniaxial(n, 0.3, tension=True))
        assert count == 0
        assert bool(sol.converged) and sol.X.shape == (n + 1, 3, 3) and sol.null_modes.shape[-3:] == (n + 1, 3, 3)
        X = np.asarray(sol.X)
        # Newton tolerance 1e-10 on the scaled residual -> states to ~1e-12; 1e-8 as in Fig. 7's test
        np.testing.assert_allclose(X[:, 0, 2], (1 + eps3) * np.linspace(0, 1, n + 1), atol=1e-8)
        np.testing.assert_allclose(np.linalg.norm(X[:, 1], axis=1), l1, rtol=1e-8)
        assert float(sol.min_jacobian) == pytest.approx(l1**2 * (1 + eps3), rel=1e-8)  # J, inert ones left out
    # N = 3 (padded to 8): the reported eigenvalues are those of the rod's own tangent
    # (eigvalsh of jacfwd of the unpadded residual, an independent path), to round-off of
    # the O(1)-scaled tangent (1e-9 of its largest eigenvalue), and its residual vanishes
    # to Newton's tolerance (1e-10)
    rod, b, sol = problems.uniaxial(3, 0.3, tension=True)
    args = (rod, b, 1.0, default_scales(rod))
    u = to_unknowns(b, args[3], sol.X, 1.0)
    assert float(jnp.max(jnp.abs(eqx.filter_jit(residual)(u, args)))) < 1e-10
    K_own = np.asarray(eqx.filter_jit(tangent)(u, args))
    w = np.linalg.eigvalsh(0.5 * (K_own + K_own.T))
    np.testing.assert_allclose(sol.min_eigenvalues, w[:6], rtol=0, atol=1e-9 * np.abs(w).max())


def test_adaptive_stepping_recovers_where_one_step_fails():
    rod, b, _ = problems.uniaxial(4, 0.3, tension=True)
    sol = solve_equilibrium(rod, b, load=1.0, stepping=cj.LoadStepping(steps=1, max_newton=4), throw=False)
    assert bool(sol.converged) and int(sol.load_steps) > 1


def test_unconstrained_rod_is_reported_singular():
    ref = cj.straight_rod(3)
    rod = cj.make_rod(ref)
    b = Boundary.free(ref).load(-1, "d0", [1.0, 0, 0])
    sol = solve_equilibrium(rod, b, load=1.0, throw=False)
    assert not bool(sol.converged)


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda b: b.fix(0, "d3"), "unknown director"),
        (lambda b: b.fix(0, "d1", ["w"]), "component"),
        (lambda b: b.load(-1, "d0", [1.0, 2.0]), "shape"),
        (lambda b: b.fix(7, "d0"), "node"),
        (lambda b: b.gravity([0, 9.81]), "shape"),
    ],
)
def test_invalid_boundary_conditions_raise(call, match):
    b = Boundary.free(cj.straight_rod(3))
    with pytest.raises(ValueError, match=match):
        call(b)


def test_boundary_of_wrong_rod_raises():
    rod = cj.make_rod(cj.straight_rod(3))
    with pytest.raises(ValueError, match="nodes"):
        solve_equilibrium(rod, Boundary.free(cj.straight_rod(4)).clamp(0))
    with pytest.raises(ValueError, match="X0"):
        solve_equilibrium(rod, Boundary.free(rod.reference).clamp(0), X0=jnp.zeros((2, 3, 3)))


# ----------------------------------------------------------------------------- cantilever


def test_timoshenko_limit_at_small_load():
    """Tip deflection -> P L^3/(3 E I) + P L/(mu A) (shear coefficient 1) as N grows."""
    load = 1e-6  # P/(mu A): linear regime, geometric nonlinearity ~ (deflection)^2 ~ 1e-7
    errs = []
    I = 0.1**4 / 12
    P = load * MU * 0.01
    exact = P / (3 * E * I) + P / (MU * 0.01)
    for N in (4, 8, 16):
        res = problems.cantilever(N, load, 90.0, slenderness=10.0, load_steps=1)
        assert bool(res.solution.converged)
        errs.append(abs(float(res.tip[0]) / exact - 1))
    # discretisation error decreases with N; measured ~ N^-2 plus the k-stiffening of the clamp
    assert errs[2] < errs[1] < errs[0]
    assert errs[2] < 2e-2


# slow: outside the default run (15-minute CI budget); `pytest -m slow` runs it
@pytest.mark.slow
def test_fig8_paper_procedure_and_continuation_agree_at_small_load():
    a = problems.cantilever(8, 0.001, 90.0, start="zero")
    b = problems.cantilever(8, 0.001, 90.0, start="elastica")
    assert bool(a.solution.converged) and bool(b.solution.converged)
    np.testing.assert_allclose(a.tip, b.tip, atol=1e-9)
    ja = a.to_json()
    assert ja["stable"] and ja["limit_load"] is None


def test_cli_cantilever_json_contract(capsys):
    code = main(["cantilever", "--elements", "4", "--load", "0.001", "--angle", "90", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0
    for key in ["tip", "tip_angle", "kappa0", "stretch1_clamp", "converged", "iterations",
                "residual", "stable", "min_eigenvalue", "hourglass", "limit_load"]:
        assert key in out
    assert out["converged"] is True and len(out["tip"]) == 3 and out["limit_load"] is None
    code = main(["cantilever", "--elements", "4", "--load", "0.001", "--elastica", "--json"])
    el = json.loads(capsys.readouterr().out)
    assert code == 0 and set(el) >= {"tip", "tip_angle", "kappa0"}


@pytest.mark.parametrize("argv", [["cantilever", "--elements", "0", "--load", "0.01"],
                                  ["cantilever", "--load", "-1"],
                                  ["cantilever", "--load", "0.01", "--k", "-2"]])
def test_cli_bad_arguments(argv, capsys):
    code = main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "must be" in err[0]


def test_gravity_self_weight_cantilever():
    """Self-weight through B^i (B.2): clamp reaction = total weight (exact), and the tip
    deflection -> q L^4/(8 E I) + q L^2/(2 mu A) (Timoshenko, shear coefficient 1)."""
    rod = problems.paper_rod(16, 10.0)
    g = np.array([-9.81, 0.0, 0.0])
    b = problems.cantilever_boundary(rod.reference, 0.0, 90.0).gravity(g)
    sol = solve_equilibrium(rod, b, load=1.0, stepping=cj.LoadStepping(steps=1))
    f = np.asarray(cj.internal_forces(rod, sol.X))
    fg = np.asarray(jax.grad(lambda X: cj.gravity_work(rod, X, jnp.asarray(g)))(sol.X))
    weight = float(jnp.sum(rod.mass)) * g
    # sum over nodes of d(E - W_g)/d d0* = -M g; at free nodes it vanishes (equilibrium)
    np.testing.assert_allclose((f - fg)[0, 0], -weight, rtol=1e-9, atol=1e-9 * abs(weight[0]))
    q = float(rod.density) * 0.01 * 9.81
    I = 0.1**4 / 12
    w = q / (8 * E * I) + q / (2 * MU * 0.01)
    # N = 16: discretisation error ~1 % as for the tip load (test_timoshenko_limit_at_small_load)
    assert abs(-float(sol.X[-1, 0, 0]) / w - 1) < 2e-2


# ----------------------------------------------------------------------------- end moments


@pytest.mark.parametrize("phi", [2.0, 3.5, -2.9])
def test_moment_work_of_a_rigid_turn(phi):
    """A rigid turn by phi about the moment's axis: work = |M| phi (wrapped into (-pi, pi]),
    and the director couples dW/dd_alpha have the moment d_alpha x m^alpha (75) = M."""
    ref = cj.straight_rod(2, 1.0, 0.1, 0.07).nodes
    a = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    R = np.asarray(cj.rotation_matrix(jnp.asarray(phi * a)))
    X = jnp.asarray(np.einsum("ab,njb->nja", R, np.asarray(ref)))
    M = jnp.zeros((3, 3)).at[-1].set(2.5 * a)
    W = cj.moment_work(ref, M, X)
    wrapped = (phi + np.pi) % (2 * np.pi) - np.pi
    # the directors need not be normal to a: the angle of the normal parts is still phi
    np.testing.assert_allclose(float(W), 2.5 * wrapped, rtol=1e-13)
    g = jax.grad(lambda Y: cj.moment_work(ref, M, Y))(X)
    if np.allclose(np.asarray(ref[-1, 1:]) @ a, 0.0):
        np.testing.assert_allclose(np.cross(X[-1, 1], g[-1, 1]) + np.cross(X[-1, 2], g[-1, 2]), 2.5 * a,
                                   atol=1e-12)
    assert np.all(np.asarray(g[:-1]) == 0.0)


def test_moment_couples_equal_the_classical_moment_for_a_planar_turn():
    ref = cj.straight_rod(1, 1.0, 0.1, 0.1).nodes  # d1 = e1, d2 = e2, axis e3
    R = np.asarray(cj.rotation_matrix(jnp.array([0.0, 1.3, 0.0])))
    X = jnp.asarray(np.einsum("ab,njb->nja", R, np.asarray(ref)))
    M = jnp.zeros((2, 3)).at[1, 1].set(-4.0)
    g = jax.grad(lambda Y: cj.moment_work(ref, M, Y))(X)
    np.testing.assert_allclose(np.cross(X[1, 1], g[1, 1]) + np.cross(X[1, 2], g[1, 2]), [0, -4.0, 0],
                               atol=1e-12)


def test_end_moment_reproduces_the_rotation_controlled_chain():
    """Moment control = rotation control: turn the end section of a 4-element cantilever by
    pi/2 about e2 (d1*, d2* directions prescribed, stretches free), read its reaction moment
    (144), apply that moment as a load on the free end: the same state, to solver tolerance."""
    rod = problems.paper_rod(4)
    base = problems.cantilever_boundary(rod.reference, 0.0, 90.0)
    turned = (base.rotate(-1, [0.0, 0.5 * np.pi, 0.0]).fix(-1, "d1", [1, 2]).fix(-1, "d2", [0, 2]))
    a = solve_equilibrium(rod, turned, load=1.0, stepping=cj.LoadStepping(steps=4))
    m = cj.section_moments(a.X, cj.section_couples(rod, a.X))[-1]
    assert abs(float(m[0])) < 1e-6 * abs(float(m[1])) and abs(float(m[2])) < 1e-6 * abs(float(m[1]))
    b = solve_equilibrium(rod, base.moment(-1, [0.0, float(m[1]), 0.0]), load=1.0, stepping=cj.LoadStepping(steps=4))
    assert bool(b.converged)
    # Newton tolerance 1e-10 on the scaled residual; states agree far below that scale
    np.testing.assert_allclose(np.asarray(b.X), np.asarray(a.X), atol=1e-8)
    # pure bending: kappa(0) (163) is the applied moment over E* I*
    np.testing.assert_allclose(float(cj.clamp_curvature(rod, b.X)), float(m[1]) / float(cj.bending_stiffness(rod)),
                               rtol=1e-8)


def test_readme_quickstart_runs_verbatim(tmp_path, monkeypatch):
    # The README's quickstart block, run as a new user would (in an empty directory).  Its
    # tip must be the cantilever's equilibrium found by `problems.cantilever` (Newton from
    # the elastica instead of continuation from zero: the same state to Newton's tolerance).
    text = (REPO / "README.md").read_text()
    block = text.split("## Quickstart", 1)[1].split("```python\n", 1)[1].split("```", 1)[0]
    monkeypatch.chdir(tmp_path)
    ns = {"__name__": "__main__"}
    exec(compile(block, "README.md[quickstart]", "exec"), ns)  # noqa: S102 (the README's own code)
    import matplotlib.pyplot as plt

    plt.close("all")
    assert (tmp_path / "tip.png").stat().st_size > 0
    sol = ns["sol"]
    assert bool(sol.converged)
    ref = problems.cantilever(8, 0.001, 90.0, start="elastica")
    np.testing.assert_allclose(sol.X[-1, 0], ref.solution.X[-1, 0], atol=1e-9)


def test_notebook_cantilever_convergence_buckling_runs():
    # last in this module: it reuses the programs compiled by the tests above (the
    # cantilever from the elastica, the N = 4, 8, 16 Timoshenko loop)
    run_notebook("cantilever_convergence_buckling")


def test_notebook_first_rod_runs():
    ns = run_notebook("first_rod", N=8)
    # the notebook's own checks, at the suite's size: converged, the autodiff derivative of the
    # tip equals its central difference (step 1e-4 of a smooth response: truncation ~1e-8)
    assert bool(ns["sol"].converged) and abs(float(ns["g"]) - float(ns["fd"])) < 1e-6 * abs(float(ns["fd"]))
