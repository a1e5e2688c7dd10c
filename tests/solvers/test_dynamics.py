"""Dynamics: mass solve, dissipation (39)-(41), conservation, frequencies (122)-(134).

Compiled integrations are expensive on 2 cores, so the tests share a few problems:
a single free-free element, a 4-element free rod thrown with spin (Tsit5 and semi-implicit
Euler), and an 8-element cantilever released from a static deflection.
"""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import cosserat_jax as cj
from cosserat_jax import _dynamics as D, paper as motion
from cosserat_jax.cli import main
from cosserat_jax.paper import cantilever_boundary, paper_rod
from helpers import figure_summary, run_notebook


def _random_state(rod, seed, scale=0.05):
    rng = np.random.default_rng(seed)
    X = np.asarray(rod.reference.nodes) + scale * rng.standard_normal(rod.reference.nodes.shape)
    V = rng.standard_normal(rod.reference.nodes.shape)
    return jnp.asarray(X), jnp.asarray(V)


def _skew(w):
    return np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


# ----------------------------------------------------------------- pure functions


@pytest.mark.parametrize("geometry", ["straight", "helix"])
def test_kinetic_energy_equals_mass_operator(geometry):
    # (11a) summed over elements against 1/2 Xdot . M Xdot with the banded M of (147):
    # two independent assemblies; float64 round-off.
    ref = (cj.straight_rod(5, 1.0, 0.1, 0.08) if geometry == "straight"
           else cj.helix_rod(5, radius=0.5, pitch=0.3, turns=0.5, height=0.05, width=0.04))
    rod = cj.make_rod(ref, inertia="integrated")
    _, V = _random_state(rod, 1)
    M = cj.mass_operator(rod).as_dense()
    v = V.reshape(-1)
    assert float(D.kinetic_energy(rod, V)) == pytest.approx(0.5 * float(v @ M @ v), rel=1e-12)


def _dense_free_mass(rod, b):
    """A^T M A on the free local components, from the dense mass (independent of the
    banded solves)."""
    R = np.asarray(b.frames_at(1.0))
    n = R.shape[0]
    M = np.asarray(cj.mass_operator(rod).as_dense()).reshape(n, 3, 3, n, 3, 3)
    Ml = np.einsum("ijab,ijbkcd,kced->ijakce", R, M, R).reshape(9 * n, 9 * n)
    fi = np.asarray(b.free_index)
    return Ml[np.ix_(fi, fi)]


def test_acceleration_matches_dense_constrained_solve():
    # The structured solves (scalar tridiagonal and 9x9-block) against a dense solve of
    # A^T M A a = A^T f on the free dofs (A^T M A assembled by `free_matrices`).
    rod = paper_rod(5, 10.0)
    b = cantilever_boundary(rod.reference, 1e5, 90.0).with_frame(3, "d1", _rot(0.3))
    X, V = _random_state(rod, 2, scale=0.01)
    X = b.full(b.reduce(X, 1.0), 1.0)  # a state that satisfies the constraints
    u, v = b.reduce(X, 1.0), b.reduce(V, 0.0)
    f_ext = b.loads  # dead loads at load factor 1, no body force
    f = f_ext - cj.internal_forces(rod, X)
    R = b.frames_at(1.0)
    f_free = jnp.einsum("njab,njb->nja", R, f).reshape(-1)[b.free_index]
    expected = np.linalg.solve(_dense_free_mass(rod, b), np.asarray(f_free))
    for scalar in (False,):  # the rotated frame rules out the scalar form
        pr = D._Problem(rod=rod, boundary=b, damping=cj.Damping(), load=lambda t: 1.0,
                        motion=lambda t: 1.0, moving=False, damped=False, scalar_mass=scalar)
        a, _ = D._acceleration(pr, D._local_mass_factor(pr, 0.0), f_ext, 0.0, u, v)
        np.testing.assert_allclose(np.asarray(a), expected, rtol=1e-10, atol=1e-10 * np.abs(expected).max())
    # scalar path on the unrotated boundary
    b0 = cantilever_boundary(rod.reference, 1e5, 90.0)
    assert D._mass_structure_is_scalar(rod, b0) and not D._mass_structure_is_scalar(rod, b)
    u0 = b0.reduce(X, 1.0)
    f0 = jnp.einsum("njab,njb->nja", b0.frames_at(1.0), f).reshape(-1)[b0.free_index]
    expected0 = np.linalg.solve(_dense_free_mass(rod, b0), np.asarray(f0))
    for scalar in (True, False):
        pr = D._Problem(rod=rod, boundary=b0, damping=cj.Damping(), load=lambda t: 1.0,
                        motion=lambda t: 1.0, moving=False, damped=False, scalar_mass=scalar)
        a, _ = D._acceleration(pr, D._local_mass_factor(pr, 0.0), f_ext, 0.0, u0, b0.reduce(V, 0.0))
        np.testing.assert_allclose(np.asarray(a), expected0, rtol=1e-10, atol=1e-10 * np.abs(expected0).max())


def test_gravity_accelerates_a_free_rod_uniformly():
    # (B.2) with uniform b*: at the stress-free reference every centroid accelerates at g
    # and the section directors not at all (the body force has no couple on them).
    rod = paper_rod(3, 10.0)
    g = jnp.array([0.0, -9.81, 0.0])
    b = cj.Boundary.free(rod.reference).gravity(g)
    pr = D._Problem(rod=rod, boundary=b, damping=cj.Damping(), load=D._Constant(jnp.asarray(1.0)),
                    motion=D._Constant(jnp.asarray(1.0)), moving=False, damped=False, scalar_mass=True)
    f_ext = jax.grad(lambda Y: cj.gravity_work(rod, Y, g))(rod.reference.nodes)
    u = b.reduce(rod.reference.nodes, 1.0)
    a, _ = D._acceleration(pr, D._local_mass_factor(pr, 0.0), f_ext, 0.0, u, jnp.zeros_like(u))
    A = np.asarray(b.full(a, 1.0) - b.full(jnp.zeros_like(a), 1.0))
    # round-off: the internal forces at the stress-free state are ~1e-16 of mu* V_e ~ 1e-8
    # [N, N m]: ~1e-9 m/s^2 on the ~26 kg node masses, ~1e-7 1/s^2 on the director inertias
    # m H^2/12 ~ 0.02 kg m^2 (measured 1.3e-9 and 1.4e-7)
    np.testing.assert_allclose(A[:, 0], np.broadcast_to(np.asarray(g), (4, 3)), atol=1e-8)
    np.testing.assert_allclose(A[:, 1:], 0.0, atol=1e-6)


def test_prescribed_motion_enters_through_the_mass_coupling():
    # Node 0's d0* is prescribed to move as (t^2) * e1 [m] (motion(t) = t^2, value e1 + ref):
    # at rest in the reference the free accelerations are -M_ff^{-1} M_fc a_c with
    # a_c = 2 e1, from the dense mass (independent of the c-term by nested jvp).
    rod = paper_rod(2, 10.0)
    X0 = rod.reference.nodes
    b = cj.Boundary.free(rod.reference).fix(0, "d0", value=X0[0, 0] + jnp.array([1.0, 0, 0]))
    pr = D._Problem(rod=rod, boundary=b, damping=cj.Damping(), load=D._Constant(jnp.asarray(1.0)),
                    motion=lambda t: t**2, moving=True, damped=False, scalar_mass=False)
    u = b.reduce(X0, 0.0)
    acc = eqx.filter_jit(D._acceleration)  # compiled: cheaper than the eager nested jvp
    a, _ = acc(pr, None, jnp.zeros_like(X0), jnp.asarray(0.0), u, jnp.zeros_like(u))
    M = np.asarray(cj.mass_operator(rod).as_dense())
    fi = np.asarray(b.free_index)
    ci = np.setdiff1d(np.arange(M.shape[0]), fi)
    a_c = np.zeros(len(ci))
    a_c[0] = 2.0  # d0*.e1 of node 0 (first constrained index)
    expected = -np.linalg.solve(M[np.ix_(fi, fi)], M[np.ix_(fi, ci)] @ a_c)
    # round-off as in the gravity test above: internal forces ~1e-16 of mu* V_e at the
    # stress-free state give up to ~3e-7 1/s^2 on the director inertias m H^2/12 ~ 0.03 kg m^2
    # (measured 1.9e-7); the coupling accelerations themselves are ~0.2-0.5
    np.testing.assert_allclose(np.asarray(a), expected, rtol=1e-10, atol=1e-6)


def _rot(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])


DAMPING = cj.Damping(eta1=2.0e5, eta2=1.0e5, eta4=3.0e2, eta5=1.0e2)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_dissipation_is_nonnegative_and_equals_39(seed):
    # sum_i t_check^i . w_i against the right side of (39) built from D and beta-dot
    # directly: d^{1/2} T_check . D + (F^T t4) . b1dot + (F^T t5) . b2dot >= 0.
    rod = cj.make_rod(cj.helix_rod(3, radius=0.5, pitch=0.3, turns=0.4, height=0.05, width=0.04))
    X, V = _random_state(rod, seed, scale=0.02)
    rate = float(cj.dissipation_rate(rod, DAMPING, X, V))
    d = cj.element_directors(X, rod.reference.elements.length)
    w = cj.element_directors(V, rod.reference.elements.length)
    total = 0.0
    for e in range(rod.n_elements):
        eref = jax.tree_util.tree_map(lambda a: a[e], rod.reference.elements)
        dm = np.stack([d[e, 1], d[e, 2], d[e, 3]], 1)
        dinv = np.linalg.inv(dm)  # rows d^i
        L = sum(np.outer(w[e, i], dinv[i - 1]) for i in (1, 2, 3))
        Dr = 0.5 * (L + L.T)
        F = dm @ np.asarray(eref.reciprocal)
        Fi = np.linalg.inv(F)
        dV = float(eref.dhalf * eref.volume)
        Dp = Dr - np.trace(Dr) / 3 * np.eye(3)
        total += dV * (2e5 * np.trace(Dr) ** 2 + 2 * 1e5 * np.sum(Dp * Dp))
        for a, eta in ((0, 3e2), (1, 1e2)):
            bdot = Fi @ (np.asarray(w[e, 4 + a]) - L @ np.asarray(d[e, 4 + a]))
            Da = np.asarray(eref.reciprocal[a])
            total += eta * dV * (Da @ Da) * bdot @ bdot
    assert rate > 0
    assert rate == pytest.approx(total, rel=1e-10)


def test_rigid_motion_dissipates_nothing():
    # (41) is objective: a rigid velocity field (translation + rotation) has D = 0 and
    # beta-dot = 0, so the dissipative couples vanish (to round-off of the O(1) rates).
    rod = paper_rod(3, 10.0)
    X, _ = _random_state(rod, 3, scale=0.02)
    V = motion.rigid_velocity(X, [0.3, -1.2, 2.0], [1.0, 2.0, 3.0])
    t = cj.dissipative_couples(rod, DAMPING, X, V)
    assert float(jnp.max(jnp.abs(t))) < 1e-9 * float(DAMPING.eta1 * rod.reference.elements.volume[0])
    assert abs(float(cj.dissipation_rate(rod, DAMPING, X, V))) < 1e-9


def test_bad_input_is_rejected():
    rod = paper_rod(2, 10.0)
    b = cantilever_boundary(rod.reference, 0.0, 90.0)
    with pytest.raises(ValueError, match="eta2"):
        cj.Damping(eta2=-1.0)
    with pytest.raises(ValueError, match="density"):
        paper_rod(2, 10.0, density=0.0)
    with pytest.raises(ValueError, match="t1"):
        D.simulate(rod, b, t1=0.0)
    with pytest.raises(ValueError, match="dt0"):
        D.simulate(rod, b, t1=1.0, dt0=-1e-3)
    with pytest.raises(ValueError, match="X0 must have shape"):
        D.simulate(rod, b, t1=1.0, X0=jnp.zeros((2, 3, 3)))
    with pytest.raises(ValueError, match="V0 must have shape"):
        D.simulate(rod, b, t1=1.0, V0=jnp.zeros((3, 3)))
    with pytest.raises(ValueError, match="dt0 is required"):
        D.simulate(rod, b, t1=1.0, solver=diffrax.SemiImplicitEuler())
    with pytest.raises(ValueError, match="undamped"):
        D.simulate(rod, b, t1=1.0, solver=diffrax.SemiImplicitEuler(), dt0=1e-5, damping=DAMPING)


# ----------------------------------------------------------------- eigen-analysis


_frequencies = cj.natural_frequencies


def _cantilever_f1(n, slenderness, inertia="paper"):
    rod = paper_rod(n, slenderness, inertia=inertia)
    b = motion.support_boundary(rod, "cantilever")
    f = float(_frequencies(rod, b, rod.reference.nodes, 0.0).frequencies_hz[0])
    return f, motion.bernoulli_euler_hz(rod, "cantilever", 1)


def test_cantilever_frequency_converges_to_bernoulli_euler():
    # L0/H = 100: shear and rotary inertia are negligible (their correction is
    # O((H/L)^2) ~ 1e-4), so f1 -> 1.8751^2/(2 pi L^2) sqrt(EI/(rho A)) as N grows.
    errs = {}
    for n in (8, 16):
        f, fbe = _cantilever_f1(n, 100.0)
        errs[n] = f / fbe - 1
    assert abs(errs[16]) < 5e-3
    assert abs(errs[8]) > abs(errs[16])
    order = np.log2(abs(errs[8]) / abs(errs[16]))
    assert 1.5 < order < 2.5  # observed ~2 (the paper's y^44 of (134) fixes only one element)
    # L0/H = 10: shear deformation and rotary inertia lower the frequency below B-E.
    f10, fbe10 = _cantilever_f1(16, 10.0)
    assert f10 < fbe10 and 0.005 < 1 - f10 / fbe10 < 0.03


def test_concrete_frequencies_equal_the_traced_eigenproblem():
    # Concrete calls pad the rod to its size bucket and solve the eigenproblem in NumPy;
    # under jit the unpadded K v = w^2 M v is traced.  An inert element has no energy and no
    # mass and the padded nodes are held, so the two agree to round-off: measured up to
    # 6e-16 |w^2|_max (N = 1..12); the bound 1e-12 |w^2|_max (the section modes make
    # |w^2|_max / w_1^2 = 1.5e5 here) leaves room for other LAPACK builds.
    rod = paper_rod(3, 10.0)
    b = motion.support_boundary(rod, "cantilever")
    concrete = cj.natural_frequencies(rod, b, rod.reference.nodes, 0.0)
    jitted = eqx.filter_jit(cj.natural_frequencies)(rod, b, rod.reference.nodes, 0.0)
    w2, w2_ref = np.asarray(concrete.omega2), np.asarray(jitted.omega2)
    np.testing.assert_allclose(w2, w2_ref, rtol=0, atol=1e-12 * np.abs(w2_ref).max())
    assert concrete.modes.shape == jitted.modes.shape == (b.n_free,) + rod.reference.nodes.shape
    # a simple eigenvalue's mode is unique up to sign (M-normalized); the square section's
    # bending pairs are degenerate, so compare the lowest axial mode
    gaps = np.diff(w2_ref)
    simple = [i for i in range(1, len(w2) - 1) if min(gaps[i - 1], gaps[i]) > 1e-3 * abs(w2_ref[i])]
    i = next(i for i in simple if motion.mode_kind(rod, jitted.modes[i]) == "axial")
    a, r = np.asarray(concrete.modes[i]), np.asarray(jitted.modes[i])
    np.testing.assert_allclose(a * np.sign(np.vdot(a, r)), r, atol=1e-9 * np.abs(r).max())


def test_diagonal_inertia_converges_more_slowly():
    # (150): the diagonal preset drops y^44 = y^55's correction (134) -- its first-mode
    # error at N = 8 is larger than the "paper" preset's.
    f_p, fbe = _cantilever_f1(8, 100.0, "paper")
    f_d, _ = _cantilever_f1(8, 100.0, "diagonal")
    assert abs(f_d / fbe - 1) > 2 * abs(f_p / fbe - 1)


def test_vibrate_labels_modes():
    out = motion.vibration(8, 100.0, support="cantilever", modes=4)
    assert sorted(out["mode_kinds"][:2]) == ["bending-1", "bending-2"]
    assert all(abs(r - 1) < 0.05 for r in out["ratio_to_bernoulli_euler"][:4])
    # the figures' summary (vibration convergence, N = 8) holds these frequencies
    row = {r["elements"]: r for r in figure_summary()["vibration"]}[8]
    # eigh round-off: eps lambda_max / lambda_1 = 3.4e-7 in omega^2 for this rod (the
    # section modes make lambda_max / lambda_1 = 1.5e9), half of it in the frequency
    np.testing.assert_allclose(out["frequencies_hz"], row["frequencies_hz"], rtol=5e-7)
    # the square section's two bending planes are degenerate: round-off orders each pair
    pairs = sorted(zip(out["mode_kinds"], out["frequencies_hz"]))
    for (kind, f), (kind_s, f_s) in zip(pairs, sorted(zip(row["mode_kinds"], row["frequencies_hz"]))):
        assert kind == kind_s and f == pytest.approx(f_s, rel=5e-7)
    free = motion.vibration(4, 10.0, support="free", modes=6)
    assert "torsion" in free["mode_kinds"]
    assert all(f > 1.0 for f in free["frequencies_hz"])  # rigid modes left out


# ----------------------------------------------------------------- time histories


@pytest.fixture(scope="module")
def element():
    rod = paper_rod(1, 10.0)  # L0/H = 10, one element, "paper" inertia
    b = cj.Boundary.free(rod.reference)
    vib = _frequencies(rod, b, rod.reference.nodes, 0.0)
    return rod, b, vib


def test_single_element_time_history_frequency(element):
    # The symmetric bending mode of one free-free element, excited with a small velocity
    # (director tilt 1e-6: linear regime), integrated over 4 periods.  The eigen value is
    # the Bernoulli-Euler frequency (131)-(133) to 1e-8 (test_element); the signal's
    # frequency from mean crossings carries the interpolation error of 50 samples per
    # period (< 1e-4), well inside the 0.5 % of the issue.
    rod, b, vib = element
    f = np.asarray(vib.frequencies_hz)
    # the first bending mode (below it: 6 rigid modes and, with k = 0.001, the soft
    # inhomogeneous section-shear mode that the hour-glass constant controls)
    kinds = [motion.mode_kind(rod, m) if fi > 1.0 else "rigid" for fi, m in zip(f, vib.modes)]
    i = kinds.index("bending-1")
    mode = vib.modes[i]  # one element: the nodes stay, the directors tilt (d1* . e3)
    scale = 1e-6 / float(jnp.max(jnp.abs(mode)))
    omega = 2 * np.pi * f[i]
    t1 = 4 / f[i]
    traj = D.simulate(rod, b, t1=t1, V0=omega * scale * mode, n_save=201)
    x = np.asarray(traj.X[:-1, 0, 1, 2])
    assert motion.signal_frequency(np.asarray(traj.ts[:-1]), x) == pytest.approx(f[i], rel=5e-3)


@pytest.fixture(scope="module")
def thrown():
    return {
        "tsit5": motion.thrown_rod(4, 10.0, t1=0.02, rtol=1e-10, atol=1e-13),
        "sie": motion.thrown_rod(4, 10.0, t1=0.02, solver=diffrax.SemiImplicitEuler(), dt0=4e-6),
        "sie_half": motion.thrown_rod(4, 10.0, t1=0.02, solver=diffrax.SemiImplicitEuler(), dt0=2e-6),
    }


def _rel_drift(a):
    a = np.asarray(a)
    return float(np.max(np.abs(a - a[0])) / np.max(np.abs(a[0])))


@pytest.mark.parametrize("which", ["tsit5", "sie"])
def test_thrown_rod_conserves_momenta(thrown, which):
    # Linear momentum is a linear invariant (exact for any Runge-Kutta method); angular
    # momentum is quadratic in (X, Xdot): exact for the symplectic Euler and to the
    # tolerance for Tsit5 at rtol = 1e-10.  Both within 1e-10 relative.
    _, traj = thrown[which]
    assert bool(traj.completed)
    assert _rel_drift(traj.momentum) < 1e-10
    assert _rel_drift(traj.angular_momentum) < 1e-10
    # the spin stretches the rod: the motion is not rigid
    assert float(jnp.max(traj.strain)) > 0


def test_blow_up_stops_with_reason_and_time(thrown):
    # Semi-implicit Euler at dt = 1e-4 s, above its stability limit 2/omega_max ~ 2.5e-5 s
    # (the cross-section modes): the run diverges, stops, and says why and when.
    rod, _ = thrown["sie"]
    b = cj.Boundary.free(rod.reference)
    X0 = rod.reference.nodes
    V0 = motion.rigid_velocity(X0, (0.0, 50.0, 5.0), (1.0, 0.0, 2.0), 0.5 * (X0[0, 0] + X0[-1, 0]))
    traj = D.simulate(rod, b, t1=0.02, X0=X0, V0=V0, solver=diffrax.SemiImplicitEuler(), dt0=1e-4,
                      rtol=1e-10, atol=1e-13, n_save=101, throw=False)
    assert not bool(traj.completed)
    assert traj.reason in (cj.DYNAMICS_RESULTS[cj.DYNAMICS_RESULTS.element_inverted],
                           cj.DYNAMICS_RESULTS[cj.DYNAMICS_RESULTS.nonfinite_state])
    assert 0 < float(traj.t_reached) < 0.02
    assert np.all(np.isfinite(np.asarray(traj.total)[np.asarray(traj.saved)]))
    with pytest.raises(RuntimeError, match=r"stopped at t = "):
        motion.thrown_rod(4, 10.0, t1=0.02, solver=diffrax.SemiImplicitEuler(), dt0=1e-4)


# slow: outside the default run (15-minute CI budget); `pytest -m slow` runs it
@pytest.mark.slow
def test_implicit_solver_conserves_and_takes_sensible_steps():
    # Kvaerno5 through `implicit_solver`: N = 2 thrown rod over 1 ms; momenta to 1e-10 and
    # energy to 1e-8 (rtol 1e-8), in well under 2000 steps (measured ~700; diffrax's
    # default chord tolerances need ~100x more)
    _, tr = motion.thrown_rod(2, 10.0, t1=0.001, solver=cj.implicit_solver(), rtol=1e-8, atol=1e-10,
                              n_save=11)
    assert bool(tr.completed) and int(tr.steps) < 2000
    assert _rel_drift(tr.momentum) < 1e-10 and _rel_drift(tr.angular_momentum) < 1e-10
    assert _rel_drift(tr.total) < 1e-8


def test_energy_drift_bounds(thrown):
    # Tsit5 (rtol 1e-10): drift ~ tolerance.  Semi-implicit Euler is first order and
    # symplectic: a bounded energy error proportional to dt (measured ratio ~2 when dt
    # halves), < 1e-5 at dt = 4e-6 s.
    e_t = _rel_drift(thrown["tsit5"][1].total)
    e_1 = _rel_drift(thrown["sie"][1].total)
    e_2 = _rel_drift(thrown["sie_half"][1].total)
    assert e_t < 1e-8
    assert e_1 < 1e-5
    assert 1.6 < e_1 / e_2 < 2.5


@pytest.fixture(scope="module")
def released():
    return motion.released_cantilever(8, 1e-4, 2.0, rtol=1e-7, atol=1e-11, samples_per_period=50)


def test_release_frequency_matches_eigen(released):
    # P/(mu* A) = 1e-4: tip deflection ~1.6 % of L, so the nonlinear frequency shift is
    # O(1e-4); mean-crossing estimate of the first-mode coordinate over 2 periods at 50
    # samples per period (linear interpolation of the crossings: < 1e-4).  The tip signal
    # carries the higher modes the release excites: within 0.5 %.
    r = released
    assert bool(r.trajectory.completed)
    assert r.frequency_hz == pytest.approx(r.eigen_frequency_hz, rel=3e-4)
    assert r.tip_frequency_hz == pytest.approx(r.eigen_frequency_hz, rel=5e-3)
    assert r.energy_drift < 1e-6


def test_damped_energy_decreases(released):
    # With (41) damping the mechanical energy K + E - W never increases and the
    # dissipated energy, the integral of (39), closes the balance.
    r = motion.released_cantilever(8, 1e-4, 2.0, rtol=1e-7, atol=1e-11, samples_per_period=50,
                                   damping=cj.Damping(eta1=1e5, eta2=1e5, eta4=1e3, eta5=1e3))
    tr = r.trajectory
    mech = np.asarray(tr.kinetic + tr.strain + tr.load_potential)
    assert np.all(np.diff(mech) <= 1e-9 * mech[0])
    assert mech[-1] < 0.9 * mech[0]
    assert np.all(np.diff(np.asarray(tr.dissipated)) >= 0)
    assert _rel_drift(tr.total) < 1e-6


def test_cli_vibrate_and_release(capsys):
    import json

    assert main(["vibrate", "--elements", "4", "--slenderness", "100", "--modes", "3", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) >= {"frequencies_hz", "bernoulli_euler_hz", "mode_kinds"}
    assert len(out["frequencies_hz"]) == 3
    assert main(["vibrate", "--elements", "0", "--slenderness", "10"]) == 2
    # same settings as the `released` fixture, so the compiled integration is reused
    assert main(["release", "--elements", "8", "--load", "0.0001", "--periods", "2", "--json",
                 "--rtol", "1e-7", "--atol", "1e-11", "--samples-per-period", "50"]) == 0
    rel = json.loads(capsys.readouterr().out)
    assert set(rel) >= {"frequency_hz", "energy_drift", "steps"}
    assert rel["frequency_hz"] == pytest.approx(rel["eigen_frequency_hz"], rel=3e-4)
    assert rel["steps"] > 100
    assert main(["release", "--elements", "4", "--load", "-1", "--periods", "2"]) == 2


def test_figures_unit_in_a_worker_process_equals_in_process(tmp_path, capsys):
    import json
    import time

    from cosserat_jax.figures import FigureOptions, run_unit

    # `figures --jobs 2` runs its units in spawned worker processes (their own JAX, float64
    # set up by the import): a unit's numbers must not depend on the process it ran in.
    # Same programs on the same machine: equal to round-off (1e-12 relative).
    assert main(["figures", "--out", str(tmp_path), "--fast", "--only", "vibration", "--jobs", "2"]) == 0
    worker = json.loads((tmp_path / "summary.json").read_text())
    assert (tmp_path / "vibration_convergence.png").stat().st_size > 0
    assert "fig8" not in worker  # --only: that unit's numbers alone
    here = run_unit("vibration", FigureOptions(out=str(tmp_path), fast=True), time.time())
    assert [r["elements"] for r in worker["vibration"]] == [r["elements"] for r in here["vibration"]] == [4, 8]
    for a, b in zip(worker["vibration"], here["vibration"]):
        np.testing.assert_allclose(a["frequencies_hz"], b["frequencies_hz"], rtol=1e-12)
    capsys.readouterr()
    assert main(["figures", "--out", str(tmp_path), "--only", "fig99"]) == 2
    assert "--only" in capsys.readouterr().err
    assert main(["figures", "--out", str(tmp_path), "--jobs", "0"]) == 2


def test_notebook_dynamics_runs():
    # last in this module: it reuses the programs compiled by the tests above
    run_notebook("dynamics")
