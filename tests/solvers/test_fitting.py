"""Issue 6: fitting the constants with optax -- the worked cases of `cosserat_jax.calibration`.

Cases (a) (noise-free: constants to 1e-6; noisy: the fit equals the independent
Gauss-Newton minimiser to 1e-8), (b) (the N = 4 error against N = 8 falls tenfold) and (c)
(``y^44`` = Eq. (134) to 1e-6) are asserted by `notebooks/fitting.ipynb`, which the suite
executes and which runs them anyway; this file has (d) and the failure paths.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import optax
import pytest

import cosserat_jax as cj
from cosserat_jax import fit, paper as calibration, paper as problems
from helpers import run_notebook

N = 2


def test_fit_k3_to_saint_venant_stiffness_recovers_eq_116():
    """Case (d): k3 from the linear torsional stiffness mu* J / L0 of a clamped N = 2 rod."""
    # J of the square from the classical series: 0.140577 a^4 (Timoshenko & Goodier, Table)
    assert abs(calibration.saint_venant_torsion_constant(1.0, 1.0) / 0.140577 - 1) < 1e-5
    res = calibration.fit_torsion_k3(2)
    assert res.converged, res.message
    # (116) gives the Saint-Venant stiffness exactly (113); the fit matches it to the loss
    # tolerance 1e-26 -> ~1e-13 in the stiffness
    assert res.relative_error["k3"] < 1e-8


def test_fit_stops_on_unconverged_equilibrium():
    ref = cj.straight_rod(N)
    base = cj.make_rod(ref)
    b = problems.cantilever_boundary(ref, 1e8, 90.0)  # P/(mu* A) = 1, far beyond reach

    def observable(p):
        rod = eqx.tree_at(lambda r: r.psi, base, cj.PaperPsi(base.psi.k.at[:, 0].mul(p["k1"])))
        sols = jax.vmap(lambda lam: cj.solve_equilibrium(
            rod, b, load=lam, stepping=cj.LoadStepping(steps=1, adaptive=False, max_newton=3), check=None,
            throw=False))(jnp.array([1e-7, 1.0]))
        return sols.X[:, -1, 0, 0], sols.converged

    res = fit(observable, {"k1": jnp.asarray(1.0)}, jnp.array([1e-3, 0.5]), optax.adam(1e-3), steps=3)
    assert not res.converged
    assert res.message == "iteration 0: the equilibrium of load case(s) [1] did not converge"
    with pytest.raises(cj.FitError, match="load case"):
        fit(observable, {"k1": jnp.asarray(1.0)}, jnp.array([1e-3, 0.5]), optax.adam(1e-3),
            steps=3, raise_on_failure=True)


def test_attached_equilibrium_carries_the_implicit_derivative():
    # `attach_equilibrium` (what case (b)'s fit differentiates, with `prepare` solving the
    # equilibria apart) against finite differences of the solve itself
    base = problems.paper_rod(4)
    unit = float(base.material.mu) * float(base.reference.area)
    b = problems.cantilever_boundary(base.reference, 4e-4 * unit, 90.0)
    rod_with = lambda s: eqx.tree_at(lambda r: r.psi, base, cj.PaperPsi(base.psi.k.at[:, 0].mul(s)))
    solve = lambda s: cj.solve_equilibrium(rod_with(s), b, stepping=cj.LoadStepping(steps=4), check=None)
    X = solve(1.0).X
    tip = lambda s: cj.attach_equilibrium(rod_with(s), b, X)[-1, 0, 0]
    assert float(tip(1.0)) == float(X[-1, 0, 0])  # the value is the state given
    g = float(jax.grad(tip)(1.0))
    # Richardson on central differences, h = 0.02 and 0.01: truncation O(h^4) ~ 1e-9, the
    # solves' tolerance 1e-10 over h ~ 1e-8 (relative)
    D = lambda h: (float(solve(1 + h).X[-1, 0, 0]) - float(solve(1 - h).X[-1, 0, 0])) / (2 * h)
    fd = (4 * D(0.01) - D(0.02)) / 3
    assert g == pytest.approx(fd, rel=1e-6)
    assert abs(g) > 1e-6 * abs(float(X[-1, 0, 0]))  # a derivative that can fail the check
    with pytest.raises(ValueError, match="prepare"):
        fit(lambda p, aux: (p["k"], True), {"k": jnp.asarray(1.0)}, jnp.ones(()), optax.adam(1e-3),
            prepare=lambda p: None)


def test_notebook_fitting_runs():
    # last in this module: it reuses the programs compiled by the tests above
    ns = run_notebook("fitting")
    # case (a) as the notebook writes it out: noise-free, the truth to 1e-6 (the loss reaches
    # ~1e-26); with noise, the Gauss-Newton minimiser to 1e-8 (L-BFGS stops when its step
    # vanishes, ~1e-10 from it) and O(noise) from the truth for the well-seen k1, k3
    for k, v in ns["true"].items():
        assert abs(float(ns["fit_clean"].params[k]) / v - 1) < 1e-6
        assert abs(float(ns["fit_noisy"].params[k]) / ns["gn"][k] - 1) < 1e-8
    for k in ("k1", "k3"):
        assert 1e-6 < abs(float(ns["fit_noisy"].params[k]) / ns["true"][k] - 1) < 1e-2
