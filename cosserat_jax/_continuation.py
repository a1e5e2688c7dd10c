"""Continuation: batched solves, and pseudo-arclength paths that pass limit points.

`pseudo_arclength` follows the solution curve of any residual ``R(u, lam) = 0`` (u: (m,),
lam: scalar) by arclength: a bordered tangent predictor (nonsingular at folds, where
``dR/du`` is), a Newton corrector (`DenseNewton` through `optimistix.root_find`) on the
augmented system ``[R(u, lam); t . (y - y_i) - ds] = 0`` with its exact Jacobian by
``jax.jacfwd`` -- the Jacobian it keeps also gives the next tangent and the eigenvalues --, and step-size
control (halve on failure, grow after easy steps).  Between consecutive points the lowest
eigenvalues of the symmetric ``dR/du`` are compared; a sign change is a *fold* when the load
component of the tangent changes sign too, a *bifurcation* otherwise, and is located by
regula falsi on the arclength to the requested tolerance in ``lam``.

`continue_load` applies it to a rod (``lam`` = load factor of a `Boundary`), `solve_batch`
maps `solve_equilibrium` over a batch of loads (and rods or boundaries) in one jitted call.
"""

import concurrent.futures
import dataclasses
import functools
import inspect
from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from ._arrays import traced
from ._boundary import Boundary
from ._energy import Rod
from ._newton import DenseNewton, newton_answer
from ._postprocess import clamp_curvature, hourglass_indicator
from ._static import (
    default_scales,
    residual,
    solve_equilibrium,
    to_state,
    to_unknowns,
)
from ._validate import check_int_at_least, check_positive, require_x64

# Concrete batches up to this size on one CPU device are solved case by case through
# `solve_equilibrium`'s shared program (`solve_batch`, ``batch_size="auto"``): the mapped
# solve is slower than it per case only through the ~5 s of its own compilation, while
# the Python loop costs ~25 ms more per case (benchmarks/bench_sweep.py: 256 cases).
SMALL_BATCH = 32


def solve_batch(rod: Rod, boundary: Boundary, load, *, X0=None, load_start=0.0,
                batched_rod: bool = False, batched_boundary: bool = False, devices=None,
                batch_size: int | str | None = "auto", **solve_kwargs):
    """Solve one equilibrium per load case: a jitted, mapped solve (small concrete batches
    on CPU: case by case through `solve_equilibrium`'s program, see `batch_size`).

    With several devices the batch is sharded over them: each device solves its slice, and
    the results are global arrays with a `NamedSharding` on the 1-D mesh ``("batch",)``.
    The batch is padded to a multiple of the device count and trimmed after.
    The same call runs on one CPU, several GPUs, or -- after `jax.distributed.initialize()`
    on every host, each process calling with the same full batch -- several hosts.

    Arguments:
        rod: one `Rod`, or with ``batched_rod=True`` a batch of rods (every leaf with a
            leading axis B), e.g. ``jax.vmap(lambda k: problems.paper_rod(8, k=k))(ks)``
            for a sweep over the hour-glass constant (any scalar parameter of the model).
        boundary: the boundary conditions, shared by all cases; with
            ``batched_boundary=True`` one per case (every array leaf with a leading axis
            B, the same prescribed components), e.g. loads in several directions:
            ``jax.tree_util.tree_map(lambda *a: jnp.stack(a), b1, b2)``.  One compiled
            solve then serves cases that differ in their boundary too.
        load: (B,) load factors.
        X0: optional (B, N+1, 3, 3) starting states (equilibria at `load_start`).
        load_start: scalar or (B,) load factors of `X0`.
        devices: the devices to shard the batch over (default: all of `jax.devices()`; one
            device, or ``[jax.devices()[0]]``, gives the plain vmapped call).
        batch_size: solve the cases in vmapped chunks of this size, one chunk after the
            other inside the same jitted call (`jax.lax.map`); None: the whole batch (per
            device) in one vmap.  ``"auto"`` (default): 1 on CPU, None on accelerators.
            On CPU one case at a time is fastest (measured, 256 cases at N = 32: 13.4 s
            against 58.5 s for one vmap -- the vmapped working set leaves the cache and a
            vmapped while_loop runs until its slowest case -- and 20.2 s for a Python loop).
            With ``"auto"`` on one CPU device, up to `SMALL_BATCH` cases given as concrete
            arrays (not traced) are solved one after the other by `solve_equilibrium`'s
            own compiled program, which every other solve of the rod size shares: a few
            cases then cost no compilation of their own (a mapped solve is a new program
            of ~5 s).  Inside `jit`/`grad`/`vmap` the batch is always one mapped solve.
        **solve_kwargs: static settings of `solve_equilibrium` (``throw`` is forced off).

    Returns:
        A `StaticSolution` whose leaves carry the leading batch axis B; every case has its own
        ``converged`` flag and ``result`` code (`result_messages`), and a failing case leaves
        the others intact.  Calls with the same shapes and settings reuse one compilation.
    """
    load = jnp.atleast_1d(jnp.asarray(load, jnp.float64))
    B = load.shape[0]
    nodes = rod.reference.nodes
    shape = nodes.shape[-3:]
    X0 = jnp.broadcast_to(nodes, (B,) + shape) if X0 is None else X0
    X0 = jnp.asarray(X0, jnp.float64)
    if X0.shape != (B,) + shape:
        raise ValueError(f"X0 must have shape {(B,) + shape}, got {X0.shape}")
    load_start = jnp.broadcast_to(jnp.asarray(load_start, jnp.float64), (B,))
    auto = batch_size == "auto"
    if auto:
        batch_size = 1 if jax.default_backend() == "cpu" else None
    if batch_size is not None:
        check_int_at_least("batch_size", batch_size, 1)
    for name, flag, tree in (("rod", batched_rod, rod), ("boundary", batched_boundary, boundary)):
        sizes = {a.shape[0] if a.ndim else None for a in jax.tree_util.tree_leaves(tree) if eqx.is_array(a)} if flag else {B}
        if sizes != {B}:
            raise ValueError(f"batched_{name}=True needs every array of the {name} with a leading axis of "
                             f"the {B} load cases, got leading sizes {sorted(sizes, key=str)}")
    settings = tuple(sorted(dict(solve_kwargs, throw=False, batch_size=batch_size).items()))
    batched = (bool(batched_rod), bool(batched_boundary))
    devices = list(jax.devices() if devices is None else devices)
    if (auto and B <= SMALL_BATCH and len(devices) <= 1 and devices[0].platform == "cpu"
            and not traced(rod, boundary, load, X0, load_start)):
        return _solve_one_by_one(rod, boundary, load, X0, load_start, batched, dict(solve_kwargs))
    if len(devices) <= 1:
        return _batched_solve(rod, boundary, load, X0, load_start, batched, settings)
    pad = (-B) % len(devices)
    padded = lambda a: jnp.concatenate([a, jnp.repeat(a[-1:], pad, axis=0)]) if pad else a
    pad_tree = lambda t: jax.tree_util.tree_map(lambda a: padded(a) if eqx.is_array(a) else a, t)
    rod = pad_tree(rod) if batched_rod else rod
    boundary = pad_tree(boundary) if batched_boundary else boundary
    out = _sharded_solve(rod, boundary, padded(load), padded(X0), padded(load_start),
                         batched, settings, devices)
    return jax.tree_util.tree_map(lambda a: a[:B], out) if pad else out


def _solve_one_by_one(rod, boundary, load, X0, load_start, batched, solve_kwargs):
    """`solve_batch`'s result from one `solve_equilibrium` call per case (concrete inputs)."""
    # NumPy slices: indexing a JAX array eagerly compiles a slicing program per leaf shape
    case = lambda tree, i: jax.tree_util.tree_map(lambda a: np.asarray(a)[i] if eqx.is_array(a) else a, tree)
    load, X0, load_start = np.asarray(load), np.asarray(X0), np.asarray(load_start)
    sols = [solve_equilibrium(case(rod, i) if batched[0] else rod, case(boundary, i) if batched[1] else boundary,
                              load=load[i], X0=X0[i], load_start=load_start[i], **dict(solve_kwargs, throw=False))
            for i in range(load.shape[0])]
    # stacked in NumPy: eager stacking would compile once per batch size and leaf shape
    return jax.tree_util.tree_map(lambda *a: jax.device_put(np.stack([np.asarray(x) for x in a])), *sols)


def _vmapped_solve(rod, boundary, load, X0, load_start, batched, settings):
    kw = dict(settings)
    batch_size = kw.pop("batch_size")
    batched_rod, batched_boundary = batched
    # the shared ones enter as closed-over constants, the batched ones are mapped over
    shared = {k: v for k, v, b in (("r", rod, batched_rod), ("b", boundary, batched_boundary)) if not b}
    mapped = {k: v for k, v, b in (("r", rod, batched_rod), ("b", boundary, batched_boundary)) if b}

    def one(m, lo, x, s):
        parts = {**shared, **m}
        return solve_equilibrium(parts["r"], parts["b"], load=lo, X0=x, load_start=s, **kw)

    if batch_size is None:
        return jax.vmap(one)(mapped, load, X0, load_start)
    return jax.lax.map(lambda a: one(*a), (mapped, load, X0, load_start), batch_size=batch_size)


_batched_solve = eqx.filter_jit(_vmapped_solve)


def _sharded_solve(rod, boundary, load, X0, load_start, batched, settings, devices):
    # One vmapped solve per device on its slice of the batch, dispatched asynchronously so
    # the devices run concurrently and share no collectives (a slow case stalls only its
    # own slice); the slices are then joined into global arrays with a NamedSharding.
    # (A GSPMD-partitioned vmapped while_loop synchronises every iteration across devices;
    # lineax/optimistix solves do not run under `shard_map`.)
    P = jax.sharding.PartitionSpec
    sharding = jax.sharding.NamedSharding(jax.sharding.Mesh(np.array(devices), ("batch",)), P("batch"))
    chunk = load.shape[0] // len(devices)
    index_map = sharding.addressable_devices_indices_map((load.shape[0],))

    def on(dev):
        sl = index_map[dev][0]
        part = lambda t, b: jax.tree_util.tree_map(lambda a: a[sl] if eqx.is_array(a) else a, t) if b else t
        args = jax.device_put((part(rod, batched[0]), part(boundary, batched[1]), load[sl], X0[sl],
                               load_start[sl]), dev)
        return _batched_solve(*args, batched, settings)

    local = [d for d in devices if d.process_index == jax.process_index()]
    # each device gets its own executable; XLA compiles them in parallel threads
    with concurrent.futures.ThreadPoolExecutor(len(local)) as pool:
        outs = list(pool.map(on, local))

    def join(*leaves):
        shape = (chunk * len(devices),) + leaves[0].shape[1:]
        return jax.make_array_from_single_device_arrays(shape, sharding, list(leaves))

    return jax.tree_util.tree_map(join, *outs)


# ------------------------------------------------------------------ pseudo-arclength


@dataclasses.dataclass(frozen=True)
class SpecialPoint:
    """A fold (limit point) or bifurcation located between path points ``index`` and
    ``index + 1``: load ``lam`` to within ``lam_tol``; ``u`` the state there."""

    kind: str
    lam: float
    lam_tol: float
    index: int
    eigenvalue_index: int
    u: np.ndarray


@dataclasses.dataclass(frozen=True)
class Path:
    """A solution curve: per point the unknowns, the parameter, the tangent's parameter
    component and the lowest eigenvalues of the symmetric ``dR/du``."""

    u: np.ndarray  # (n, m)
    lam: np.ndarray  # (n,)
    dlam_ds: np.ndarray  # (n,)
    eigenvalues: np.ndarray  # (n, k), ascending
    special: list
    completed: bool
    reason: str

    @property
    def folds(self):
        return [p for p in self.special if p.kind == "fold"]

    @property
    def bifurcations(self):
        return [p for p in self.special if p.kind == "bifurcation"]


class _Steps(eqx.Module):
    """The jitted corrector of one continuation problem; `fun` is static (hashed by
    identity), its data travel in ``args``, so repeated continuations of one problem family
    share one compilation."""

    fun: Callable = eqx.field(static=True)
    n_eigs: int = eqx.field(static=True)
    max_newton: int = eqx.field(static=True)
    tol: float = eqx.field(static=True)

    def correct(self, y_pred, y_c, t, ds, args, lam_scale):
        m = y_pred.shape[0] - 1

        def F(y, _):
            r = self.fun(y[:m], y[m] * lam_scale, args)
            return jnp.concatenate([r, (jnp.dot(t, y - y_c) - ds)[None]])

        # DenseNewton keeps the Jacobian of its last iterate: its first m rows are
        # ``[R_u, R_lam lam_scale]``, from which `_bordered_tangent` takes the path's
        # tangent and the eigenvalues (no second Jacobian program to compile)
        sol = optx.root_find(F, DenseNewton(rtol=self.tol, atol=self.tol), y_pred, None,
                             max_steps=self.max_newton, throw=False)
        y = newton_answer(sol)  # the last step applied
        r = F(y, None)
        ok = (sol.result == optx.RESULTS.successful) & jnp.all(jnp.isfinite(r))
        return y, ok, sol.stats["num_steps"], sol.state.tangent[:m]


# `to_unknowns` as one program for the eager calls below (its ~40 small operations were
# each compiled anew per rod size)
_unknowns = eqx.filter_jit(to_unknowns)


@functools.partial(jax.jit, static_argnums=2)
def _bordered_tangent(J, t_prev, n_eigs):
    """From ``J = [R_u, R_lam lam_scale]`` (m, m + 1): the unit tangent ``t`` of the
    bordered system ``[J; t_prev] t = e_m`` and the `n_eigs` lowest eigenvalues of the
    symmetric part of ``R_u``."""
    m = J.shape[0]
    t = jnp.linalg.solve(jnp.concatenate([J, t_prev[None]]), jnp.zeros(m + 1).at[m].set(1.0))
    w = jnp.linalg.eigvalsh(0.5 * (J[:, :m] + J[:, :m].T))
    return t / jnp.linalg.norm(t), w[: min(n_eigs, m)]


def pseudo_arclength(
    fun: Callable,
    u0,
    lam0,
    args=None,
    *,
    lam_stop,
    ds=0.05,
    ds_min=1e-8,
    ds_max=0.2,
    lam_scale=1.0,
    direction=1.0,
    max_points=400,
    n_eigs=6,
    max_newton=12,
    tol=1e-10,
    locate_tol=1e-6,
    stop_at_first_fold=False,
    tangent0=None,
) -> Path:
    """Follow ``R(u, lam) = 0`` from the solution ``(u0, lam0)`` until ``lam`` reaches
    `lam_stop` (the last point is then exactly at `lam_stop`), `max_points` points, or the
    first fold if `stop_at_first_fold`.

    Arguments:
        fun: ``(u (m,), lam, args) -> R (m,)``; its ``dR/du`` should be symmetric (a
            gradient) for the eigenvalues to mean stability.  Pass one function object
            (not a fresh closure) for problems of one family: it keys the compilation.
        u0, lam0: a solution to start from (``ValueError`` where ``dR/du`` is not finite there).
        args: a pytree of arrays passed to `fun` (traced, not compiled in).
        lam_stop: the parameter value to stop at.
        ds, ds_min, ds_max: initial, smallest and largest arclength step in the norm of
            ``(u, lam / lam_scale)``.
        lam_scale: scale of the parameter in the arclength.
        direction: initial sign of ``dlam/ds``.
        n_eigs: number of lowest eigenvalues kept per point.
        tol: Newton tolerance of the corrector (the residual's own units).
        locate_tol: special points are located to ``locate_tol * max(|lam|, lam_scale)``.
        tangent0: the first step's direction in ``(u, lam / lam_scale)`` (m + 1,), e.g. a
            null vector at a bifurcation to switch branches; default the curve's tangent
            with sign `direction`.

    Returns:
        A `Path` with the folds and bifurcations it crossed.
    """
    require_x64()
    check_positive("ds", ds)
    check_int_at_least("max_points", max_points, 2)
    steps = _Steps(fun, int(n_eigs), int(max_newton), float(tol))
    # The path's bookkeeping is NumPy (eager jax.numpy would compile each of its small
    # operations anew for every problem size); scalars go in as arrays: Python floats
    # would be static and recompile every call.
    f64 = lambda v: np.asarray(v, np.float64)
    correct_j = _jitted(steps)

    def correct(yp, yc, t, d):
        y, ok, its, J = correct_j(yp, yc, t, f64(d), args, f64(lam_scale))
        return np.asarray(y), bool(ok), int(its), J

    def tangent_at(J, tp):
        t, w = _bordered_tangent(J, tp, steps.n_eigs)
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
    _, _, _, J = correct(y, y, e_lam, 0.0)
    if not np.all(np.isfinite(np.asarray(J))):
        raise ValueError("pseudo_arclength: the Jacobian of fun at (u0, lam0) is not finite")
    t, w0 = tangent_at(J, e_lam * float(np.sign(direction) or 1.0))
    if tangent0 is not None:
        t = np.asarray(tangent0, np.float64)
        if t.shape != (m + 1,):
            raise ValueError(f"tangent0 must have shape ({m + 1},), got {tuple(t.shape)}")
        t = t / np.linalg.norm(t)
    ys, ts, ws = [y], [t], [w0]
    special, reason, completed = [], "", False
    stop = float(lam_stop) / lam_scale
    sense = np.sign(stop - y[m]) or 1.0
    while len(ys) < max_points:
        y_pred = y + ds * t
        y_new, ok, its, J = correct(y_pred, y, t, ds)
        if not ok:
            ds *= 0.5
            if ds < ds_min:
                reason = f"the corrector failed with the smallest step ds_min = {ds_min:g}"
                break
            continue
        t_new, w_new = tangent_at(J, t)
        # a corrector that lands far from the predictor, or a sharp turn of the tangent,
        # means the step jumped to another part of the curve: retry shorter
        jumped = float(np.linalg.norm(y_new - y_pred)) > 0.5 * ds or float(t @ t_new) < 0.8
        if jumped:
            ds *= 0.5
            if ds < ds_min:
                reason = f"the path turns too sharply to follow with ds_min = {ds_min:g}"
                break
            continue
        crossed_stop = (float(y_new[m]) - stop) * sense > 0
        if crossed_stop:
            # land exactly on lam_stop: solve for the arclength where lam = stop
            y_new, t_new, w_new, ok_end = _land(correct, tangent_at, y, t, ds, stop, m)
            if not ok_end:
                reason = "could not land on lam_stop"
                break
        n_old, n_new = int(np.sum(ws[-1] < 0)), int(np.sum(w_new < 0))
        if n_old != n_new:
            k = min(n_old, n_new)  # in ascending order, the eigenvalue that crossed zero
            kind = "fold" if np.sign(ts[-1][m]) != np.sign(t_new[m]) else "bifurcation"
            special.append(_locate(correct, tangent_at, y, ws[-1], t, float(t @ (y_new - y)), k, kind,
                                   len(ys) - 1, m, lam_scale, locate_tol))
        ys.append(y_new)
        ts.append(t_new)
        ws.append(w_new)
        y, t = y_new, t_new
        if crossed_stop:
            completed = True
            break
        if stop_at_first_fold and any(p.kind == "fold" for p in special):
            reason = "stopped at the first fold"
            break
        ds = min(ds * (1.5 if its <= 4 else 1.0), ds_max)
    else:
        reason = f"max_points = {max_points} reached before lam_stop"
    Y = np.array(ys)
    return Path(u=Y[:, :m], lam=Y[:, m] * lam_scale, dlam_ds=np.array(ts)[:, m], eigenvalues=np.array(ws),
                special=special, completed=completed, reason=reason)


_JITTED = {}


def _jitted(steps):
    """One jitted corrector per distinct `_Steps` (equal fun and settings)."""
    if steps not in _JITTED:
        _JITTED[steps] = eqx.filter_jit(steps.correct)
    return _JITTED[steps]


def _land(correct, tangent_at, y, t, ds, stop, m):
    """Correct onto ``lam = stop`` (Newton in u at fixed lam) from the secant point."""
    # (a signed guard: on a path along which lam decreases, t[m] < 0)
    step = float(t[m]) * ds
    frac = (stop - float(y[m])) / (step if abs(step) > 1e-300 else 1e-300)
    y_guess = y + frac * ds * t
    # fixed-parameter corrector: constraint lam = stop, i.e. tangent e_lam
    e, anchor = np.zeros(m + 1), np.zeros(m + 1)
    e[m], anchor[m] = 1.0, stop
    y_end, ok, _, J = correct(y_guess, anchor, e, 0.0)
    if not ok:
        # Where lam changes slowly along the path (dlam/ds small) the fixed-lam Newton can
        # start too far away: walk the arclength onto lam = stop by secant steps with the
        # ordinary corrector, then fix lam from there.
        d, y_near = frac * ds, None
        for _ in range(4):
            y_try, ok_try, _, _ = correct(y + d * t, y, t, d)
            if not ok_try or float(y_try[m]) == float(y[m]):
                break
            y_near = y_try
            if abs(float(y_try[m]) - stop) <= 1e-10 * max(abs(stop), 1.0):
                break
            d *= (stop - float(y[m])) / (float(y_try[m]) - float(y[m]))
        if y_near is not None:
            y_near = y_near.copy()
            y_near[m] = stop
            y_end, ok, _, J = correct(y_near, anchor, e, 0.0)
    if not ok:
        return y, t, None, False
    t_end, w_end = tangent_at(J, t)
    return y_end, t_end, w_end, True


def _locate(correct, tangent_at, y, w_y, t, ds, k, kind, index, m, lam_scale, tol):
    """Regula falsi (Illinois) on the arclength s in (0, ds) for eigenvalue k = 0 (``w_y``:
    the eigenvalues at ``y``)."""

    def at(s):
        y_s, ok, _, J = correct(y + s * t, y, t, s)
        ok = ok and float(np.linalg.norm(y_s - y - s * t)) <= 0.5 * s
        w = tangent_at(J, t)[1]
        return y_s, float(w[k]), ok

    a, fa = 0.0, float(w_y[k])
    yb, fb, _ = at(ds)
    b = ds
    lam_a, lam_b = float(y[m]) * lam_scale, float(yb[m]) * lam_scale
    side = 0
    y_s = yb
    scale = max(abs(lam_a), lam_scale)
    for _ in range(100):
        s = (a * fb - b * fa) / (fb - fa) if fb != fa else 0.5 * (a + b)
        if not (min(a, b) < s < max(a, b)):
            s = 0.5 * (a + b)
        y_s, fs, ok = at(s)
        if not ok:
            s = 0.5 * (a + b)
            y_s, fs, ok = at(s)
        lam_s = float(y_s[m]) * lam_scale
        if np.sign(fs) == np.sign(fa):
            a, fa, lam_a = s, fs, lam_s
            if side == -1:
                fb *= 0.5
            side = -1
        else:
            b, fb, lam_b = s, fs, lam_s
            if side == 1:
                fa *= 0.5
            side = 1
        # at a fold lam is flat in s: the lam bracket closes long before the s bracket,
        # which is refined too so that the state at the point is accurate
        if abs(lam_b - lam_a) < tol * scale and abs(b - a) < tol * max(ds, 1.0):
            break
    lam = float(y_s[m]) * lam_scale
    return SpecialPoint(kind=kind, lam=lam, lam_tol=abs(lam_b - lam_a), index=index,
                        eigenvalue_index=k, u=np.asarray(y_s[:m]))


# ------------------------------------------------------------------ rods


def _rod_residual(u, t, args):
    """The rod's residual along a path parameter ``t``: loads, moments and body force of
    ``b0`` moved a fraction ``t`` towards ``b1``'s, at load factor ``lam0 + t dlam``.  Load
    continuation is ``b0 = b1``, ``(lam0, dlam) = (0, 1)``; `continue_between` is
    ``(1, 0)``.  One residual for both, so they share their compiled steps per rod size."""
    rod, b0, b1, lam0, dlam, scales = args
    return residual(u, (rod, _blend(b0, b1, t), lam0 + t * dlam, scales))


def _load_args(rod, boundary, scales):
    """`_rod_residual`'s arguments for continuation in the load factor."""
    return (rod, boundary, boundary, jnp.asarray(0.0), jnp.asarray(1.0), scales)


@dataclasses.dataclass(frozen=True)
class LoadPath:
    """A rod's equilibrium path in the load factor, with per-point observables (SI).

    Attributes:
        path: the underlying `Path` (scaled unknowns).
        X: (n, N+1, 3, 3) states; ``lam`` (n,) load factors; ``tip`` (n, 3) last-node ``d0*``;
        kappa0 (n,) clamp curvature; ``hourglass`` (n,) `hourglass_indicator`;
        eigenvalues (n, k) lowest eigenvalues of the scaled tangent; ``stable`` (n,).
    """

    path: Path
    X: np.ndarray
    lam: np.ndarray
    tip: np.ndarray
    kappa0: np.ndarray
    hourglass: np.ndarray
    eigenvalues: np.ndarray
    stable: np.ndarray
    boundary: Boundary
    scales: object

    @property
    def limit_points(self):
        return [p.lam for p in self.path.folds]

    def state(self, u, lam):
        return to_state(self.boundary, self.scales, jnp.asarray(u), lam)


def continue_load(rod: Rod, boundary: Boundary, *, lam_stop, X0=None, lam0=0.0, ds=0.02,
                  ds_max=0.1, lam_scale=None, **kwargs) -> LoadPath:
    """Pseudo-arclength continuation of a rod's equilibria in the load factor.

    Arguments:
        rod, boundary: the problem (loads and prescribed values scale with the factor).
        lam_stop: load factor to stop at.
        X0: an equilibrium at `lam0` (default the reference, an equilibrium at 0).
        lam_scale: scale of the load factor in the arclength (default ``|lam_stop - lam0|``).
        **kwargs: passed to `pseudo_arclength` (``stop_at_first_fold``, ``max_points``...).
    """
    scales = default_scales(rod)
    X0 = rod.reference.nodes if X0 is None else jnp.asarray(X0, jnp.float64)
    lam_scale = abs(float(lam_stop) - float(lam0)) if lam_scale is None else float(lam_scale)

    u0 = _unknowns(boundary, scales, X0, lam0)
    path = pseudo_arclength(_rod_residual, u0, lam0, _load_args(rod, boundary, scales), lam_stop=lam_stop,
                            ds=ds, ds_max=ds_max,
                            lam_scale=lam_scale or 1.0, **kwargs)
    return _load_path(rod, boundary, scales, path, None)


def switch_branch(rod: Rod, boundary: Boundary, point: SpecialPoint, *, lam_stop, side=1.0,
                  ds=0.02, ds_max=0.1, lam_scale=None, **kwargs) -> LoadPath:
    """Leave a bifurcation of a load path along its null mode and follow the new branch.

    At a symmetric (pitchfork) bifurcation the branches cross there and the new branch's
    tangent is the null vector of the tangent stiffness with no load component; the first
    arclength step is taken along it.  A multiple zero eigenvalue (a symmetry of the
    problem, e.g. a rod that may buckle in any direction) leaves a family of branches:
    remove it with a constraint that picks one member (see `problems.twisted_rod`).

    Arguments:
        rod, boundary: the problem of the path the point was found on.
        point: a ``"bifurcation"`` `SpecialPoint` of that path (``LoadPath.path.bifurcations``).
        lam_stop: load factor to stop at.
        side: sign of the null mode for the first step (the two halves of a pitchfork).
        ds, ds_max, lam_scale, **kwargs: as in `continue_load`.

    Returns:
        the `LoadPath` of the new branch, starting at the bifurcation point.
    """
    if point.kind != "bifurcation":
        raise ValueError(f"point must be a bifurcation, got a {point.kind!r}")
    scales = default_scales(rod)
    u0 = jnp.asarray(point.u, jnp.float64)
    J = jax.jacfwd(_rod_residual)(u0, jnp.asarray(point.lam, jnp.float64), _load_args(rod, boundary, scales))
    w, V = jnp.linalg.eigh(0.5 * (J + J.T))
    mode = V[:, int(jnp.argmin(jnp.abs(w)))]
    lam_scale = abs(float(lam_stop) - point.lam) if lam_scale is None else float(lam_scale)
    t0 = jnp.concatenate([float(np.sign(side) or 1.0) * mode, jnp.zeros(1)])
    path = pseudo_arclength(_rod_residual, u0, point.lam, _load_args(rod, boundary, scales), lam_stop=lam_stop,
                            ds=ds, ds_max=ds_max, lam_scale=lam_scale or 1.0, tangent0=t0, **kwargs)
    return _load_path(rod, boundary, scales, path, None)


@eqx.filter_jit
def _path_states(rod, boundary, scales, u, lam):
    """States, ``kappa(0)`` and hour-glass indicator along a path (one compiled program)."""
    X = jax.vmap(lambda v, l: to_state(boundary, scales, v, l))(u, lam)
    return X, jax.vmap(lambda x: clamp_curvature(rod, x))(X), jax.vmap(hourglass_indicator)(X)


def _padded(a, size):
    """``a`` (m, ...) padded to ``size`` rows with copies of its last row."""
    a = np.asarray(a)
    return np.concatenate([a, np.repeat(a[-1:], size - a.shape[0], axis=0)]) if a.shape[0] else a


def _load_path(rod, boundary, scales, path, state_lam):
    """`LoadPath` of a `Path`; states at load factor ``state_lam`` (None: the path's own)."""
    lam = np.asarray(path.lam, float) if state_lam is None else np.full(path.lam.shape, float(state_lam))
    # padded to the next power of two, at least 128: paths of different lengths share a
    # few programs (one for the paths of up to 128 points)
    m = lam.shape[0]
    size = max(128, 1 << max(m - 1, 0).bit_length())
    X, k0, hg = (np.asarray(a)[:m] for a in _path_states(rod, boundary, scales, jnp.asarray(_padded(path.u, size)),
                                                          jnp.asarray(_padded(lam, size))))
    return LoadPath(path=path, X=X, lam=path.lam, tip=X[:, -1, 0], kappa0=k0, hourglass=hg,
                    eigenvalues=path.eigenvalues, stable=path.eigenvalues[:, 0] > 0,
                    boundary=boundary, scales=scales)


def _blend(b0: Boundary, b1: Boundary, s) -> Boundary:
    """``b0`` with its loads, moments and body force moved a fraction ``s`` towards ``b1``'s."""
    return eqx.tree_at(
        lambda b: (b.loads, b.moments, b.body_force), b0,
        (b0.loads + s * (b1.loads - b0.loads), b0.moments + s * (b1.moments - b0.moments),
         b0.body_force + s * (b1.body_force - b0.body_force)))


def continue_between(rod: Rod, start: Boundary, end: Boundary, *, X0, s_stop=1.0, ds=0.02,
                     ds_max=0.1, **kwargs) -> LoadPath:
    """Pseudo-arclength continuation from the loads of `start` to those of `end`.

    The loads, end moments and body force move along the straight segment
    ``(1 - s) start + s end``, ``s`` from 0 to `s_stop`; the prescribed components are
    those of `start` at load factor 1 (the two boundaries must prescribe the same
    components).  This is how a state on another branch is reached: load with a temporary
    moment, then take the moment away (`problems.curled_by_moment`).

    Arguments:
        X0: an equilibrium under `start`'s loads at load factor 1.
        **kwargs: passed to `pseudo_arclength`.

    Returns:
        a `LoadPath` whose ``lam`` is ``s`` and whose states carry `start`'s prescribed values.
    """
    if start.mask != end.mask or start.n_nodes != end.n_nodes:
        raise ValueError("continue_between: start and end must prescribe the same components")
    scales = default_scales(rod)
    X0 = jnp.asarray(X0, jnp.float64)
    u0 = _unknowns(start, scales, X0, 1.0)
    args = (rod, start, end, jnp.asarray(1.0), jnp.asarray(0.0), scales)
    path = pseudo_arclength(_rod_residual, u0, 0.0, args, lam_stop=s_stop,
                            ds=ds, ds_max=ds_max, lam_scale=1.0, **kwargs)
    return _load_path(rod, start, scales, path, 1.0)


def _parameter_residual(u, p, args):
    make_rod, boundary, lam, scales = args
    return residual(u, (make_rod(p), boundary, lam, scales))


def continue_parameter(make_rod: Callable, boundary: Boundary, *, p0, p_stop, X0, lam=1.0, ds=0.02,
                       ds_max=0.1, p_scale=None, **kwargs) -> LoadPath:
    """Pseudo-arclength continuation in a parameter of the rod (``k``, a material constant,
    the section...) at a fixed load factor ``lam``.

    Arguments:
        make_rod: ``p -> Rod``, traceable in ``p`` (e.g. ``lambda k: paper_rod(32, k=k)``);
            pass one function object for repeated calls -- it keys the compilation.
        p0, p_stop: the parameter's start and stop values; `X0` an equilibrium at ``p0``.
        p_scale: scale of ``p`` in the arclength (default ``|p_stop - p0|``).
        **kwargs: passed to `pseudo_arclength`.

    Returns:
        a `LoadPath` whose ``lam`` is the parameter; ``kappa0`` uses the rod at `p0`.
    """
    scales = default_scales(make_rod(p0))
    u0 = _unknowns(boundary, scales, jnp.asarray(X0, jnp.float64), lam)
    scale = abs(float(p_stop) - float(p0)) if p_scale is None else float(p_scale)
    kwargs.setdefault("direction", float(np.sign(float(p_stop) - float(p0)) or 1.0))
    path = pseudo_arclength(_parameter_residual, u0, float(p0), (make_rod, boundary, jnp.asarray(lam, jnp.float64), scales),
                            lam_stop=p_stop, ds=ds, ds_max=ds_max, lam_scale=scale or 1.0, **kwargs)
    return _load_path(make_rod(p0), boundary, scales, path, lam)


def _homotopy_residual(u, t, args):
    rod, boundary, lam, scales, r0 = args
    return residual(u, (rod, boundary, lam, scales)) - (1.0 - t) * r0


def continue_homotopy(rod: Rod, boundary: Boundary, X0, *, lam=1.0, ds=0.05, ds_max=0.5,
                      **kwargs) -> LoadPath:
    """Newton homotopy from a guess that is not an equilibrium: follow
    ``R(u) - (1 - t) R(u0) = 0`` from ``t = 0`` (where the guess ``u0`` solves it) to
    ``t = 1`` (an equilibrium) by pseudo-arclength, through folds in ``t`` where plain Newton
    from the guess would diverge.  The equilibrium reached is the one the homotopy path
    leads to, not necessarily the nearest: from a guess far from any equilibrium (an N = 32
    curled state restricted to N = 8) it found a different one, so check what it returns.

    Arguments:
        X0: the guess (N+1, 3, 3) at load factor `lam`.
        **kwargs: passed to `pseudo_arclength`.

    Returns:
        a `LoadPath` whose ``lam`` is ``t``; its last state is the equilibrium when
        ``path.completed``.
    """
    scales = default_scales(rod)
    lam = jnp.asarray(lam, jnp.float64)
    u0 = _unknowns(boundary, scales, jnp.asarray(X0, jnp.float64), lam)
    r0 = residual(u0, (rod, boundary, lam, scales))
    if not bool(jnp.all(jnp.isfinite(r0))):
        raise ValueError("continue_homotopy: the guess X0 has an element with J <= 0")
    path = pseudo_arclength(_homotopy_residual, u0, 0.0, (rod, boundary, lam, scales, r0), lam_stop=1.0,
                            ds=ds, ds_max=ds_max, lam_scale=1.0, **kwargs)
    return _load_path(rod, boundary, scales, path, lam)


# ------------------------------------------------------------------ stability


@eqx.filter_jit
def _path_omega2(rod, boundary, X, lam, n_modes):
    from ._vibration import natural_frequencies

    return jax.vmap(lambda x, l: natural_frequencies(rod, boundary, x, l).omega2[:n_modes])(X, lam)


def path_frequencies(rod: Rod, path: LoadPath, n_modes: int = 6) -> np.ndarray:
    """Lowest generalized eigenvalues ``w^2`` of ``K v = w^2 M v`` at every state of a
    `continue_load` path [1/s^2]: the tangent ``K`` (Hessian of the total potential) and the
    mass operator ``M`` (147) on the free components (`natural_frequencies`).

    ``M`` is positive definite, so by Sylvester's law of inertia a state has as many
    negative ``w^2`` as its tangent has negative eigenvalues: the stability verdict is the
    same, and ``sqrt(w^2)`` of a stable state is its lowest natural frequency [rad/s].

    Returns:
        (n_points, n_modes) ascending.
    """
    check_int_at_least("n_modes", n_modes, 1)
    n = min(int(n_modes), path.boundary.n_free)
    return np.asarray(_path_omega2(rod, path.boundary, jnp.asarray(path.X), jnp.asarray(path.lam), n))


@functools.cache
def _default_corrector():
    """The jitted corrector of `continue_load` with `pseudo_arclength`'s default settings."""
    defaults = inspect.signature(pseudo_arclength).parameters
    return _jitted(_Steps(_rod_residual, *(defaults[k].default for k in ("n_eigs", "max_newton", "tol"))))


def _scaled_tangent(rod, boundary, X, lam):
    """The scaled tangent ``dR/du`` (m, m) on the free components at ``(X, lam)``: the first
    m columns of the Jacobian that the arclength corrector keeps (`_Steps.correct` at fixed
    ``lam``, started at the state, with `pseudo_arclength`'s default settings), so that it
    shares the corrector `continue_load` compiled for the rod and boundary instead of a
    Jacobian program of its own (2.7 s to compile at N = 8)."""
    scales = default_scales(rod)
    u = np.asarray(_unknowns(boundary, scales, jnp.asarray(X, jnp.float64), lam))
    m = u.shape[0]
    y = np.concatenate([u, [float(lam)]])  # lam_scale = 1
    e_lam = np.zeros(m + 1)
    e_lam[m] = 1.0
    _, _, _, J = _default_corrector()(y, y, e_lam, np.asarray(0.0), _load_args(rod, boundary, scales), np.asarray(1.0))
    return np.asarray(J)[:, :m]


def planar_stability(rod: Rod, boundary: Boundary, X, lam, *, normal=(0.0, 1.0, 0.0), n_eigs=3):
    """Lowest eigenvalues of the scaled tangent, in-plane and out-of-plane counted apart.

    For a state symmetric about the plane with unit normal `normal` (``e2`` for the
    cantilever of Section 10), the tangent on the free dofs splits into an in-plane block
    (``d0*, d1*`` in the plane, ``d2*`` along the normal) and an out-of-plane block (the
    rest); each block's lowest eigenvalues and number of negative eigenvalues are returned.
    The boundary's local frames must be the global axes and `normal` a coordinate axis.

    Returns:
        ``{"in_plane": (k,), "out_of_plane": (k,), "unstable_in_plane": int,
        "unstable_out_of_plane": int}`` (numbers, not arrays).
    """
    nrm = np.asarray(normal, float)
    axis = int(np.argmax(np.abs(nrm)))
    if not np.allclose(np.abs(nrm), np.eye(3)[axis]):
        raise ValueError(f"normal must be a coordinate axis, got {normal!r}")
    frame = np.asarray(boundary.frame)
    if not np.array_equal(frame, np.broadcast_to(np.eye(3), frame.shape)):
        raise ValueError("planar_stability needs the global axes as the boundary's local frames")
    K = _scaled_tangent(rod, boundary, X, lam)
    K = 0.5 * (K + K.T)
    n = boundary.n_nodes
    comp = np.broadcast_to(np.arange(3), (n, 3, 3))
    director = np.broadcast_to(np.arange(3)[None, :, None], (n, 3, 3))
    # out of plane: d0*, d1* along the normal; d2* (the normal director) in the plane
    out = np.where(director == 2, comp != axis, comp == axis).reshape(-1)[np.asarray(boundary.free_index)]
    res = {}
    for name, sel in (("in_plane", ~out), ("out_of_plane", out)):
        w = np.linalg.eigvalsh(K[np.ix_(sel, sel)]) if sel.any() else np.zeros(0)
        coupling = np.abs(K[np.ix_(sel, ~sel)]).max() if sel.any() and (~sel).any() else 0.0
        res[name] = [float(v) for v in w[:n_eigs]]
        res[f"unstable_{name}"] = int(np.sum(w < 0))
        res[f"coupling_{name}"] = float(coupling)
    return res


def path_planar_stability(rod: Rod, path: LoadPath, *, normal=(0.0, 1.0, 0.0)) -> dict:
    """`planar_stability` at every state of a `continue_load` path.

    Returns:
        ``{"unstable_in_plane": (n,) int, "unstable_out_of_plane": (n,) int}``: the number
        of negative eigenvalues of each block (a planar state is stable in the plane when
        the first is 0, and in 3-D when both are).
    """
    counts = [planar_stability(rod, path.boundary, X, lam, normal=normal)
              for X, lam in zip(path.X, path.lam)]
    return {key: np.array([c[key] for c in counts]) for key in ("unstable_in_plane", "unstable_out_of_plane")}
