"""`DenseNewton` against `optimistix.Newton`: same iterations and answer, and the tangent it
keeps is the Jacobian at the iterate it returns."""

import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
import pytest

import cosserat_jax as cj


def _fn(y, args):
    # a smooth nonlinear system with its root at (1, 2, 3) (gradient of a convex
    # potential plus a coupling), NaN where y[0] <= 0 -- as the rod's residual is where J <= 0
    a = args
    r = jnp.array([y[0] ** 3 - 1.0 + a * (y[1] - 2.0), jnp.sinh(y[1] - 2.0) + a * (y[0] - 1.0), (y[2] - 3.0) ** 3 + (y[2] - 3.0)])
    return jnp.where(y[0] > 0, r, jnp.nan)


@pytest.mark.parametrize("y0", [[1.5, 1.0, 0.0], [0.4, 2.5, 5.0], [-1.0, 0.0, 0.0], [0.05, 4.0, 3.0]])
def test_dense_newton_takes_optimistix_newtons_iterations(y0):
    y0 = jnp.asarray(y0, jnp.float64)
    solve = jax.jit(lambda solver, y: optx.root_find(_fn, solver, y, 0.3, max_steps=40, throw=False),
                    static_argnums=0)
    ref = solve(optx.Newton(rtol=1e-12, atol=1e-12), y0)
    sol = solve(cj.DenseNewton(rtol=1e-12, atol=1e-12), y0)
    ok_ref = ref.result == optx.RESULTS.successful
    assert bool(sol.result == optx.RESULTS.successful) == bool(ok_ref)
    # the same iterates, so the same count, failures included (a NaN residual stops both)
    assert int(sol.stats["num_steps"]) == int(ref.stats["num_steps"])
    if bool(ok_ref):
        # optimistix's answer is DenseNewton's last iterate with its kept step applied; both
        # LU-solve the same matrix (jacfwd vs. linearize: equal to round-off)
        np.testing.assert_allclose(sol.value - sol.state.diff, ref.value, rtol=0, atol=1e-14)
        np.testing.assert_allclose(sol.value - sol.state.diff, [1.0, 2.0, 3.0], rtol=0, atol=1e-12)
        # the state holds the residual and the Jacobian at the returned iterate
        np.testing.assert_allclose(sol.state.f, _fn(sol.value, 0.3), rtol=0, atol=1e-15)
        np.testing.assert_allclose(sol.state.tangent, jax.jacfwd(_fn)(sol.value, 0.3), rtol=1e-14, atol=1e-14)


def test_dense_newton_refuses_a_non_vector_unknown():
    with pytest.raises(ValueError, match="DenseNewton"):
        optx.root_find(lambda y, _: y - 1.0, cj.DenseNewton(rtol=1e-10, atol=1e-10), jnp.ones((2, 2)), throw=False)


def test_line_search_on_the_residual_norm_rescues_a_diverging_newton():
    # Newton on arctan from y0 = 2 overshoots without end (|y| grows: the classic
    # divergence for |y0| > 1.39); halving each step until |R| falls converges to the root,
    # and where the whole step already reduces |R| the iterates are plain Newton's
    from cosserat_jax._solver.newton import BlockNewton, DenseNewton
    f = lambda y, args: jnp.arctan(y)
    y0 = jnp.full(18, 2.0)
    plain = optx.root_find(f, DenseNewton(rtol=1e-10, atol=1e-10), y0, max_steps=30, throw=False)
    assert not bool(jnp.all(jnp.abs(plain.value) < 1.0))
    for solver in (DenseNewton(rtol=1e-10, atol=1e-10, line_search=True),
                   BlockNewton(rtol=1e-10, atol=1e-10, line_search=True,
                               blocks=lambda y, a: _diag_blocks(1.0 / (1.0 + y**2)))):
        sol = optx.root_find(f, solver, y0, max_steps=30, throw=False)
        assert sol.result == optx.RESULTS.successful
        np.testing.assert_allclose(sol.value - sol.state.diff, 0.0, atol=1e-12)
    near = jnp.full(18, 0.5)  # inside Newton's basin: whole steps
    a = optx.root_find(f, DenseNewton(rtol=1e-12, atol=1e-12), near, max_steps=30)
    b = optx.root_find(f, DenseNewton(rtol=1e-12, atol=1e-12, line_search=True), near, max_steps=30)
    assert a.stats["num_steps"] == b.stats["num_steps"]
    np.testing.assert_array_equal(a.value, b.value)


def _diag_blocks(d):
    from cosserat_jax._solver.block_tridiagonal import TangentBlocks
    n = d.shape[0] // 9
    diag = jax.vmap(jnp.diag)(d.reshape(n, 9))
    zero = jnp.zeros((n - 1, 9, 9))
    return TangentBlocks(diag=diag, upper=zero, lower=zero)
