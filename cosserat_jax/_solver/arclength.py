"""Pseudo-arclength continuation of any residual ``R(u, lam) = 0`` through limit points.

`pseudo_arclength` follows the solution curve (u: (m,), lam: scalar) by arclength: a bordered
tangent predictor (nonsingular at folds, where ``dR/du`` is), a Newton corrector
(`DenseNewton` through `optimistix.root_find`) on the augmented system
``[R(u, lam); t . (y - y_i) - ds] = 0`` with its exact Jacobian by ``jax.jacfwd`` -- the
Jacobian it keeps also gives the next tangent and the eigenvalues --, and step-size control
(halve on failure, grow after easy steps).  Between consecutive points the lowest
eigenvalues of the symmetric ``dR/du`` are compared; a sign change is a *fold* when the
load component of the tangent changes sign too, a *bifurcation* otherwise, and is located
by regula falsi on the arclength (`illinois`) to the requested tolerance in ``lam``.

Given ``tangent_blocks`` (``dR/du`` as 9 x 9 blocks of a rod), the corrector is O(N) instead:
`correct_bordered` solves the bordered system ``[R_u, R_lam; t^T]`` by Keller's block
elimination -- two block-tridiagonal solves (``R_u a = R_lam``, ``R_u b = R``) and the
border's scalar equation -- and the eigenvalues come from `lowest_eigenpairs`: no dense
Jacobian of the augmented system is ever formed.  Where ``tangent_blocks`` also returns a
coupling ``E H E^T`` of distant components (element-pair contact), ``R_u`` is the blocks
plus it: the solves go by Woodbury's identity (`CoupledFactor`), the count of negative
eigenvalues by Haynsworth's (`lowest_eigenpairs(coupling=)`), O(N m) for m coupled
components instead of the dense Jacobian's evaluation of every pair per component.

The settings are one `PseudoArclength` object.  The corrector is one jitted function whose
program is keyed by the residual function (by identity: pass one function object for one
problem family), the Newton iteration cap and the tolerance; the data travel as traced
arguments, so repeated continuations of one family share one compilation.
"""

from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jaxtyping import Array, Float

from .._misc.exported import exported_jit
from .._misc.linalg import block_tridiagonal_factor, coupled_factor
from .._misc.options import with_shorthand
from .._misc.progress import progress_bar
from .._misc.search import illinois
from .._misc.validate import check_int_at_least, check_positive, require_x64
from .._solution import CONTINUATION_RESULTS
from .block_tridiagonal import BLOCK, TangentBlocks
from .newton import DenseNewton, KeptTangentNewton, newton_answer
from .spectrum import lowest_eigenpairs


class PseudoArclength(eqx.Module):
    """The step control and the corrector of `pseudo_arclength`.

    Attributes:
        ds, ds_min, ds_max: initial, smallest and largest arclength step in the norm of
            ``(u, lam / lam_scale)``.
        max_points: the path stops after this many points.
        n_eigs: lowest eigenvalues of ``dR/du`` kept per point.
        max_newton: Newton iterations of the corrector per step.
        tol: Newton tolerance of the corrector (the residual's own units).
        locate_tol: special points are located to ``locate_tol * max(|lam|, lam_scale)``.
        progress: show a progress bar (`tqdm`, one tick per accepted point, the load
            factor reached beside it), e.g. in a notebook.
    """

    ds: float = 0.05
    ds_min: float = 1e-8
    ds_max: float = 0.2
    max_points: int = 400
    n_eigs: int = 6
    max_newton: int = 12
    tol: float = 1e-10
    locate_tol: float = 1e-6
    progress: bool = False

    def __check_init__(self):
        for name in ("ds", "ds_min", "ds_max", "tol", "locate_tol"):
            check_positive(name, getattr(self, name))
        check_int_at_least("max_points", self.max_points, 2)
        check_int_at_least("n_eigs", self.n_eigs, 1)
        check_int_at_least("max_newton", self.max_newton, 1)


# a "bifurcation" located where dlam/ds is below this fraction of its value at both ends
# of the step (or of the other sign) is a fold the step went over (lam turns there: ~1e-8
# after `_locate`; at a bifurcation the path passes through with dlam/ds of the order of
# its ends' and of their sign)
FOLD_SLOPE = 1e-3
# the legacy keywords of pseudo_arclength and the continuations, and their fields
SHORTHAND = {name: name for name in ("ds", "ds_min", "ds_max", "max_points", "n_eigs", "max_newton", "tol",
                                     "locate_tol")}


def arclength_settings(solver: PseudoArclength | None, default: PseudoArclength, shorthand: dict,
                       function: str) -> PseudoArclength:
    """`solver`, or `default` with the legacy keywords of `function` applied."""
    return with_shorthand(default if solver is None else solver, shorthand, function=function,
                          argument="solver", fields=SHORTHAND, given=solver is not None)


class SpecialPoint(eqx.Module):
    """A fold (limit point) or bifurcation located between path points ``index`` and
    ``index + 1``: parameter ``lam`` to within ``lam_tol``; ``u`` the state there.

    Attributes:
        kind: ``"fold"`` or ``"bifurcation"``.
        lam, lam_tol: the parameter at the point and the width of its final bracket.
        index: the path point before it.
        eigenvalue_index: which of the ascending eigenvalues crossed zero.
        u: (m,) the unknowns at the point.
    """

    kind: str = eqx.field(static=True)
    lam: float
    lam_tol: float
    index: int = eqx.field(static=True)
    eigenvalue_index: int = eqx.field(static=True)
    u: np.ndarray


class Path(eqx.Module):
    """A solution curve of `pseudo_arclength`.

    Attributes:
        u: (n, m) unknowns per point.
        lam: (n,) the parameter.
        dlam_ds: (n,) the tangent's parameter component.
        eigenvalues: (n, k) lowest eigenvalues of the symmetric ``dR/du``, ascending.
        special: the `SpecialPoint`s crossed, in path order.
        result: a `CONTINUATION_RESULTS` code (`reason` explains it).
    """

    u: np.ndarray
    lam: np.ndarray
    dlam_ds: np.ndarray
    eigenvalues: np.ndarray
    special: list
    result: CONTINUATION_RESULTS

    @property
    def completed(self) -> bool:
        """The path reached `lam_stop`."""
        return bool(self.result == CONTINUATION_RESULTS.successful)

    @property
    def reason(self) -> str:
        """Why the path ended before `lam_stop` (empty when completed)."""
        return CONTINUATION_RESULTS[self.result]

    @property
    def folds(self):
        return [p for p in self.special if p.kind == "fold"]

    @property
    def bifurcations(self):
        return [p for p in self.special if p.kind == "bifurcation"]


def _correct_impl(fun, max_newton, tol, y_pred, y_c, t, ds, args, lam_scale):
    """Newton on ``[R(u, lam); t . (y - y_c) - ds] = 0`` from ``y_pred``: ``(y, ok, iterations,
    J)`` with ``J = [R_u, R_lam lam_scale]`` (m, m + 1) at the last iterate."""
    m = y_pred.shape[0] - 1

    def F(y, _):
        r = fun(y[:m], y[m] * lam_scale, args)
        return jnp.concatenate([r, (jnp.dot(t, y - y_c) - ds)[None]])

    # DenseNewton keeps the Jacobian of its last iterate: its first m rows are
    # ``[R_u, R_lam lam_scale]``, from which `_bordered_tangent` takes the path's
    # tangent and the eigenvalues (no second Jacobian program to compile)
    sol = optx.root_find(F, DenseNewton(rtol=tol, atol=tol), y_pred, None, max_steps=max_newton, throw=False)
    y = newton_answer(sol)  # the last step applied
    r = F(y, None)
    ok = (sol.result == optx.RESULTS.successful) & jnp.all(jnp.isfinite(r))
    return y, ok, sol.stats["num_steps"], sol.state.tangent[:m]


# `fun` (static, by identity), `max_newton` and `tol` (static numbers) key the program
correct = exported_jit(_correct_impl)


class BorderedJacobian(eqx.Module):
    """``[R_u, R_lam lam_scale]`` of a rod residual in O(N) form: `correct_bordered`'s
    counterpart of the dense (m, m + 1) Jacobian.

    Attributes:
        blocks: ``R_u`` as `TangentBlocks` in the padded nodal ordering (identity at the
            components ``R`` does not carry).
        free: (n, 9) the components that are ``u``'s, in ``u``'s order.
        g: (m,) ``R_lam lam_scale``.
        coupling: ``(index (c,), H (c, c))``: the part ``E H E^T`` of ``R_u`` outside the
            block tridiagonal, in the padded flat ordering (zero rows and columns at the
            components ``R`` does not carry); None: none.
    """

    blocks: TangentBlocks
    free: Array
    g: Array
    coupling: tuple | None = None

    def solve(self, rhs: Float[Array, "m k"]) -> Float[Array, "m k"]:
        """``R_u^{-1} rhs`` by block Thomas elimination (O(N)), with the coupling by
        Woodbury's identity."""
        n = self.free.shape[0]
        idx = jnp.flatnonzero(self.free.reshape(-1), size=rhs.shape[0])
        full = jnp.zeros((n * BLOCK, rhs.shape[1]), rhs.dtype).at[idx].set(rhs)
        b = self.blocks
        factor = block_tridiagonal_factor(b.diag, b.upper, b.lower)
        if self.coupling is not None:
            factor = coupled_factor(factor, *self.coupling)
        x = factor.solve(full.reshape(n, BLOCK, -1))
        return x.reshape(n * BLOCK, -1)[idx]

    def bordered_solve(self, t, rhs_u, rhs_c):
        """``[R_u, g; t^T] (du, dl) = (rhs_u, rhs_c)`` by Keller's block elimination."""
        ab = self.solve(jnp.stack([self.g, rhs_u], axis=1))
        a, b = ab[:, 0], ab[:, 1]
        m = a.shape[0]
        dl = (rhs_c - jnp.dot(t[:m], b)) / (t[m] - jnp.dot(t[:m], a))
        return jnp.concatenate([b - dl * a, dl[None]])


class _BorderedNewtonState(eqx.Module):
    y: Array
    jacobian: BorderedJacobian  # at y
    f: Array
    diff: Array


class BorderedNewton(KeptTangentNewton):
    """Newton on the augmented system of the corrector with the bordered step by block
    elimination; the iterates and stopping rule of `DenseNewton` (`KeptTangentNewton`).

    Attributes:
        rtol, atol: tolerances of the Cauchy termination.
        linearise: ``(y, args) -> (F, BorderedJacobian, step)`` at ``y`` (static).
        norm: the norm of the criterion.
    """

    rtol: float
    atol: float
    linearise: Callable = eqx.field(static=True)
    norm: Callable = eqx.field(static=True, default=optx.max_norm)

    def init(self, fn, y, args, options, f_struct, aux_struct, tags) -> _BorderedNewtonState:
        del fn, options, aux_struct, tags
        J = jax.tree_util.tree_map(lambda x: jnp.zeros(x.shape, x.dtype), jax.eval_shape(self.linearise, y, args)[1])
        return _BorderedNewtonState(y=y, jacobian=J, f=jnp.full(f_struct.shape, jnp.inf, y.dtype),
                                    diff=jnp.zeros_like(y))

    def step(self, fn, y, args, options, state: _BorderedNewtonState, tags):
        del fn, options, tags
        y = y - state.diff
        f, J, diff = self.linearise(y, args)
        return y, _BorderedNewtonState(y=y, jacobian=J, f=f, diff=diff), None


def _correct_bordered_impl(fun, tangent_blocks, max_newton, tol, y_pred, y_c, t, ds, args, lam_scale):
    """`_correct_impl` with the bordered Newton step by block elimination (`BorderedNewton`,
    `BorderedJacobian`): O(N) per step.  ``tangent_blocks(u, lam, args) -> (TangentBlocks,
    free (n, 9))`` or ``(TangentBlocks, free, coupling)`` is ``R_u``."""
    m = y_pred.shape[0] - 1

    def F(y, _):
        r = fun(y[:m], y[m] * lam_scale, args)
        return jnp.concatenate([r, (jnp.dot(t, y - y_c) - ds)[None]])

    def linearise(y, _):
        # R and R_lam lam_scale in one forward pass; R_u as blocks
        r, g = jax.jvp(lambda l: fun(y[:m], l * lam_scale, args), (y[m],), (jnp.ones_like(y[m]),))
        blocks, free, *coupling = tangent_blocks(y[:m], y[m] * lam_scale, args)
        J = BorderedJacobian(blocks=blocks, free=free, g=g, coupling=coupling[0] if coupling else None)
        f = jnp.concatenate([r, (jnp.dot(t, y - y_c) - ds)[None]])
        return f, J, J.bordered_solve(t, f[:m], f[m])

    sol = optx.root_find(F, BorderedNewton(rtol=tol, atol=tol, linearise=linearise), y_pred, None,
                         max_steps=max_newton, throw=False)
    y = newton_answer(sol)  # the last step applied
    ok = (sol.result == optx.RESULTS.successful) & jnp.all(jnp.isfinite(F(y, None)))
    return y, ok, sol.stats["num_steps"], sol.state.jacobian


correct_bordered = exported_jit(_correct_bordered_impl)


@exported_jit  # n_eigs, a Python int, is static
def _bordered_tangent_blocks(J: BorderedJacobian, t_prev, n_eigs):
    """`_bordered_tangent` from a `BorderedJacobian`: ``t`` by block elimination, the
    `n_eigs` lowest eigenvalues of ``R_u`` by `lowest_eigenpairs`."""
    m = J.g.shape[0]
    t = J.bordered_solve(t_prev, jnp.zeros(m), jnp.ones(()))
    k = min(n_eigs, m)
    return t / jnp.linalg.norm(t), lowest_eigenpairs(J.blocks, J.free, k, coupling=J.coupling).values


@exported_jit  # n_eigs, a Python int, is static
def _bordered_tangent(J, t_prev, n_eigs):
    """From ``J = [R_u, R_lam lam_scale]`` (m, m + 1): the unit tangent ``t`` of the
    bordered system ``[J; t_prev] t = e_m`` and the `n_eigs` lowest eigenvalues of the
    symmetric part of ``R_u``."""
    m = J.shape[0]
    t = jnp.linalg.solve(jnp.concatenate([J, t_prev[None]]), jnp.zeros(m + 1).at[m].set(1.0))
    w = jnp.linalg.eigvalsh(0.5 * (J[:, :m] + J[:, :m].T))
    return t / jnp.linalg.norm(t), w[: min(n_eigs, m)]


def jacobian_at(fun: Callable, u, lam, args, solver: PseudoArclength | None = None) -> Float[Array, "m m+1"]:
    """``[R_u, R_lam]`` (m, m + 1) at a solution ``(u, lam)``, from the corrector of `solver`
    (default `PseudoArclength()`) at fixed ``lam`` started there: Newton stops at its first
    iterate, whose Jacobian it keeps -- the same compiled program as a continuation of `fun`
    with those settings, not one of its own."""
    s = PseudoArclength() if solver is None else solver
    u = np.asarray(u, np.float64)
    m = u.shape[0]
    y = np.concatenate([u, [float(lam)]])  # lam_scale = 1
    e_lam = np.zeros(m + 1)
    e_lam[m] = 1.0
    _, _, _, J = correct(fun, s.max_newton, s.tol, y, y, e_lam, np.asarray(0.0), args, np.asarray(1.0))
    return J


def pseudo_arclength(
    fun: Callable,
    u0,
    lam0,
    args=None,
    *,
    lam_stop,
    solver: PseudoArclength | None = None,
    lam_scale=1.0,
    direction=1.0,
    stop_at_first_fold=False,
    tangent0=None,
    tangent_blocks: Callable | None = None,
    accept: Callable | None = None,
    **shorthand,
) -> Path:
    """Follow ``R(u, lam) = 0`` from the solution ``(u0, lam0)`` until ``lam`` reaches
    `lam_stop` (the last point is then exactly at `lam_stop`), ``solver.max_points`` points,
    or the first fold if `stop_at_first_fold`.

    Arguments:
        fun: ``(u (m,), lam, args) -> R (m,)``; its ``dR/du`` should be symmetric (a
            gradient) for the eigenvalues to mean stability.  Pass one function object
            (not a fresh closure) for problems of one family: it keys the compilation.
        u0, lam0: a solution to start from (``ValueError`` where ``dR/du`` is not finite there).
        args: a pytree of arrays passed to `fun` (traced, not compiled in).
        lam_stop: the parameter value to stop at.
        solver: the step control and corrector (`PseudoArclength`; its defaults by default).
        lam_scale: scale of the parameter in the arclength.
        direction: initial sign of ``dlam/ds``.
        stop_at_first_fold: end the path at the first fold.
        tangent0: the first step's direction in ``(u, lam / lam_scale)`` (m + 1,), e.g. a
            null vector at a bifurcation to switch branches; default the curve's tangent
            with sign `direction`.
        tangent_blocks: ``(u, lam, args) -> (TangentBlocks, free (n, 9))``, ``dR/du`` of a
            rod as 9 x 9 blocks in the padded nodal ordering (identity at the components
            ``u`` does not carry) and the mask of ``u``'s components: the corrector then
            solves its bordered system by block elimination and the eigenvalues come from
            `lowest_eigenpairs`, O(N) in all (`correct_bordered`); default the dense
            Jacobian (`correct`).  It may return a third item, ``(index, H)``: a coupling
            ``E H E^T`` of distant components added to the blocks (element-pair contact;
            `BorderedJacobian`).  Pass one function object per family, as for `fun`.
        accept: ``(y_from, y_to) -> bool`` on ``(u, lam / lam_scale)`` (m + 1,): whether a
            corrected point may follow the last one (e.g. the straight move between them
            keeps every contact gap positive); a refused step is retried shorter, and the
            path ends with ``infeasible_step`` below ``ds_min``.  Default: every step.
        **shorthand: the fields of `PseudoArclength` as keywords (``ds=...``), kept for one
            release.

    Returns:
        A `Path` with the folds and bifurcations it crossed.
    """
    require_x64()
    s = arclength_settings(solver, PseudoArclength(), shorthand, "pseudo_arclength")
    # The path's bookkeeping is NumPy (eager jax.numpy would compile each of its small
    # operations anew for every problem size); scalars go in as arrays: Python floats
    # would be static and recompile every call.
    f64 = lambda v: np.asarray(v, np.float64)

    def corrector(yp, yc, t, d):
        if tangent_blocks is None:
            y, ok, its, J = correct(fun, s.max_newton, s.tol, yp, yc, t, f64(d), args, f64(lam_scale))
        else:
            y, ok, its, J = correct_bordered(fun, tangent_blocks, s.max_newton, s.tol, f64(yp), f64(yc), f64(t),
                                             f64(d), args, f64(lam_scale))
        return np.asarray(y), bool(ok), int(its), J

    def tangent_at(J, tp):
        if tangent_blocks is None:
            t, w = _bordered_tangent(J, tp, s.n_eigs)
        else:
            t, w = _bordered_tangent_blocks(J, f64(tp), s.n_eigs)
        return np.asarray(t), np.asarray(w)

    u0 = np.asarray(u0, np.float64)
    m = u0.shape[0]
    lam0 = float(lam0)
    y = np.concatenate([u0, [lam0 / lam_scale]])
    e_lam = np.zeros(m + 1)
    e_lam[m] = 1.0
    # The Jacobian at the start, from a corrector at fixed lam started there: u0 solves R,
    # so Newton stops at its first iterate, whose Jacobian it keeps -- also where its step
    # is not finite (the bordered matrix is singular at a bifurcation point, where
    # `switch_branch` starts with its own `tangent0`).
    _, _, _, J = corrector(y, y, e_lam, 0.0)
    if not all(np.all(np.isfinite(np.asarray(a))) for a in jax.tree_util.tree_leaves(J)):
        raise ValueError("pseudo_arclength: the Jacobian of fun at (u0, lam0) is not finite")
    t, w0 = tangent_at(J, e_lam * float(np.sign(direction) or 1.0))
    if tangent0 is not None:
        t = np.asarray(tangent0, np.float64)
        if t.shape != (m + 1,):
            raise ValueError(f"tangent0 must have shape ({m + 1},), got {tuple(t.shape)}")
        t = t / np.linalg.norm(t)
    ys, ts, ws = [y], [t], [w0]
    special, result = [], CONTINUATION_RESULTS.max_points
    stop = float(lam_stop) / lam_scale
    sense = np.sign(stop - y[m]) or 1.0
    ds = s.ds
    bar = progress_bar(s.progress, total=s.max_points, desc="continuation", unit="point")
    while len(ys) < s.max_points:
        y_pred = y + ds * t
        y_new, ok, its, J = corrector(y_pred, y, t, ds)
        if not ok:
            ds *= 0.5
            if ds < s.ds_min:
                result = CONTINUATION_RESULTS.corrector_failed
                break
            continue
        t_new, w_new = tangent_at(J, t)
        # a corrector that lands far from the predictor, or a sharp turn of the tangent,
        # means the step jumped to another part of the curve: retry shorter
        jumped = float(np.linalg.norm(y_new - y_pred)) > 0.5 * ds or float(t @ t_new) < 0.8
        if jumped:
            ds *= 0.5
            if ds < s.ds_min:
                result = CONTINUATION_RESULTS.turns_too_sharply
                break
            continue
        if accept is not None and not accept(y, y_new):
            ds *= 0.5
            if ds < s.ds_min:
                result = CONTINUATION_RESULTS.infeasible_step
                break
            continue
        crossed_stop = (float(y_new[m]) - stop) * sense > 0
        if crossed_stop:
            # land exactly on lam_stop: solve for the arclength where lam = stop
            y_new, t_new, w_new, ok_end = _land(corrector, tangent_at, y, t, ds, stop, m)
            if not ok_end or (accept is not None and not accept(y, y_new)):
                result = CONTINUATION_RESULTS.landing_failed
                break
        n_old, n_new = int(np.sum(ws[-1] < 0)), int(np.sum(w_new < 0))
        if n_old != n_new:
            k = min(n_old, n_new)  # in ascending order, the eigenvalue that crossed zero
            kind = "fold" if np.sign(ts[-1][m]) != np.sign(t_new[m]) else "bifurcation"
            point, dlam_ds = _locate(corrector, tangent_at, y, ws[-1], t, float(t @ (y_new - y)), k, kind,
                                     len(ys) - 1, m, lam_scale, s.locate_tol)
            ends = min(abs(float(ts[-1][m])), abs(float(t_new[m])))
            turned = dlam_ds * float(ts[-1][m]) < 0 or abs(dlam_ds) < FOLD_SLOPE * ends
            if kind == "bifurcation" and turned and not crossed_stop:
                # the eigenvalue vanishes where lam turns or runs back (past a fold), yet
                # lam goes on the same way at both ends of the step: it went over the fold
                # onto another part of the curve (a branch beyond, with the stability
                # changed).  Retry shorter
                ds *= 0.5
                if ds < s.ds_min:
                    result = CONTINUATION_RESULTS.turns_too_sharply
                    break
                continue
            special.append(point)
        ys.append(y_new)
        ts.append(t_new)
        ws.append(w_new)
        y, t = y_new, t_new
        bar.update()
        bar.set_postfix_str(f"lam = {float(y[m]) * lam_scale:.6g}")
        if crossed_stop:
            result = CONTINUATION_RESULTS.successful
            break
        if stop_at_first_fold and any(p.kind == "fold" for p in special):
            result = CONTINUATION_RESULTS.stopped_at_fold
            break
        ds = min(ds * (1.5 if its <= 4 else 1.0), s.ds_max)
    bar.close()
    Y = np.array(ys)
    return Path(u=Y[:, :m], lam=Y[:, m] * lam_scale, dlam_ds=np.array(ts)[:, m], eigenvalues=np.array(ws),
                special=special, result=result)


def _land(corrector, tangent_at, y, t, ds, stop, m):
    """Correct onto ``lam = stop`` (Newton in u at fixed lam) from the secant point."""
    # (a signed guard: on a path along which lam decreases, t[m] < 0)
    step = float(t[m]) * ds
    frac = (stop - float(y[m])) / (step if abs(step) > 1e-300 else 1e-300)
    y_guess = y + frac * ds * t
    # fixed-parameter corrector: constraint lam = stop, i.e. tangent e_lam
    e, anchor = np.zeros(m + 1), np.zeros(m + 1)
    e[m], anchor[m] = 1.0, stop
    y_end, ok, _, J = corrector(y_guess, anchor, e, 0.0)
    if not ok:
        # Where lam changes slowly along the path (dlam/ds small) the fixed-lam Newton can
        # start too far away: walk the arclength onto lam = stop by secant steps with the
        # ordinary corrector, then fix lam from there.
        d, y_near = frac * ds, None
        for _ in range(4):
            y_try, ok_try, _, _ = corrector(y + d * t, y, t, d)
            if not ok_try or float(y_try[m]) == float(y[m]):
                break
            y_near = y_try
            if abs(float(y_try[m]) - stop) <= 1e-10 * max(abs(stop), 1.0):
                break
            d *= (stop - float(y[m])) / (float(y_try[m]) - float(y[m]))
        if y_near is not None:
            y_near = y_near.copy()
            y_near[m] = stop
            y_end, ok, _, J = corrector(y_near, anchor, e, 0.0)
    if not ok:
        return y, t, None, False
    t_end, w_end = tangent_at(J, t)
    return y_end, t_end, w_end, True


def _locate(corrector, tangent_at, y, w_y, t, ds, k, kind, index, m, lam_scale, tol):
    """The point on the arclength s in (0, ds) from ``y`` where eigenvalue k vanishes
    (``w_y``: the eigenvalues at ``y``), by `illinois`, refined until both the parameter's
    and the arclength's brackets are within `tol`: ``(SpecialPoint, dlam/ds there)`` (the
    unit tangent's parameter component, ~0 at a fold)."""
    lam_at, last = {0.0: float(y[m]) * lam_scale}, {}

    def eigenvalue(s):
        y_s, ok, _, J = corrector(y + s * t, y, t, s)
        ok = ok and float(np.linalg.norm(y_s - y - s * t)) <= 0.5 * s
        lam_at[s] = float(y_s[m]) * lam_scale
        t_s, w_s = tangent_at(J, t)
        last["y"], last["t"] = y_s, t_s
        return float(w_s[k]), ok

    fb, _ = eigenvalue(ds)
    scale = max(abs(lam_at[0.0]), lam_scale)

    def converged(a, b, s, fs):
        # at a fold lam is flat in s: the lam bracket closes long before the s bracket,
        # which is refined too so that the state at the point is accurate
        return abs(lam_at[b] - lam_at[a]) < tol * scale and abs(b - a) < tol * max(ds, 1.0)

    a, _, b, _, s, _ = illinois(eigenvalue, 0.0, float(w_y[k]), ds, fb, stop=converged, max_iter=100)
    y_s = last["y"]
    point = SpecialPoint(kind=kind, lam=lam_at[s], lam_tol=abs(lam_at[b] - lam_at[a]), index=index,
                         eigenvalue_index=k, u=np.asarray(y_s[:m]))
    return point, float(last["t"][m])
