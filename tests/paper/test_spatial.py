"""Issue 7: 3-D problems with classical answers (Greenhill's twisted rod, the helical spring)
and curved references in dynamics."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import cosserat_jax as cj
from cosserat_jax import paper as S, paper as motion


@pytest.fixture(scope="module")
def critical():
    return {n: S.critical_twist(n) for n in (8, 16)}


def test_critical_twist_converges_to_greenhill(critical):
    # Greenhill, both ends clamped, no axial force, isotropic section:
    # T_cr = 8.9868 E I / L, i.e. an end twist phi_cr = 8.9868 E I / (G J) (13.32 rad here).
    # L/H = 100.  Measured errors (benchmarks/spatial_study.py): +5.88 % (N = 8), +1.77 %
    # (16), +0.42 % (32), +0.079 % (64): second order.  The Richardson value from N = 8, 16
    # removes the O(1/N^2) term; the O(1/N^3) rest, from the N = 32 and 64 values, is 0.4 %.
    e = {n: critical[n]["ratio"] - 1 for n in critical}
    assert all(critical[n]["converged"] for n in critical)
    assert 0 < e[16] < 0.025
    assert 3.0 < e[8] / e[16] < 5.0
    richardson = e[16] - (e[8] - e[16]) / 3
    assert abs(richardson) < 6e-3


def _clamped_critical_torque(tension):
    """The lowest end torque ``M L / (E I)`` at which a straight rod clamped at both ends
    under the axial tension ``T L^2 / (E I)`` buckles, from the linearised Kirchhoff
    equation ``B w'''' - i M w''' - T w'' = 0`` for the lateral deflection ``w = x + i y``:
    ``w = c1 + c2 z + c3 e^(m1 z) + c4 e^(m2 z)`` with ``B m^2 - i M m - T = 0``, and the
    four clamped conditions' determinant, made real by ``e^(-i M L / 2B) / (m1 - m2)``,
    vanishes (B = L = 1 here; 8.9868 without tension, Greenhill's)."""
    from scipy.optimize import brentq

    def det(m):
        s = np.sqrt(complex(4 * tension - m * m))
        r1, r2 = (s + 1j * m) / 2, (-s + 1j * m) / 2
        e1, e2 = np.exp(r1), np.exp(r2)
        A = np.array([[1, 0, 1, 1], [0, 1, r1, r2], [1, 1, e1, e2], [0, 1, r1 * e1, r2 * e2]])
        return (np.linalg.det(A) / s * np.exp(-0.5j * m)).real

    ms = np.linspace(0.5, 40.0, 4000)
    k = np.flatnonzero(np.diff(np.sign([det(m) for m in ms])))[0]
    return brentq(det, ms[k], ms[k + 1], xtol=1e-14)


def test_a_held_tension_raises_the_critical_twist_as_the_clamped_kirchhoff_rod_s():
    # T L^2/(E I) = 10, held by `load(..., ramp=False)` while the load factor turns the end:
    # the linear theory's critical torque is 10.43 E I / L (14 % above Greenhill's 8.99).
    # The model's critical twist, as the torque G J phi / L of linear torsion, measured
    # -2.9 % (N = 8), -0.13 % (16), -0.093 % (32) from it: the discretisation's part falls
    # fast, and the converged model sits ~0.1-0.2 % below the linear theory (a finite
    # twist, surface shear strain 0.08, and the material's nonlinearity: cosseratbench's
    # twist test sees 2.1e-3).  Bound 0.5 % at N = 16, where Greenhill's 8.99 is 14 % off.
    oracle = _clamped_critical_torque(10.0)
    assert oracle == pytest.approx(10.4289, abs=1e-4)
    assert _clamped_critical_torque(1e-9) == pytest.approx(8.9868, abs=1e-4)
    r = S.critical_twist(16, tension=10.0)
    tr = S.twisted_rod(16, tension=10.0)
    EI, GJ = S.section_stiffnesses(tr.rod)
    assert r["converged"]
    assert r["phi_c"] * GJ / EI == pytest.approx(oracle, rel=5e-3)
    # the tension is held along the twist: near the critical twist the sliding end still
    # carries T (to the solve's residual, 1e-10 of the scale)
    phi = 0.99 * r["phi_c"]
    sol = cj.solve_equilibrium(tr.rod, tr.boundary, load=phi, stepping=cj.LoadStepping(steps=20))
    force = np.asarray(cj.section_forces(tr.rod, sol.X)["force"])
    np.testing.assert_allclose(force[-1], [0.0, 0.0, tr.tension], atol=1e-8 * tr.tension)
    # and the end torque is the twist's, stiffened by the twist per element (0.9 rad here)
    assert 1.0 < S.end_torque(tr, sol.X, phi) / (GJ * phi) < 1.5


# the buckled branch is followed down to this fraction of phi_cr (deflection ~0.05 L)
STOP = 1.04


@pytest.fixture(scope="module")
def postbuckled():
    return S.twisted_postbuckling(8, STOP)


def test_buckled_branch_leaves_the_straight_path_at_the_critical_twist(postbuckled, critical):
    r = postbuckled
    b, tr = r["buckled"], r["problem"]
    # the gauge (middle node held in x2 = 0) leaves the critical twist unchanged: the
    # bifurcation on the gauged path is the ungauged eigenvalue root (both located to 1e-6)
    assert r["bifurcation"].lam == pytest.approx(critical[8]["phi_c"], rel=1e-5)
    assert b.path.completed and b.lam[-1] == pytest.approx(STOP * tr.phi_greenhill, rel=1e-12)
    defl = S.lateral_deflection(b.X)
    assert defl[0] < 1e-8 and np.all(np.diff(defl) > 0)
    # subcritical with a sliding end: the twist falls as the rod coils and shortens, and
    # under twist control every buckled state has exactly one negative eigenvalue
    assert np.all(np.diff(b.lam) <= 1e-9 * tr.phi_greenhill)
    assert np.all(np.diff(b.X[:, -1, 0, 2]) < 1e-12)
    assert np.all(np.sum(b.eigenvalues[1:] < 0, axis=1) == 1)


def test_buckled_states_are_helical_and_need_no_gauge_force(postbuckled):
    r = postbuckled
    b, tr = r["buckled"], r["problem"]
    X = b.X[-1]
    # a helix about the axis: the interior centroids wind monotonically around it
    theta = np.unwrap(np.arctan2(X[1:-1, 0, 1], X[1:-1, 0, 0]))
    assert np.all(np.diff(theta) > 0) or np.all(np.diff(theta) < 0)
    # The gauge picks one member of the buckled family turned about the axis; the force it
    # exerts would vanish if that family were exact.  With hour-glass control the square
    # element is slightly anisotropic (k4..k6 are not an isotropic quadratic form), so the
    # force is not zero, but it is third order in the deflection (measured slope 3.2): the
    # gauged branch has the free problem's tangent and curvature at the bifurcation.
    gauge = jax.jit(jax.vmap(lambda Y, lam: jax.grad(
        lambda Z: cj.total_potential(tr.rod, tr.boundary, Z, lam))(Y)[4, 0, 1]))
    G = np.abs(np.asarray(gauge(jnp.asarray(b.X), jnp.asarray(b.lam))))
    d = S.lateral_deflection(b.X)
    i, j = np.searchsorted(d, 0.005), np.searchsorted(d, 0.015)
    slope = np.log(G[j] / G[i]) / np.log(d[j] / d[i])
    assert 2.5 < slope < 3.5


def test_helical_spring_small_load_stiffness_matches_the_classical_formula():
    # Timoshenko's formula with the pitch angle (helical_spring_compliance); wire side
    # H = R/10, pitch angle 4.5 deg, 2 turns, 32 elements per turn.  Measured ratio 0.99698
    # (N = 64); 0.9773 at N = 32 and 1.0018 at N = 128 (second order in the element angle),
    # limit ~1.003: the formula's own neglected terms (direct shear J/(A R^2) = 0.14 %, wire
    # curvature (H/R)^2) -- inside the 1 %.
    spring = S.helical_spring(64)
    out = S.spring_stiffness_ratio(spring)
    assert out["ratio"] == pytest.approx(1.0, abs=0.01)
    # the close-coiled limit 2 pi R^3 n / (G J) differs from the pitch formula by 0.1 %
    _, GJ = S.section_stiffnesses(spring.rod)
    close = 2 * np.pi * 0.1**3 * 2.0 / GJ
    assert out["compliance"] == pytest.approx(close, rel=0.01)
    # the load point's deflection is 1e-3 R by construction
    assert out["compliance"] * spring.force == pytest.approx(1e-4, rel=0.01)


def test_curved_references_in_dynamics():
    # A clamped quarter arc, started in its lowest mode with a small velocity, oscillates
    # at the eigen frequency of K v = w^2 M v and conserves energy.  (That a stress-free
    # curved reference carries no forces, so stays at rest, is tested in test_problem_file.)
    # (section 0.1 m on a 1.57 m arc, like the paper's L0/H = 10 rods: an explicit
    # integrator's step is set by the stiff section modes, so a slenderer arc costs more)
    arc = cj.make_rod(cj.arc_rod(4, 1.0, np.pi / 2, 0.1, 0.1), k=cj.HOURGLASS_CONTROL_K)
    ba = cj.Boundary.free(arc.reference).clamp(0)
    vib = cj.natural_frequencies(arc, ba, arc.reference.nodes, 0.0)
    f1 = float(vib.frequencies_hz[0])
    mode = vib.modes[0]
    scale = 1e-3 / float(jnp.max(jnp.abs(mode[:, 0])))  # motion 1e-3 R: linear regime
    traj = cj.simulate(arc, ba, t1=2 / f1, V0=2 * np.pi * f1 * scale * mode, n_save=101,
                       rtol=1e-7, atol=1e-11)
    tip = np.asarray(traj.X[:, -1, 0])
    k = int(np.argmax(np.ptp(tip, axis=0)))
    # 50 samples per period, mean-level crossings: interpolation error < 1e-4; nonlinear
    # frequency shift at this amplitude O(1e-6); rtol 1e-7 phase error well below 1e-4
    assert motion.signal_frequency(np.asarray(traj.ts), tip[:, k]) == pytest.approx(f1, rel=1e-3)
    total = np.asarray(traj.total)
    # Tsit5 at rtol 1e-7 over two periods (measured 3e-7 at N = 8), the bound of the straight
    # released cantilever in test_dynamics
    drift = np.max(np.abs(total - total[0])) / np.max(np.asarray(traj.kinetic))
    assert drift < 1e-6


def test_switch_branch_needs_a_bifurcation():
    tr = S.twisted_rod(2)
    fold = cj.SpecialPoint("fold", 1.0, 1e-6, 0, 0, np.zeros(tr.boundary.n_free))
    with pytest.raises(ValueError, match="must be a bifurcation"):
        cj.switch_branch(tr.rod, tr.boundary, fold, lam_stop=2.0)


def test_notebook_spatial_and_export_runs():
    from helpers import run_notebook

    ns = run_notebook("spatial_and_export", N_ARC=8)
    assert bool(ns["big"].converged) and (ns["out"] / "arc.vtp").exists()


@pytest.mark.slow
def test_a_twisted_rod_under_tension_loops_onto_itself_and_locks():
    # Issue 28 use (b), N = 32, T L^2 / (E I) = 36 (about 4 min; the plateau beyond needs
    # some 3000 points: benchmarks/bench_plectoneme.py).  Past the bifurcation the rod
    # unwinds (unstable under twist control) and writhes into a loop; where the loop closes
    # on itself the path turns (a fold) onto a stable stretch.
    out = S.plectoneme(32, 36.0, max_points=450)
    tr, br, M = out["problem"], out["branch"], out["torque"]
    EI, GJ = S.section_stiffnesses(tr.rod)
    phi = np.asarray(br.lam)
    i = int(np.argmin(phi))
    assert 50 < i < len(phi) - 100  # the fold lies inside the path, with a stretch beyond
    stable = np.asarray(br.stable)
    assert not np.any(stable[1:i]) and np.all(stable[i + 2:])
    # no interpenetration at any point; the loop closed (a pair inside d_hat) beyond the fold
    gap = np.asarray(br.contact.min_gap)
    assert np.all(gap > 0) and np.all(np.asarray(br.contact.active_contacts)[i + 2:] >= 1)
    assert int(np.max(np.asarray(br.contact.active_contacts))) <= out["contact"].coupled_pairs
    # Where the loop closes, nearly all of the twist has gone into writhe: Lk = Tw + Wr with
    # Lk = phi / 2 pi and Tw = M L / (2 pi G J), and a closed loop carries one turn of writhe
    # (Coyne; Thompson and Champneys), less by its thickness and the discretisation: 0.978
    # at N = 16, 0.972 at N = 32 (measured); 5 %.
    writhe = (phi[i] - M[i] / GJ) / (2 * np.pi)
    assert writhe == pytest.approx(1.0, abs=0.05)
    # a locked loop stores further twist as twist: dM/dphi = G J / L, stiffened by 4-6 % at
    # this twist per element (0.3 rad: `end_torque`); 10 %
    tail = slice(i + (len(phi) - i) // 2, None)
    slope = np.polyfit(phi[tail], M[tail], 1)[0]
    assert slope / GJ == pytest.approx(1.0, abs=0.1)
