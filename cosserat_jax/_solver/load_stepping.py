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
import numpy as np
from jaxtyping import Array, Bool, Float, Int

from .._misc.validate import check_int_at_least, check_positive
from .._solution import RESULTS


def _check_settings(obj):
    check_int_at_least("max_newton", obj.max_newton, 1)


# Error-controlled stepping (``LoadStepping(steps=None)``): a Newton solve at the start
# itself first (one iteration from an equilibrium) gives the parity of its tangent and the
# tangent predictor ``du/dlam``; the first increment then tries the whole path and is kept
# only if Newton needs at most EASY_ITERATIONS (a nearly linear path: one solve); otherwise
# the path restarts from NOMINAL_STEPS increments.  Each later increment is scaled by
# Crisfield's rule sqrt(TARGET_ITERATIONS / iterations) (clipped to [0.5, 2]) and rejected
# (halved) when its Newton correction exceeds the predictor's own step: the state found is then not the continuation of the path (a jump
# past a fold), which a converged Newton solve alone does not tell; and rejected when the
# parity of the tangent's negative eigenvalues (the sign of its determinant, which the
# attempt reports from the factorisation Newton already has) differs from the last state's:
# the increment crossed a fold or a bifurcation, a change of stability the path must not
# step past.  The whole-path try must also end with an even count.
# Where the caller measures the predictor's error (``predictor_error``: the first Newton
# correction at the predictor, by the start's tangent, over the predictor's step; 0 on a
# linear path), a whole-path predictor whose correction would exceed MAX_PREDICTOR_ERROR
# of its step is not tried: the path starts from NOMINAL_STEPS increments at once, as
# after a failed try.  Measured on the paper's N = 32 cantilever: at P / (mu* A) = 0.01
# the error is 2.1, and the whole-path try failed after 6 Newton iterations; at 0.001 it
# is 0.022, and the try converges in 4.  (Later increments are left to Crisfield's rule:
# there the error estimate, by a tangent that is not the predictor's, is too coarse --
# increments with errors of 1-2 converged in 4 iterations.)
EASY_ITERATIONS = 8
NOMINAL_STEPS = 3
TARGET_ITERATIONS = 10.0
MAX_PREDICTOR_ERROR = 1.0


class LoadStepping(eqx.Module):
    """Adaptive load stepping from ``load_start`` to the target load factor.

    Attributes:
        steps: ``None`` (default): error-controlled increments -- the whole path first
            (from the tangent predictor), then increments as large as the path allows:
            grown or shrunk by the Newton iterations they took, rejected where the Newton
            correction exceeds the predictor's step or the sign of the tangent's
            determinant changes (so the path never steps past a fold or a bifurcation to
            another branch: it stops there, `RESULTS.load_step_failed`).  An integer: that nominal number of
            equal increments (also the largest), grown by 1.5 after easy solves (the
            rule of earlier releases).
        adaptive: cut an increment whose Newton solve fails in half and retry it
            (otherwise the solve fails at once).
        max_increments: increments attempted in all before giving up.
        min_increment: smallest increment, relative to the load path's length.
        max_newton: Newton iterations allowed per increment.
    """

    steps: int | None = None
    adaptive: bool = True
    max_increments: int = 400
    min_increment: float = 1e-7
    max_newton: int = 25

    def __check_init__(self):
        if self.steps is not None:
            check_int_at_least("steps", self.steps, 1)
        check_int_at_least("max_increments", self.max_increments, 1)
        check_positive("min_increment", self.min_increment)
        _check_settings(self)

    def settings(self) -> "StepSettings":
        control = self.steps is None
        steps = NOMINAL_STEPS if control else self.steps
        return StepSettings.build(steps, self.adaptive, True, self.max_increments, self.min_increment, control)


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
    error_control: Bool[Array, ""]

    @classmethod
    def build(cls, steps, adaptive, continuation, max_increments, min_increment,
              error_control=False) -> "StepSettings":
        # NumPy scalars: a compiled solve takes them as data like JAX arrays, and building
        # them costs no device transfer each (eight jnp.asarray were 0.4 ms of a 15 ms solve)
        return cls(np.asarray(steps, np.float64), np.asarray(bool(adaptive)), np.asarray(bool(continuation)),
                   np.asarray(max_increments, np.int64), np.asarray(min_increment, np.float64),
                   np.asarray(bool(error_control)))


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
        parity: the parity of the negative eigenvalues of the tangent there (-1: unknown).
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
    parity: Int[Array, ""]

    @property
    def reached(self):
        """The target load was reached."""
        return self.status == 1


def step_load(attempt: Callable, u0, lam0, load, settings: StepSettings, kept0,
              rate: Callable | None = None, limit: Callable | None = None,
              move: Callable | None = None, predictor_error: Callable | None = None) -> LoadState:
    """Step the load factor from `lam0` to `load` (`settings.continuation`) or solve at
    `load` at once (without it: exactly one attempt, from `u0`).

    Arguments:
        attempt: ``(u_pred, lam) -> (u, ok, newton_iterations, kept, parity)``: a Newton
            solve at ``lam`` from the predictor ``u_pred``; ``parity`` that of the number of
            negative eigenvalues of the tangent at ``u`` (0 or 1; -1 where unknown).
        u0: the unknowns at `lam0` (an equilibrium there), or the guess of a direct solve.
        lam0: the start load factor; load: the target.
        kept0: `attempt`'s ``kept`` before any accepted solve (its structure).
        rate: ``(kept, u, lam) -> du/dlam`` at an accepted state (the tangent predictor's
            direction, from the tangent the attempt kept); under error control it replaces
            the secant predictor after the first accepted increment.
        limit: ``(u, u_pred, lam) -> alpha`` in [0, 1]: the predictor is shortened to
            ``u + alpha (u_pred - u)`` (a feasibility limit, e.g. contact gaps).
        move: ``(u, u_pred, lam) -> u_pred'``: how the predictor's step is applied (None:
            additively), e.g. Newton's own retraction (`masked_retraction`).
        predictor_error: ``(kept, u, u_pred, lam) -> e``: the size of the first Newton
            correction at ``(u_pred, lam)`` (by the tangent in ``kept``) over the predictor's
            step ``u_pred - u`` (NaN where ``u_pred`` is inadmissible); under error control
            a whole-path try with ``e > MAX_PREDICTOR_ERROR`` is skipped (no Newton solve).

    Returns:
        The final `LoadState`.
    """
    s = settings
    dlam0 = (load - lam0) / s.steps
    control = s.error_control & s.continuation

    def body(c: LoadState) -> LoadState:
        # error control: attempt 0 solves at the start itself (an equilibrium there: one
        # Newton iteration) for the parity of its tangent and the tangent predictor;
        # attempt 1 tries the whole path, which must be easy; later ones must continue the path
        probe = control & (c.attempts == 0)
        whole = control & (c.attempts == 1)
        lam_try = jnp.where(jnp.abs(load - c.lam) <= jnp.abs(c.dlam), load, c.lam + c.dlam)
        lam_try = jnp.where(probe, c.lam, lam_try)
        slope = jnp.where(c.steps > 0, (c.u - c.u_prev) / jnp.where(c.steps > 0, c.lam - c.lam_prev, 1.0), 0.0)
        if rate is not None:
            slope = jnp.where(control & ((c.steps > 0) | (c.parity >= 0)), rate(c.kept, c.u, c.lam), slope)
        u_pred = c.u + (lam_try - c.lam) * slope
        if limit is not None:
            u_pred = c.u + limit(c.u, u_pred, lam_try) * (u_pred - c.u)
        if move is not None:
            u_pred = move(c.u, u_pred, lam_try)
        if predictor_error is None:
            skip = jnp.array(False)
            u_new, solved, n_it, kept, parity = attempt(u_pred, lam_try)
        else:
            err = jax.lax.cond(whole, lambda: predictor_error(c.kept, c.u, u_pred, lam_try),
                               lambda: jnp.zeros((), u_pred.dtype))
            skip = whole & ~(err <= MAX_PREDICTOR_ERROR)  # (a NaN error too)
            shapes = jax.eval_shape(attempt, u_pred, lam_try)
            skipped = lambda: jax.tree_util.tree_map(
                lambda like, v: jnp.asarray(v, like.dtype), shapes, (u_pred, False, 0, c.kept, c.parity))
            u_new, solved, n_it, kept, parity = jax.lax.cond(skip, skipped, lambda: attempt(u_pred, lam_try))
        attempts = c.attempts + 1
        jumped = (c.steps > 0) & (jnp.max(jnp.abs(u_new - u_pred)) > jnp.max(jnp.abs(u_pred - c.u)))
        crossed = (parity >= 0) & (c.parity >= 0) & (parity != c.parity)
        ok = (solved & ~(whole & ((n_it > EASY_ITERATIONS) | (parity == 1)))
              & ~(control & (jumped | crossed)) & ~probe)
        grow_fixed = jnp.where(n_it <= 4, 1.5, 1.0)
        fixed_next = jnp.sign(dlam0) * jnp.minimum(jnp.abs(c.dlam * grow_fixed), jnp.abs(dlam0))
        crisfield = jnp.clip(jnp.sqrt(TARGET_ITERATIONS / jnp.maximum(n_it, 1)), 0.5, 2.0)
        controlled_next = jnp.where(whole, dlam0, c.dlam * crisfield)
        dlam = jnp.where(probe, c.dlam, jnp.where(whole & ~ok, dlam0,
                         jnp.where(ok, jnp.where(control, controlled_next, fixed_next), 0.5 * c.dlam)))
        # a path of zero length is done by the probe
        done = (ok | (probe & solved)) & (lam_try == load)
        # (<=: a path of zero length, load == lam0, cannot shrink its increment)
        too_small = (~ok) & ~probe & (jnp.abs(dlam) <= s.min_increment * jnp.abs(load - lam0))
        fail_now = (~ok) & ~probe & ~(s.adaptive & s.continuation)
        out_of_steps = attempts >= s.max_increments
        status = jnp.where(done, 1, jnp.where(fail_now | too_small | out_of_steps, 2, 0))
        code = RESULTS.where(
            done, RESULTS.successful,
            RESULTS.where(fail_now, RESULTS.not_adaptive,
                          RESULTS.where(too_small, RESULTS.load_step_failed,
                                        RESULTS.where(out_of_steps, RESULTS.max_load_steps, c.code))))
        # the probe's solve polishes the start and gives its tangent, but is not an increment
        keep = ok | (probe & solved)
        return LoadState(
            lam=jnp.where(ok, lam_try, c.lam), dlam=dlam, u=jnp.where(keep, u_new, c.u),
            u_prev=jnp.where(ok, c.u, c.u_prev), lam_prev=jnp.where(ok, c.lam, c.lam_prev),
            steps=c.steps + (ok | done).astype(c.steps.dtype), iterations=c.iterations + n_it, attempts=attempts,
            status=status, code=code,
            kept=jax.tree_util.tree_map(lambda new, old: jnp.where(keep, new, old), kept, c.kept),
            parity=jnp.where(keep, parity, c.parity))

    zero = jnp.array(0)
    # error control tries the whole path first (after the probe of the start)
    init = LoadState(lam=lam0, dlam=jnp.where(control, load - lam0, dlam0), u=u0, u_prev=u0, lam_prev=lam0,
                     steps=zero, iterations=zero, attempts=zero, status=jnp.array(0), code=RESULTS.successful, kept=kept0,
                     parity=jnp.array(-1))
    return jax.lax.while_loop(lambda c: c.status == 0, body, init)
