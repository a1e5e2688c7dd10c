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

from ._misc.progress import progress_bar
from ._solution import FIT_RESULTS


class FitResult(eqx.Module):
    """Outcome of `fit`.

    Attributes:
        params: fitted parameters (the last good iterate).
        loss_history: loss at every completed iteration (list of floats).
        converged: the loss fell below `tol` or the step became negligible.
        message: why the loop stopped, with the iteration (and the load cases) where it did.
        iterations: completed iterations.
        result: a `FIT_RESULTS` code (`reason` is its message).
    """

    params: object
    loss_history: list = eqx.field(static=True)
    converged: bool = eqx.field(static=True)
    message: str = eqx.field(static=True)
    iterations: int = eqx.field(static=True)
    result: FIT_RESULTS

    @property
    def reason(self) -> str:
        return FIT_RESULTS[self.result]


def _loss_and_ok(observable, loss, params, target, aux=None):
    pred, ok = observable(params) if aux is None else observable(params, aux)
    return loss(pred, target), ok


# Module-level jitted steps with the observable, loss and optimiser as static arguments:
# repeated fits of the same observable (other data, other starts) reuse one compilation.
_value_ok = eqx.filter_jit(_loss_and_ok)


@eqx.filter_jit
def _value_and_grad(observable, loss, params, target, aux=None):
    return jax.value_and_grad(lambda p: _loss_and_ok(observable, loss, p, target, aux), has_aux=True)(params)


@eqx.filter_jit
def _update(optimizer, observable, loss, grad, state, params, val, target):
    try:  # optimisers with a line search (optax.lbfgs) need value and value_fn
        value_fn = lambda p: _loss_and_ok(observable, loss, p, target)[0]
        updates, state = optimizer.update(grad, state, params, value=val, grad=grad, value_fn=value_fn)
    except TypeError:
        updates, state = optimizer.update(grad, state, params)
    return optax.apply_updates(params, updates), state


# The default: L-BFGS directions (optax.scale_by_lbfgs) with an Armijo backtracking line
# search run on the host with the already compiled value-and-gradient.  optax's line
# searches (`scale_by_zoom_linesearch`, `scale_by_backtracking_linesearch`) call the
# objective inside the update: they would trace the observable (an equilibrium solve) a
# second time into the compiled update -- twice the compile time for every new
# observable -- and could not run `fit`'s host-side ``prepare`` hook at their trial points.
_LBFGS = optax.scale_by_lbfgs()
_ARMIJO = 1e-4
_MAX_HALVINGS = 50


@eqx.filter_jit
def _lbfgs_direction(grad, state, params):
    pg, state = _LBFGS.update(grad, state, params)
    d = jax.tree.map(jnp.negative, pg)
    slope = optax.tree.vdot(grad, d)
    # not a descent direction (round-off in the curvature pairs): fall back to -grad
    d = jax.tree.map(lambda a, g: jnp.where(slope < 0, a, -g), d, grad)
    return d, optax.tree.vdot(grad, d), state


def _backtrack(value_and_grad, params, val, d, slope, t0):
    """Armijo backtracking along ``d``; trial points whose equilibria fail count as no
    decrease.  Returns ``(new_params, ((val, ok), grad))`` or None when no step decreases."""
    t = t0
    for _ in range(_MAX_HALVINGS):
        trial = jax.tree.map(lambda p, a: p + t * a, params, d)
        try:
            (v, ok), g = value_and_grad(trial)
        except Exception:
            v, ok = np.inf, np.array(False)
        v = float(v)
        if np.all(np.asarray(ok)) and np.isfinite(v) and v <= val + _ARMIJO * t * slope:
            return trial, ((v, ok), g)
        t *= 0.5
    return None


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
    prepare: Callable | None = None,
    progress: bool = False,
) -> FitResult:
    """Minimise ``loss(observable(params)[0], target)`` over `params` with optax.

    Arguments:
        observable: ``params -> (prediction, ok)``; `ok` flags the converged load cases
            (a boolean array of any shape, or a scalar).
        params0: initial parameter pytree (float arrays).
        target: target data, same shape as the prediction.
        optimizer: an optax optimiser (``update(grad, state, params)``; with a
            ``value_fn`` keyword too, as `optax.lbfgs`).  Default: L-BFGS directions
            (`optax.scale_by_lbfgs`) with an Armijo backtracking line search run outside
            the jitted step, so the observable is compiled once (with its gradient).
        steps: maximum iterations.
        tol: stop when the loss is below `tol`.
        loss: ``(prediction, target) -> scalar``.
        divergence: stop when the loss exceeds ``divergence * best``.
        raise_on_failure: raise `FitError` instead of returning the message.
        prepare: optional ``params -> aux``, run eagerly (outside the compiled steps) before
            every evaluation; the observable is then called as ``observable(params, aux)``.
            For equilibria: `prepare` solves them (`solve_batch`, whose compiled solve
            every other solve of the rod size shares) and the observable re-attaches them
            to the parameters with `attach_equilibrium`, so that the gradient program holds
            no Newton solve (much less to compile: benchmarks/bench_gradient.py).
        progress: show a progress bar (`tqdm`, one tick per iteration, the loss beside it).
    """
    if prepare is not None and optimizer is not None:
        raise ValueError("prepare needs the default optimizer (optimizer=None): its line search runs on "
                         "the host, where prepare runs; an optax line search would evaluate the "
                         "observable inside the compiled update, without prepare")
    host_lbfgs = optimizer is None
    optimizer = _LBFGS if host_lbfgs else optimizer
    target = jnp.asarray(target, jnp.float64)
    aux = (lambda p: None) if prepare is None else prepare
    value_ok = lambda p: _value_ok(observable, loss, p, target, aux(p))
    value_and_grad = lambda p: _value_and_grad(observable, loss, p, target, aux(p))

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
    result = FIT_RESULTS.max_iterations
    evaluated = None  # the line search's accepted point, already evaluated
    bar = progress_bar(progress, total=steps, desc="fit", unit="it")
    for it in range(steps):
        if evaluated is not None:
            (val, ok), grad = evaluated
            evaluated = None
        else:
            try:
                (val, ok), grad = value_and_grad(params)
            except Exception:  # the adjoint of an unconverged equilibrium may fail
                val, ok = value_ok(params)
                grad = None
        ok = np.atleast_1d(np.asarray(ok))
        if not ok.all():
            bad = [int(i) for i in np.flatnonzero(~ok)]
            message = f"iteration {it}: the equilibrium of load case(s) {bad} did not converge"
            result = FIT_RESULTS.equilibrium_failed
            break
        val = float(val)
        if not np.isfinite(val) or val > divergence * best:
            message = f"iteration {it}: the loss diverged ({val!r}, best {best!r})"
            result = FIT_RESULTS.diverged
            break
        history.append(val)
        best = min(best, val)
        bar.update()
        bar.set_postfix_str(f"loss = {val:.3e}")
        if val < tol:
            message, converged = f"loss {val:.3e} below tol {tol:.1e}", True
            result = FIT_RESULTS.loss_below_tol
            break
        if host_lbfgs:
            d, slope, state = _lbfgs_direction(grad, state, params)
            gmax = max(float(jnp.max(jnp.abs(g))) for g in jax.tree.leaves(grad))
            t0 = 1.0 if it > 0 else min(1.0, 1.0 / max(gmax, 1e-300))  # first step: |dp| <= 1
            found = _backtrack(value_and_grad, params, val, d, float(slope), t0)
            if found is None:
                message, converged = f"iteration {it}: the step vanished (no decrease along the line)", True
                result = FIT_RESULTS.step_vanished
                break
            new, evaluated = found
        else:
            new, state = update(grad, state, params, jnp.asarray(val, jnp.float64))
        new, state = canonical(new), canonical(state)
        step = max(float(jnp.max(jnp.abs(a - b))) for a, b in zip(jax.tree.leaves(new), jax.tree.leaves(params)))
        params = new
        if step == 0.0:
            message, converged = f"iteration {it}: the step vanished", True
            result = FIT_RESULTS.step_vanished
            break
    bar.close()
    if raise_on_failure and result in (FIT_RESULTS.equilibrium_failed, FIT_RESULTS.diverged):
        raise FitError(message)
    return FitResult(params=params, loss_history=history, converged=converged, message=message,
                     iterations=len(history), result=result)
