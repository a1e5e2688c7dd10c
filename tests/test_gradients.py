"""Issue 6: implicit differentiation through equilibria, vmap(grad), fitting with optax."""

import json

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

import cosserat_jax as cj
from cosserat_jax import problems
from cosserat_jax._fit import fit
from cosserat_jax._vibration import natural_frequencies
from cosserat_jax.cli import main

P0 = {"load": jnp.asarray(0.0002), "k": jnp.asarray(0.001), "k1": jnp.asarray(0.0),
      "k3": jnp.asarray(0.0), "mu": jnp.asarray(1e10), "nu": jnp.asarray(0.25),
      "height": jnp.asarray(0.1)}
N = 2
WRT = ("load", "k1", "mu", "height")  # the CLI test below asks for the same: one compilation
FORCE = float(P0["load"] * P0["mu"] * P0["height"] ** 2)  # [N], held fixed for mu and height


def forward(p):
    """Tip and kappa(0) with the sensitivity command's convention: ``load`` scales the
    force, ``mu`` and ``height`` change at fixed force."""
    q = dict(p, load=FORCE * p["load"] / P0["load"] / (p["mu"] * p["height"] ** 2))
    tip, k0, ok = problems.cantilever_observables(q, n_elements=N)
    return np.concatenate([np.asarray(tip), [float(k0)]]), bool(ok)


def test_implicit_gradients_match_central_differences():
    out = problems.cantilever_sensitivity(N, float(P0["load"]), 90.0, WRT)
    assert out["converged"]
    for name in WRT:
        # relative step 1e-4 (absolute 1e3 Pa for the k1 increment, k1 ~ 2e8 Pa): central
        # differences err O(h^2) ~ 1e-8 and the Newton tolerance (1e-10 on the scaled
        # residual) contributes ~1e-12/h ~ 1e-8; both far below the 1e-6 required
        h = 1e3 if name == "k1" else 1e-4 * float(P0[name])
        (f_up, ok_up), (f_dn, ok_dn) = (forward(dict(P0, **{name: P0[name] + s * h})) for s in (1, -1))
        assert ok_up and ok_dn
        fd = (f_up - f_dn) / (2 * h)
        ad = np.array(out["d_tip"][name] + [out["d_kappa0"][name]])
        # noise floor of the difference quotient: solution error (~1e-12 relative after
        # Newton) of the O(1) observables divided by h; components below it are ~0
        floor = 1e-12 * np.max(np.abs(f_up)) / h
        np.testing.assert_allclose(ad, fd, rtol=1e-6, atol=floor)


@eqx.filter_jit
def observe(p):
    tip, k0, ok = problems.cantilever_observables(p, n_elements=N)
    return jnp.concatenate([tip[::2], k0[None]]), ok


def test_vmap_grad_over_loads_equals_per_load():
    loads = jnp.array([0.0001, 0.0002, 0.0003])

    def tip_x(load, k1):
        p = dict(P0, load=load, k1=k1)
        return observe(p)[0][0]

    g_batch = jax.vmap(jax.grad(tip_x, argnums=(0, 1)), in_axes=(0, None))(loads, jnp.asarray(0.0))
    for i, lo in enumerate(loads):
        g = jax.grad(tip_x, argnums=(0, 1))(lo, jnp.asarray(0.0))
        np.testing.assert_allclose([g_batch[0][i], g_batch[1][i]], g, rtol=1e-10)
    # reverse mode (here) agrees with forward mode (the sensitivity command) at P0
    out = problems.cantilever_sensitivity(N, float(P0["load"]), 90.0, WRT)
    np.testing.assert_allclose([g_batch[0][1], g_batch[1][1]],
                               [out["d_tip"]["load"][0], out["d_tip"]["k1"][0]], rtol=1e-9)


def test_fit_recovers_known_constants_noise_free():
    """Case (a): k1, k3, k4 recovered to 1e-6 from synthetic data of the model itself.

    Data (N = 2, one combined load below the branch-I limit): tip and clamp-section
    stretch under a vertical force (k1, k4) and the end twist under a torque (k3)."""
    ref = cj.straight_rod(2, 1.0, 0.1, 0.1)
    base = cj.make_rod(ref)
    e1, e2 = jnp.eye(3)[0], jnp.eye(3)[1]
    # P/(mu* A) = 3e-4 (mu* A = 1e8 N) and an end torque of 2 kN m as director couples
    b = (problems.cantilever_boundary(ref, 3e4, 90.0)
         .load(-1, "d1", -2e3 * e2).load(-1, "d2", 2e3 * e1))

    def observable(p):
        k = base.psi.k.at[:, 0].mul(p["k1"]).at[:, 2].mul(p["k3"]).at[:, 3].mul(p["k4"])
        rod = eqx.tree_at(lambda r: r.psi, base, cj.PaperPsi(k))
        sol = cj.solve_equilibrium(rod, b, load=1.0, load_steps=4, throw=False, check_tangent=False)
        pred = jnp.stack([sol.X[-1, 0, 0], sol.X[-1, 0, 2], jnp.linalg.norm(sol.X[0, 1]), sol.X[-1, 1, 1]])
        return pred, sol.converged[None]

    true = {"k1": jnp.asarray(1.3), "k3": jnp.asarray(0.8), "k4": jnp.asarray(0.7)}
    target, ok = eqx.filter_jit(observable)(true)
    assert bool(np.all(ok))
    p0 = {"k1": jnp.asarray(1.0), "k3": jnp.asarray(1.0), "k4": jnp.asarray(1.0)}
    res = fit(observable, p0, target, steps=60, tol=1e-26)
    assert res.converged, res.message
    for key in true:
        assert abs(float(res.params[key]) / float(true[key]) - 1) < 1e-6, (key, res.params)
    assert res.loss_history[-1] < res.loss_history[0]


def test_fit_y44_recovers_eq_134():
    """Case (c): fit y^44 so that one element's bending frequency is Bernoulli-Euler's (132)."""
    H, W, L = 0.1, 0.1, 1.0
    ref = cj.straight_rod(1, L, H, W)
    base = cj.make_rod(ref, inertia="integrated")
    b = cj.Boundary.free(ref)
    E = float(base.material.young)
    target = E * H**2 / (12 * float(base.density)) * (cj.BEAM_FREE_FREE_K / L) ** 4  # (132)
    p = np.zeros((2, 3, 3))
    p[0, 1, 2], p[1, 1, 2] = 1.0, -1.0  # symmetric bending pattern (125)

    def observable(params):
        y = base.inertia.at[:, 4, 4].set(params["y44"] * 1e-4)
        rod = eqx.tree_at(lambda r: r.inertia, base, y)
        vib = natural_frequencies(rod, b, ref.nodes, 0.0)
        overlap = jnp.abs(jnp.einsum("mijk,ijk->m", vib.modes, jnp.asarray(p)))
        w2 = vib.omega2[jnp.argmax(overlap)]
        return jnp.atleast_1d(w2 / target), jnp.asarray(True)

    res = fit(observable, {"y44": jnp.asarray(H**2 * L**2 / 144 * 1e4)}, jnp.ones(1),
              steps=100, tol=1e-24)
    assert res.converged, res.message
    y44 = float(res.params["y44"]) * 1e-4
    assert abs(y44 / (L / cj.BEAM_FREE_FREE_K) ** 4 - 1) < 1e-6  # Eq. (134)


def test_fit_stops_on_unconverged_equilibrium():
    ref = cj.straight_rod(N)
    base = cj.make_rod(ref)
    b = problems.cantilever_boundary(ref, 1e8, 90.0)  # P/(mu* A) = 1, far beyond reach

    def observable(p):
        rod = eqx.tree_at(lambda r: r.psi, base, cj.PaperPsi(base.psi.k.at[:, 0].mul(p["k1"])))
        sols = jax.vmap(lambda lam: cj.solve_equilibrium(
            rod, b, load=lam, load_steps=1, adaptive=False, max_newton=3, throw=False,
            check_tangent=False))(jnp.array([1e-7, 1.0]))
        return sols.X[:, -1, 0, 0], sols.converged

    res = fit(observable, {"k1": jnp.asarray(1.0)}, jnp.array([1e-3, 0.5]), optax.adam(1e-3), steps=3)
    assert not res.converged
    assert res.message == "iteration 0: the equilibrium of load case(s) [1] did not converge"
    with pytest.raises(cj.FitError, match="load case"):
        fit(observable, {"k1": jnp.asarray(1.0)}, jnp.array([1e-3, 0.5]), optax.adam(1e-3),
            steps=3, raise_on_failure=True)


def test_cli_sensitivity_contract(capsys):
    # the settings of test_implicit_gradients_match_central_differences (compiled once)
    code = main(["sensitivity", "--elements", str(N), "--load", "0.0002", "--angle", "90",
                 "--wrt", ",".join(WRT), "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0
    assert set(out) >= {"tip", "kappa0", "d_tip", "d_kappa0"}
    assert set(out["d_tip"]) == set(WRT) and len(out["d_tip"]["k1"]) == 3
    assert out["d_tip"]["load"][0] > 0 and out["d_tip"]["k1"][0] < 0
    assert main(["sensitivity", "--elements", "2", "--load", "0.0002", "--wrt", "bogus"]) == 2


def test_gradient_through_dynamics_matches_central_differences():
    """Issue 6 item 2: d/d(y^44) of a time-history observable through diffrax (forward mode).

    One free-free element vibrating in its symmetric bending pattern (125); observable: the
    first node's director tilt d1* . e3 after 250 semi-implicit Euler steps (about half a
    period; fixed dt, so the discrete map is smooth in the parameter).  Central differences
    with relative step 1e-4: truncation O(h^2) ~ 1e-8 relative; round-off of the O(1)
    directors (~1e-15 absolute) / h against a derivative ~1e-4: ~1e-7; tolerance 1e-6."""
    import diffrax

    ref = cj.straight_rod(1, 1.0, 0.1, 0.1)
    base = cj.make_rod(ref)
    b = cj.Boundary.free(ref)
    V0 = jnp.zeros((2, 3, 3)).at[0, 1, 2].set(0.1).at[1, 1, 2].set(-0.1)  # tilt ~1e-4 rad
    y0 = float(base.inertia[0, 4, 4])

    def tilt(scale):
        y = base.inertia.at[:, 4, 4].mul(scale).at[:, 5, 5].mul(scale)
        rod = eqx.tree_at(lambda r: r.inertia, base, y)
        tr = cj.simulate(rod, b, t1=2.5e-3, V0=V0, solver=diffrax.SemiImplicitEuler(), dt0=1e-5,
                         n_save=2, adjoint=diffrax.ForwardMode(), throw=False)
        return tr.X[-1, 0, 1, 2]

    one = jnp.asarray(1.0)
    val, dval = jax.jvp(tilt, (one,), (one,))
    h = 1e-4
    fd = (tilt(one + h) - tilt(one - h)) / (2 * h)
    assert abs(float(val)) > 1e-6 and y0 > 0
    assert float(dval) == pytest.approx(float(fd), rel=1e-6)
