"""Newton's method whose state keeps the exact tangent at the point it returns.

`solve_equilibrium` checks the tangent stiffness where Newton stopped (stability, zero
modes, a last pseudo-inverse step).  With `optimistix.Newton` that check materialises the
tangent a second time after the loop, and XLA compiles the forward-over-reverse
derivative of the energy twice (a large part of the solve's compile time:
`benchmarks/bench_compile.py`).  `DenseNewton` materialises the tangent with `jax.jacfwd`
at the start of each step instead, keeps it (and the residual and the step it computes
there) in its state, and applies that step at the start of the next one -- so the iterate
it returns is the one its state's tangent belongs to, and the check reads it from
``solution.state``.
"""

from collections.abc import Callable
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import optimistix as optx
from jaxtyping import Array, Float

from .._misc.linalg import BlockTridiagonalFactor, CoupledFactor, block_tridiagonal_factor, coupled_factor
from .block_tridiagonal import BLOCK, TangentBlocks


class _DenseNewtonState(eqx.Module):
    y: Float[Array, " n"]  # the current iterate
    tangent: Float[Array, "n n"]  # dR/dy at it
    f: Float[Array, " n"]  # R at the current iterate
    diff: Float[Array, " n"]  # the Newton step from it, applied by the next step


class KeptTangentNewton(optx.AbstractRootFinder):
    """The termination and answer of a Newton method whose state keeps its iterate ``y``,
    residual ``f`` and step ``diff`` (`DenseNewton`, `BlockNewton`, the arclength's
    `BorderedNewton`); subclasses have ``rtol``, ``atol`` and ``norm``."""

    def terminate(self, fn, y, args, options, state, tags):
        del fn, y, args, options, tags
        # optimistix's Cauchy test: the step against the scale of the iterate it was
        # computed at (optimistix passes the previous iterate here: ours is in the state),
        # the residual against atol
        y_small = self.norm(jnp.abs(state.diff) / (self.atol + self.rtol * jnp.abs(state.y))) < 1
        f_small = self.norm(jnp.abs(state.f) / self.atol) < 1
        # a non-finite step (a NaN residual where J <= 0, a singular tangent) stops the
        # solve at once, as lineax's check of the solution stops optimistix.Newton
        finite = jnp.all(jnp.isfinite(state.diff))
        result = optx.RESULTS.where(finite, optx.RESULTS.successful, optx.RESULTS.nonfinite)
        return (y_small & f_small) | ~finite, result

    def postprocess(self, fn, y, aux, args, options, state, tags, result):
        del fn, args, options, state, tags, result
        return y, aux, {}


class DenseNewton(KeptTangentNewton):
    """Newton's method with the dense exact tangent (`jax.jacfwd`, LU-solved) for a root of
    ``fn: (n,) -> (n,)``; an `optimistix` root finder (`optimistix.root_find`).

    Each step first applies the step computed at the previous iterate, then evaluates the
    residual and its tangent at the new iterate in one forward-mode pass and solves for the
    next step, which it keeps in the state.  The iterates and the stopping rule are those
    of `optimistix.Newton` (Cauchy termination: ``|step| < atol + rtol |y|`` and
    ``|R| < atol``, in `norm`); the value returned is the last iterate *before* its step
    is applied, so ``solution.state`` holds the tangent ``tangent``, residual ``f`` and
    step ``diff`` at ``solution.value`` (``value - diff`` is `optimistix.Newton`'s answer).

    Attributes:
        rtol, atol: tolerances of the Cauchy termination.
        norm: the norm of the criterion (default `optimistix.max_norm`).
        limit: ``(y, y_next, args) -> alpha`` in (0, 1], the fraction of each step taken
            (static; None: whole steps), e.g. to keep contact gaps positive.
        line_search: backtrack each step on the residual norm (`backtracked`; static).
        update: ``(y, y_next, args) -> y_new``, how a step is applied (static; None: ``y_new
            = y_next``, additive), e.g. `masked_retraction`, which applies a rod's rotations
            exactly; it must equal ``y_next`` to first order in the step, which keeps
            Newton's quadratic convergence and its fixed points.
    """

    rtol: float
    atol: float
    norm: Callable = eqx.field(static=True, default=optx.max_norm)
    limit: Callable | None = eqx.field(static=True, default=None)
    line_search: bool = eqx.field(static=True, default=False)
    update: Callable | None = eqx.field(static=True, default=None)

    def init(self, fn, y, args, options: dict[str, Any], f_struct, aux_struct, tags) -> _DenseNewtonState:
        del fn, args, options, aux_struct, tags
        if y.ndim != 1 or f_struct.shape != y.shape:
            raise ValueError(f"DenseNewton solves R: (n,) -> (n,); got y {y.shape} and R {f_struct.shape}")
        n = y.shape[0]
        return _DenseNewtonState(y=y, tangent=jnp.zeros((n, n), y.dtype),
                                 f=jnp.full(f_struct.shape, jnp.inf, y.dtype), diff=jnp.zeros_like(y))

    def step(self, fn, y, args, options, state: _DenseNewtonState, tags):
        del options, tags
        y = applied_step(self.update, y, state.diff, args)

        def value(v):
            out, aux = fn(v, args)
            return out, (out, aux)

        K, (f, aux) = jax.jacfwd(value, has_aux=True)(y)
        diff = limited_step(self.limit, y, jnp.linalg.solve(K, f), args)
        if self.line_search:
            diff = backtracked(fn, y, f, diff, args)
        return y, _DenseNewtonState(y=y, tangent=K, f=f, diff=diff), aux


def applied_step(update, y, diff, args):
    """The iterate after the Newton step ``diff`` (applied as ``y - diff``): additive, or by
    ``update(y, y - diff, args)`` (a retraction, e.g. `masked_retraction`)."""
    return y - diff if update is None else update(y, y - diff, args)


def limited_step(limit, y, diff, args):
    """The Newton step ``diff`` (applied as ``y - diff``) shortened by ``limit(y, y - diff,
    args)`` in (0, 1] (a feasibility limit, e.g. contact's conservative advancement)."""
    if limit is None:
        return diff
    return limit(y, y - diff, args) * diff


# halvings of a step the line search tries, and Armijo's sufficient decrease
LINE_SEARCH_HALVINGS = 10
ARMIJO = 1e-4


def backtracked(fn, y, f, diff, args):
    """The step ``diff`` (applied as ``y - diff``) halved until the squared residual norm
    falls by Armijo's fraction, at most `LINE_SEARCH_HALVINGS` times; if no halving makes it
    fall, the whole step is taken (plain Newton: a first step from a
    straight rod raises the residual before Newton's quadratic convergence sets in, at every
    step length).  The residual norm, not an energy, is the merit, so the search reaches
    unstable equilibria (saddles) as well as minima; it keeps Newton from overshooting where
    the tangent nearly vanishes (smoothed friction as a contact starts to slide)."""
    r0 = jnp.sum(f**2)

    def decreases(a):
        r = fn(y - a * diff, args)[0]
        return jnp.sum(r**2) <= (1.0 - ARMIJO * a) * r0

    def halve(c):
        a, k, _ = c
        return 0.5 * a, k + 1, decreases(0.5 * a)

    one = jnp.ones((), y.dtype)
    a, _, ok = jax.lax.while_loop(lambda c: ~c[2] & (c[1] < LINE_SEARCH_HALVINGS), halve,
                                  (one, jnp.zeros((), jnp.int32), decreases(one)))
    return jnp.where(ok, a, one) * diff



def newton_answer(sol: optx.Solution):
    """`optimistix.Newton`'s answer from a `DenseNewton` or `BlockNewton` solution: its
    last iterate with the step kept in its state applied."""
    return sol.value - sol.state.diff


class _BlockNewtonState(eqx.Module):
    y: Float[Array, " n"]
    blocks: TangentBlocks | None  # dR/dy at y, 9 x 9 blocks (None unless `keep_tangent`)
    factor: BlockTridiagonalFactor | CoupledFactor | None  # its elimination (for further solves with it)
    f: Float[Array, " n"]
    diff: Float[Array, " n"]


class BlockNewton(KeptTangentNewton):
    """Newton's method with the exact block-tridiagonal tangent of a rod, O(N) per step; an
    `optimistix` root finder for ``fn: (9 (N+1),) -> (9 (N+1),)``.

    The tangent comes from ``blocks(y, args)`` (`TangentBlocks`, e.g. the element Hessians of
    `masked_tangent_blocks`) and is solved by block Thomas elimination.  Like `DenseNewton`
    it applies the step computed at the previous iterate at the start of each step, so the
    value returned is the iterate its state's tangent ``blocks`` (and their elimination
    ``factor``), residual ``f`` and step ``diff`` belong to (``value - diff`` is
    `optimistix.Newton`'s answer); iterates and stopping rule are `optimistix.Newton`'s.

    Attributes:
        rtol, atol: tolerances of the Cauchy termination.
        blocks: ``(y, args) -> TangentBlocks``, the exact tangent of ``fn`` at ``y`` (static).
        norm: the norm of the criterion (default `optimistix.max_norm`).
        limit, line_search, update: as for `DenseNewton`.
        coupling: ``(y, args) -> (index (m,), H (m, m))``, a part ``E H E^T`` of the tangent
            outside the block tridiagonal (contact between distant elements), solved by
            Woodbury's identity (`CoupledFactor`); static; None: none.
        keep_tangent: keep the last tangent and its elimination in the state (static;
            default True: statics reuses them for the stability count).  False leaves them
            out of the loop's carry, and `init` then need not trace the tangent to learn
            its structure: the implicit integrators' solves trace about a third faster.
    """

    rtol: float
    atol: float
    blocks: Callable = eqx.field(static=True)
    norm: Callable = eqx.field(static=True, default=optx.max_norm)
    limit: Callable | None = eqx.field(static=True, default=None)
    coupling: Callable | None = eqx.field(static=True, default=None)
    line_search: bool = eqx.field(static=True, default=False)
    keep_tangent: bool = eqx.field(static=True, default=True)
    update: Callable | None = eqx.field(static=True, default=None)

    def factor_at(self, y, args):
        """``(blocks, factor)``: the tangent's blocks at ``y`` and its elimination (with the
        coupling, a `CoupledFactor`)."""
        K = self.blocks(y, args)
        factor = block_tridiagonal_factor(K.diag, K.upper, K.lower)
        if self.coupling is not None:
            factor = coupled_factor(factor, *self.coupling(y, args))
        return K, factor

    def init(self, fn, y, args, options: dict[str, Any], f_struct, aux_struct, tags) -> _BlockNewtonState:
        del fn, options, aux_struct, tags
        if y.ndim != 1 or f_struct.shape != y.shape or y.shape[0] % BLOCK:
            raise ValueError(f"BlockNewton solves R: (9 n,) -> (9 n,); got y {y.shape} and R {f_struct.shape}")
        blocks = factor = None
        if self.keep_tangent:
            blocks, factor = jax.tree_util.tree_map(jnp.zeros_like, jax.eval_shape(self.factor_at, y, args))
        return _BlockNewtonState(y=y, blocks=blocks, factor=factor, f=jnp.full(f_struct.shape, jnp.inf, y.dtype),
                                 diff=jnp.zeros_like(y))

    def step(self, fn, y, args, options, state: _BlockNewtonState, tags):
        del options, tags
        y = applied_step(self.update, y, state.diff, args)
        f, aux = fn(y, args)
        K, factor = self.factor_at(y, args)
        n = K.diag.shape[0]
        diff = limited_step(self.limit, y, factor.solve(f.reshape(n, BLOCK, 1)).reshape(-1), args)
        if self.line_search:
            diff = backtracked(fn, y, f, diff, args)
        if not self.keep_tangent:
            K = factor = None
        return y, _BlockNewtonState(y=y, blocks=K, factor=factor, f=f, diff=diff), aux

