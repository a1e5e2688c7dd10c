"""Load stepping: the path from a start load factor to the target, in Newton-solved increments.

The stepping object says how the target is approached: `LoadStepping` -- increments from
``load_start``, each a Newton solve from a secant predictor, an increment that fails cut
in half and retried (adaptive), grown after easy solves -- or `DirectSolve` -- one Newton
solve at the target from the given state (the paper's procedure, started from the
elastica).  Both become the same traced `StepSettings`, so the two procedures share one
compiled program, and `step_load` runs them in one `lax.while_loop` whose carry is the
named `LoadState`.
"""

from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float, Int

from .._misc.validate import check_int_at_least, check_positive
from .._solution import RESULTS


def _check_settings(obj):
    check_int_at_least("max_newton", obj.max_newton, 1)


class LoadStepping(eqx.Module):
    """Adaptive load stepping from ``load_start`` to the target load factor.

    Attributes:
        steps: nominal number of equal increments (also the largest increment).
        adaptive: cut an increment whose Newton solve fails in half and retry it
            (otherwise the solve fails at once).
        max_increments: increments attempted in all before giving up.
        min_increment: smallest increment, relative to the load path's length.
        max_newton: Newton iterations allowed per increment.
    """

    steps: int = 10
    adaptive: bool = True
    max_increments: int = 400
    min_increment: float = 1e-7
    max_newton: int = 25

    def __check_init__(self):
        check_int_at_least("steps", self.steps, 1)
        check_int_at_least("max_increments", self.max_increments, 1)
        check_positive("min_increment", self.min_increment)
        _check_settings(self)

    def settings(self) -> "StepSettings":
        return StepSettings.build(self.steps, self.adaptive, True, self.max_increments, self.min_increment)


class DirectSolve(eqx.Module):
    """One Newton solve at the target load from the given start ``X0`` (no load path): the
    paper's procedure, which starts Newton from the elastica's shape.

    Attributes:
        max_newton: Newton iterations allowed.
    """

    max_newton: int = 25

    def __check_init__(self):
        _check_settings(self)

    def settings(self) -> "StepSettings":
        return StepSettings.build(1, False, False, 1, 1e-7)


class StepSettings(eqx.Module):
    """What `step_load` reads, as traced arrays: every stepping shares one program."""

    steps: Float[Array, ""]
    adaptive: Bool[Array, ""]
    continuation: Bool[Array, ""]
    max_increments: Int[Array, ""]
    min_increment: Float[Array, ""]

    @classmethod
    def build(cls, steps, adaptive, continuation, max_increments, min_increment) -> "StepSettings":
        return cls(jnp.asarray(steps, jnp.float64), jnp.asarray(bool(adaptive)), jnp.asarray(bool(continuation)),
                   jnp.asarray(max_increments), jnp.asarray(min_increment, jnp.float64))


class LoadState(eqx.Module):
    """The carry of `step_load`'s loop.

    Attributes:
        lam, u: the load factor and unknowns of the last accepted state.
        lam_prev, u_prev: those of the state before it (the secant predictor's base).
        dlam: the next increment.
        steps: accepted increments; iterations: Newton iterations in all; attempts:
            increments tried.
        status: 0 running, 1 target reached, 2 failed.
        code: a `RESULTS` code.
        kept: what the attempt keeps of its last accepted solve (e.g. the tangent there).
    """

    lam: Float[Array, ""]
    dlam: Float[Array, ""]
    u: Float[Array, " n"]
    u_prev: Float[Array, " n"]
    lam_prev: Float[Array, ""]
    steps: Int[Array, ""]
    iterations: Int[Array, ""]
    attempts: Int[Array, ""]
    status: Int[Array, ""]
    code: RESULTS
    kept: object

    @property
    def reached(self):
        """The target load was reached."""
        return self.status == 1


def step_load(attempt: Callable, u0, lam0, load, settings: StepSettings, kept0) -> LoadState:
    """Step the load factor from `lam0` to `load` (`settings.continuation`) or solve at
    `load` at once (without it: exactly one attempt, from `u0`).

    Arguments:
        attempt: ``(u_pred, lam) -> (u, ok, newton_iterations, kept)``: a Newton solve at
            ``lam`` from the predictor ``u_pred``.
        u0: the unknowns at `lam0` (an equilibrium there), or the guess of a direct solve.
        lam0: the start load factor; load: the target.
        kept0: `attempt`'s ``kept`` before any accepted solve (its structure).

    Returns:
        The final `LoadState`.
    """
    s = settings
    dlam0 = (load - lam0) / s.steps

    def body(c: LoadState) -> LoadState:
        lam_try = jnp.where(jnp.abs(load - c.lam) <= jnp.abs(c.dlam), load, c.lam + c.dlam)
        slope = jnp.where(c.steps > 0, (c.u - c.u_prev) / jnp.where(c.steps > 0, c.lam - c.lam_prev, 1.0), 0.0)
        u_pred = c.u + (lam_try - c.lam) * slope
        u_new, ok, n_it, kept = attempt(u_pred, lam_try)
        attempts = c.attempts + 1
        grow = jnp.where(n_it <= 4, 1.5, 1.0)
        dlam = jnp.where(ok, jnp.sign(dlam0) * jnp.minimum(jnp.abs(c.dlam * grow), jnp.abs(dlam0)), 0.5 * c.dlam)
        done = ok & (lam_try == load)
        # (<=: a path of zero length, load == lam0, cannot shrink its increment)
        too_small = (~ok) & (jnp.abs(dlam) <= s.min_increment * jnp.abs(load - lam0))
        fail_now = (~ok) & ~(s.adaptive & s.continuation)
        out_of_steps = attempts >= s.max_increments
        status = jnp.where(done, 1, jnp.where(fail_now | too_small | out_of_steps, 2, 0))
        code = RESULTS.where(
            done, RESULTS.successful,
            RESULTS.where(fail_now, RESULTS.not_adaptive,
                          RESULTS.where(too_small, RESULTS.load_step_failed,
                                        RESULTS.where(out_of_steps, RESULTS.max_load_steps, c.code))))
        return LoadState(
            lam=jnp.where(ok, lam_try, c.lam), dlam=dlam, u=jnp.where(ok, u_new, c.u),
            u_prev=jnp.where(ok, c.u, c.u_prev), lam_prev=jnp.where(ok, c.lam, c.lam_prev),
            steps=c.steps + ok.astype(c.steps.dtype), iterations=c.iterations + n_it, attempts=attempts,
            status=status, code=code,
            kept=jax.tree_util.tree_map(lambda new, old: jnp.where(ok, new, old), kept, c.kept))

    zero = jnp.array(0)
    init = LoadState(lam=lam0, dlam=dlam0, u=u0, u_prev=u0, lam_prev=lam0, steps=zero, iterations=zero,
                     attempts=zero, status=jnp.array(0), code=RESULTS.successful, kept=kept0)
    return jax.lax.while_loop(lambda c: c.status == 0, body, init)
