"""The closed-form elastica (`cosserat_jax._elliptic`): its elliptic functions against
SciPy's, its equilibria against the shooting solution and classical closed forms."""

import math

import numpy as np
import pytest
from scipy import special

from cosserat_jax import elastica
from cosserat_jax._elastica import closed_form as ell
from helpers import exact_vertical_elastica


def test_elliptic_integrals_and_amplitude_match_scipy():
    rng = np.random.default_rng(1)
    m = np.concatenate([rng.uniform(0.0, 0.999999, 300), [0.0, 0.5, 1 - 1e-12]])
    phi = rng.uniform(-8.0, 8.0, m.size)  # beyond +-pi/2: the half-period reduction
    # Carlson's duplication to 4^-32 and its series: round-off, ~1e-15 relative
    np.testing.assert_allclose(ell.ellipk(m), special.ellipk(m), rtol=2e-15)
    # E = R_F - (m/3) R_D: near m = 1 both terms grow like ln(4/k'), E -> 1 (cancellation)
    np.testing.assert_allclose(ell.ellipe(m), special.ellipe(m), rtol=1e-14)
    np.testing.assert_allclose(ell.ellipkinc(phi, m), special.ellipkinc(phi, m), rtol=2e-14, atol=1e-15)
    np.testing.assert_allclose(ell.ellipeinc(phi, m), special.ellipeinc(phi, m), rtol=2e-14, atol=1e-15)
    u = rng.uniform(-25.0, 25.0, 200)
    for mm in (0.0, 0.3, 0.9, 0.999999):
        # the AGM's descending recursion: round-off of the angle, ~|u| eps
        np.testing.assert_allclose(ell.jacobi_am(u, mm), special.ellipj(u, mm)[3], rtol=0, atol=1e-13)


@pytest.mark.parametrize("q", [1.0, 5.0, 10.0])
def test_branch_one_is_the_elliptic_integral_solution(q):
    # an independent route: the tip angle by SciPy's brentq on the length condition
    x1, x3, thL, k0 = exact_vertical_elastica(q)
    el = ell.elastica_exact(q, 1.0, 1.0, 90.0)
    assert bool(el.converged)
    # both closed forms to round-off (brentq's xtol 1e-15 on the tip angle)
    assert float(el.tip[0]) == pytest.approx(x1, abs=1e-12)
    assert float(el.tip[2]) == pytest.approx(x3, abs=1e-12)
    assert float(el.tip_angle) == pytest.approx(thL, abs=1e-12)
    assert float(el.kappa0) == pytest.approx(k0, rel=1e-12)
    # the centreline is a unit-speed curve whose tangent angle is theta
    s = np.asarray(el.s)
    dx1, dx3 = np.gradient(np.asarray(el.x1), s), np.gradient(np.asarray(el.x3), s)
    th = np.asarray(el.theta)[1:-1]
    # central differences at h = 0.01: O(h^2 theta''') ~ 1e-3 * q
    np.testing.assert_allclose(dx1[1:-1], np.sin(th), atol=2e-4 * q)
    np.testing.assert_allclose(dx3[1:-1], np.cos(th), atol=2e-4 * q)


@pytest.mark.parametrize("q, alpha", [(24.0, 90.0), (5.0, 45.0), (30.0, 135.0), (7.0, 0.0), (3.0, -60.0)])
def test_every_mode_is_an_equilibrium_of_the_shooting_problem(q, alpha):
    # each closed-form equilibrium, used as the shooting guess, is what shooting converges
    # to: the same clamp curvature and centreline (shooting: diffrax at rtol = atol = 1e-13)
    sols = [t for t in ell.mode_solutions(q, alpha) if t[0] >= 0]
    assert sols
    for j, k, k0 in sols[:3]:
        ex = ell.elastica_exact(q, 1.0, 1.0, alpha, kappa0_guess=k0)
        sh = elastica(q, 1.0, 1.0, alpha, kappa0_guess=k0)
        assert bool(sh.converged)
        assert float(ex.kappa0) == pytest.approx(float(sh.kappa0), rel=1e-9, abs=1e-9)
        for a, b in ((ex.x1, sh.x1), (ex.x3, sh.x3), (ex.theta, sh.theta)):
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), atol=1e-9)


def test_curled_curve_meets_closed_forms_and_folds():
    # vertical force: modes 1 and 2 join at kappa0 = 0 where sqrt(q) = 2 K(1/2), i.e.
    # q = Gamma(1/4)^4 / (4 pi) (K(1/2) = Gamma(1/4)^2 / (4 sqrt(pi)))
    q_join = math.gamma(0.25) ** 4 / (4 * math.pi)
    curves = ell.branch_curves(24.0, 90.0)
    (curled,) = curves["curled"]
    i = np.argmin(np.abs(curled["tau"]))
    # (cos psi0 at psi0 = arcsin(1) = pi/2: 6e-17, times 2 k sqrt(q))
    assert curled["tau"][i] == 0.0 and abs(curled["kappa0"][i]) < 1e-15
    assert curled["q"][i] == pytest.approx(q_join, rel=1e-14)
    # its single fold is the load minimum: two equilibria of the curve just above it, none below
    (fold,) = curled["folds"]
    assert fold["q"] < q_join
    near = lambda q: [t for t in ell.mode_solutions(q, 90.0) if t[0] in (1, 2)]
    assert len(near(fold["q"] * (1 + 1e-6))) == 2 and len(near(fold["q"] * (1 - 1e-6))) == 0
    # the paper's rod: P/(mu* A) = q E*I*/(mu* A L0^2) ~ 0.0215 (the paper: "about 0.022")
    EI = 2.5e10 * 0.1**4 / 12
    assert 0.0215 < fold["q"] * EI / 1e8 < 0.0216
    assert curves["I"]["q"].max() <= 24.0 and np.all(np.diff(curves["I"]["q"]) > 0)
    # compressive force: mode 0 leaves the straight state at the Euler load q = pi^2 / 4
    buckled = ell.branch_curves(10.0, 0.0)["I"]
    assert buckled["q"].min() == pytest.approx(np.pi**2 / 4, rel=1e-12)
    assert ell.elastica_exact(2.0, 1.0, 1.0, 0.0).kappa0 == 0.0  # below it: straight
    assert ell.elastica_exact(2.0, 1.0, 1.0, 0.0, mode=0).converged.item() is False


def test_bad_input_names_the_field():
    with pytest.raises(ValueError, match="P"):
        ell.elastica_exact(-1.0, 1.0)
    with pytest.raises(ValueError, match="alpha_deg"):
        ell.elastica_exact(1.0, 1.0, 1.0, 180.0)
    with pytest.raises(ValueError, match="n_points"):
        ell.elastica_exact(1.0, 1.0, n_points=1)
    # beyond the moduli grid (k' >= 1e-6: sqrt(q) up to ~14 on branch I) it says so
    with pytest.raises(ValueError, match="beyond the closed form's range for mode 0"):
        ell.elastica_exact(400.0, 1.0)
    # where the Newton starts need it there, the shooting solution takes over
    from cosserat_jax import paper as problems

    start = problems.elastica_start(250.0, 1.0, 1.0, 90.0, 11)
    assert bool(start.converged) and start.x1.shape == (11,)
    assert float(start.kappa0) == float(elastica(250.0, 1.0, 1.0, 90.0, n_points=11).kappa0)
