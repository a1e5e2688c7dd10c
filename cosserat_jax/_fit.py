"""Fitting model parameters by gradient-based optimisation with optax.

The user supplies a parameter pytree, an *observable* ``params -> (prediction, ok)`` (``ok``
a boolean array saying which load cases converged), target data and an optax optimiser.
Gradients come from `jax.value_and_grad` of the loss, i.e. through the implicit adjoint of
`solve_equilibrium` (or through eigen-analyses, diffrax solves...).  The loop stops with a
clear message when an equilibrium did not converge (which iteration, which load case) or
when the loss becomes non-finite or grows by a factor `divergence` over its best value.
"""

from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax


class FitResult(eqx.Module):
    """Outcome of `fit`.

    Attributes:
        params: fitted parameters (the last good iterate).
        loss_history: loss at every completed iteration (list of floats).
        converged: the loss fell below `tol` or the step became negligible.
        message: why the loop stopped.
        iterations: completed iterations.
    """

    params: object
    loss_history: list = eqx.field(static=True)
    converged: bool = eqx.field(static=True)
    message: str = eqx.field(static=True)
    iterations: int = eqx.field(static=True)


def _loss_and_ok(observable, loss, params, target):
    pred, ok = observable(params)
    return loss(pred, target), ok


# Module-level jitted steps with the observable, loss and optimiser as static arguments:
# repeated fits of the same observable (other data, other starts) reuse one compilation.
_value_ok = eqx.filter_jit(_loss_and_ok)


@eqx.filter_jit
def _value_and_grad(observable, loss, params, target):
    return jax.value_and_grad(lambda p: _loss_and_ok(observable, loss, p, target), has_aux=True)(params)


@eqx.filter_jit
def _update(optimizer, observable, loss, grad, state, params, val, target):
    try:  # optimisers with a line search (optax.lbfgs) need value and value_fn
        value_fn = lambda p: _loss_and_ok(observable, loss, p, target)[0]  # noqa: E731
        updates, state = optimizer.update(grad, state, params, value=val, grad=grad, value_fn=value_fn)
    except TypeError:
        updates, state = optimizer.update(grad, state, params)
    return optax.apply_updates(params, updates), state


# one instance, so that fits with the default optimiser share the compiled update
_DEFAULT_OPTIMIZER = optax.lbfgs()


class FitError(RuntimeError):
    """A fit that had to stop (unconverged equilibrium or divergence)."""


def relative_mse(prediction, target, scale=None):
    """Mean squared error relative to ``scale`` (default: RMS of the target)."""
    scale = jnp.sqrt(jnp.mean(target**2)) if scale is None else scale
    return jnp.mean(((prediction - target) / scale) ** 2)


def fit(
    observable: Callable,
    params0,
    target,
    optimizer: optax.GradientTransformation | None = None,
    *,
    steps: int = 200,
    tol: float = 1e-20,
    loss: Callable = relative_mse,
    divergence: float = 1e6,
    raise_on_failure: bool = False,
) -> FitResult:
    """Minimise ``loss(observable(params)[0], target)`` over `params` with optax.

    Arguments:
        observable: ``params -> (prediction, ok)``; `ok` flags the converged load cases
            (a boolean array of any shape, or a scalar).
        params0: initial parameter pytree (float arrays).
        target: target data, same shape as the prediction.
        optimizer: an optax optimiser; default `optax.lbfgs()` (uses the loss value).
        steps: maximum iterations.
        tol: stop when the loss is below `tol`.
        loss: ``(prediction, target) -> scalar``.
        divergence: stop when the loss exceeds ``divergence * best``.
        raise_on_failure: raise `FitError` instead of returning the message.
    """
    optimizer = _DEFAULT_OPTIMIZER if optimizer is None else optimizer
    target = jnp.asarray(target, jnp.float64)
    value_ok = lambda p: _value_ok(observable, loss, p, target)  # noqa: E731
    value_and_grad = lambda p: _value_and_grad(observable, loss, p, target)  # noqa: E731

    def update(grad, state, params, val):
        return _update(optimizer, observable, loss, grad, state, params, val, target)

    def canonical(tree):
        # strong dtypes and arrays everywhere, so the jitted steps compile once
        def fix(x):
            if isinstance(x, (bool, int, float)) or eqx.is_array(x):
                a = jnp.asarray(x)
                return jnp.array(a, dtype=a.dtype)
            return x

        return jax.tree.map(fix, tree)

    params = canonical(params0)
    state = canonical(optimizer.init(params))
    history, best = [], np.inf
    message, converged = f"reached the maximum of {steps} iterations", False
    for it in range(steps):
        try:
            (val, ok), grad = value_and_grad(params)
        except Exception:  # noqa: BLE001  the adjoint of an unconverged equilibrium may fail
            val, ok = value_ok(params)
            grad = None
        ok = np.atleast_1d(np.asarray(ok))
        if not ok.all():
            bad = [int(i) for i in np.flatnonzero(~ok)]
            message = f"iteration {it}: the equilibrium of load case(s) {bad} did not converge"
            break
        val = float(val)
        if not np.isfinite(val) or val > divergence * best:
            message = f"iteration {it}: the loss diverged ({val!r}, best {best!r})"
            break
        history.append(val)
        best = min(best, val)
        if val < tol:
            message, converged = f"loss {val:.3e} below tol {tol:.1e}", True
            break
        new, state = update(grad, state, params, jnp.asarray(val, jnp.float64))
        new, state = canonical(new), canonical(state)
        step = max(float(jnp.max(jnp.abs(a - b))) for a, b in zip(jax.tree.leaves(new), jax.tree.leaves(params)))
        params = new
        if step == 0.0:
            message, converged = f"iteration {it}: the step vanished", True
            break
    if raise_on_failure and not converged and "maximum" not in message:
        raise FitError(message)
    return FitResult(params=params, loss_history=history, converged=converged, message=message,
                     iterations=len(history))
