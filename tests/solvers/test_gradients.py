"""Issue 6: implicit differentiation through equilibria and dynamics, vmap(grad), the sensitivity CLI."""

import json

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import cosserat_jax as cj
from cosserat_jax import paper as problems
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
