"""Static equilibrium: Newton with the exact tangent (``jax.jacfwd``), through optimistix.

`solve_equilibrium` runs the stepping object's load path (`LoadStepping`, `DirectSolve`) in
one jitted `lax.while_loop` (`step_load`): each increment is an `optimistix.root_find` with
`DenseNewton` or `BlockNewton` (or `optimistix.Newton` with the structured tangent) from a
tangent predictor, steps and predictor applied with their rotations exact
(`masked_retraction`) where there is no contact and no joint;
an increment whose Newton solve fails -- including one whose iterates reach ``J <= 0``, where
the residual is NaN by construction -- is cut in half and retried.  The state reached carries
the implicit-function derivative (`_at_equilibrium`), so `jax.grad` of anything computed
from the solution differentiates the equilibrium, not the iterations.

Inside the compiled solve the unknowns are all ``9 (N+1)`` components, the prescribed ones
pinned by identity rows of `masked_residual` under a traced mask: which components a
boundary prescribes is data, not the program's shape, so every boundary of a rod of N
elements shares one compilation (the free components' Newton iterates, tangent
eigenvalues and modes are those of the free-space `residual`).  `solve_equilibrium`
also pads the rod to its bucket of sizes (`pad_problem`: N = 1..8, 9..16, ... share a
program).
"""

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import lineax as lx
import numpy as np
import optimistix as optx
from jaxtyping import Array, Bool, Float

from .._boundary import Boundary
from .._contact import check_feasible, coupling_overflow, friction_lag, neighbour_overflow
from .._custom_types import Directors
from .._misc.exported import exported_call
from .._misc.options import warn_shorthand
from .._misc.validate import concrete, require_x64
from .._model.rod import Rod
from .._padding import pad_problem
from .._potential import min_jacobian
from .._solution import RESULTS, StaticSolution
from .._solver.block_tridiagonal import BlockTridiagonal, negative_parity
from .._solver.load_stepping import DirectSolve, LoadStepping, StepSettings, step_load
from .._solver.newton import BlockNewton, DenseNewton, newton_answer
from .._solver.spectrum import block_ldl, lowest_eigenpairs
from .._solver.tangent_check import TangentCheck, tangent_eigen_check
from .hessian import (
    coupled_dense_tangent,
    masked_pair_coupling,
    masked_probe_blocks,
    masked_tangent_blocks,
    requires_dense_tangent,
)
from .retraction import masked_retraction
from .scaling import (
    Scales,
    component_scale,
    default_scales,
    masked_residual,
    masked_state,
    masked_step_fraction,
    masked_unknowns,
)

N_EIGEN = 6
# Free unknowns above which the default solver assembles the tangent from element Hessians
# and solves it block-tridiagonally (O(N)) instead of a dense jacfwd + LU (O(N^2) + O(N^3));
# benchmarks/bench_newton.py and bench_scale.py measure where they cross.
STRUCTURED_THRESHOLD = 80
TANGENTS = ("dense", "structured", "hessian", "probes")
# The singular-tangent test compares |lambda_min| with singular_tol * |lambda_max|.  The ratio
# of a rod's physical lowest eigenvalue to its largest falls like 1/N^2 (the largest, a
# section mode of one element, grows like N in the scaled unknowns; the lowest, bending of
# the whole rod, falls like 1/N), while the zero modes of a singular tangent stay at
# round-off (measured 1e-17 ... 1.3e-14 relative at k = 0).  At N = 4096 the cantilever's
# lowest is 8.6e-12 relative -- below the default 1e-11 -- so the tolerance is scaled by
# (SINGULAR_TOL_N / N)^2 above SINGULAR_TOL_N elements.
SINGULAR_TOL_N = 64
# Free unknowns up to which the eigen-check of `TangentCheck(method="auto")` is dense (its
# O(n^3) cost stays below that of the solve it checks); above, it is the O(N) spectrum of
# the block-tridiagonal tangent (`_solver.spectrum`).
EIGEN_THRESHOLD = 200
# Free unknowns up to which the check of a problem with element-pair contact is dense (a
# dense eigh of 2000 unknowns is ~1 s here); above, the block tridiagonal plus the pairs'
# coupling: the inertia by Haynsworth, the lowest eigenpairs by shift-invert with Woodbury's
# solves (`lowest_eigenpairs(coupling=)`), O(N)
COUPLED_THRESHOLD = 2000


def default_solver(rtol=1e-10, atol=1e-10, boundary: Boundary | None = None, tangent: str = "dense"):
    """Newton's method with dimensionless tolerances suited to the scaled residual.

    ``tangent="dense"``: `DenseNewton`, the exact tangent materialised by forward mode and
    LU-factored, kept in its state for the stability check (same iterates as
    `optimistix.Newton`).  ``tangent="hessian"``: `BlockNewton`, the same exact tangent
    assembled from the element Hessians (`masked_tangent_blocks`) straight into 9 x 9 blocks
    and solved by block Thomas elimination, O(N), kept for the check; ``tangent="probes"``:
    `BlockNewton` with the blocks from 27 coloured probes (`masked_probe_blocks`).
    ``tangent="structured"``: `optimistix.Newton` with the tangent recovered block by block
    from 27 coloured Jacobian-vector products (`BlockTridiagonal`), O(N); needs the `boundary`.
    With contact on the `boundary`, every Newton step is shortened to keep the gaps positive
    (`masked_step_fraction`); without contact and joints, `DenseNewton` and `BlockNewton`
    apply each step with its rotations exact (`masked_retraction`: fewer iterations where
    sections rotate much, the same equilibria).
    """
    limit = masked_step_fraction if boundary is not None and boundary.contact is not None else None
    # the retraction bends a step off its straight segment, which contact's step limit
    # assumes, and it knows nothing of tied nodes
    update = masked_retraction if boundary is not None and boundary.contact is None and not boundary.ties else None
    pairs = boundary is not None and requires_dense_tangent(boundary)
    if pairs and tangent not in ("dense", "hessian"):
        raise ValueError(f"tangent={tangent!r} is block tridiagonal, and self-contact or contact between rods "
                         "couples distant nodes: use tangent='hessian' (with the pairs' coupling), 'dense' or 'auto'")
    if boundary is not None and boundary.ties and tangent != "dense":
        raise ValueError(f"tangent={tangent!r} assembles element blocks, and joints tie nodes that are not "
                         "neighbours: use tangent='dense' or 'auto'")
    if tangent == "dense":
        return DenseNewton(rtol=rtol, atol=atol, limit=limit, update=update)
    if tangent == "hessian":
        # element pairs in contact couple distant nodes: their Hessians enter by Woodbury
        return BlockNewton(rtol=rtol, atol=atol, blocks=masked_tangent_blocks, limit=limit,
                           coupling=masked_pair_coupling if pairs else None, update=update)
    if tangent == "probes":
        return BlockNewton(rtol=rtol, atol=atol, blocks=masked_probe_blocks, limit=limit, update=update)
    if tangent == "structured":
        if limit is not None:
            raise ValueError("tangent='structured' (optimistix.Newton) cannot limit its steps for contact: "
                             "use 'hessian', 'probes' or 'dense'")
        if boundary is None:
            raise ValueError("tangent='structured' needs the boundary (its free components)")
        return optx.Newton(rtol=rtol, atol=atol, linear_solver=BlockTridiagonal.for_boundary(boundary))
    raise ValueError(f"tangent must be one of {TANGENTS}, got {tangent!r}")


def choose_solver(boundary: Boundary, solver, tangent: str = "auto"):
    """The given `solver`, or the default Newton with the tangent path `tangent` selects
    (``"auto"``: element Hessians above `STRUCTURED_THRESHOLD` free unknowns, dense below)."""
    if tangent not in ("auto",) + TANGENTS:
        raise ValueError(f"tangent must be one of {('auto',) + TANGENTS}, got {tangent!r}")
    if solver is not None:
        if tangent != "auto":
            raise ValueError(f"tangent={tangent!r} chooses the default solver; it cannot apply to the solver given")
        return solver
    if tangent == "auto":
        # joints tie distant nodes: only the dense tangent is exact (`requires_dense_tangent`)
        tangent = "hessian" if boundary.n_free > STRUCTURED_THRESHOLD and not boundary.ties else "dense"
    return default_solver(boundary=boundary, tangent=tangent)


def _linear_solver(solver, boundary: Boundary):
    """The root finder's own linear solver (the block-tridiagonal one for `BlockNewton`,
    optimistix's default where it carries none), for the implicit derivative."""
    if requires_dense_tangent(boundary):  # element pairs couple distant nodes: a dense solve
        return lx.AutoLinearSolver(well_posed=None)
    if isinstance(solver, BlockNewton):
        return BlockTridiagonal.for_boundary(boundary)
    linear = getattr(solver, "linear_solver", None)
    return lx.AutoLinearSolver(well_posed=None) if linear is None else linear


def _is_none(x):
    return x is None


@eqx.filter_custom_jvp
def _at_equilibrium(u, args, *, linear_solver):
    """The identity on an equilibrium ``u`` of `masked_residual` at `args`, whose derivative is the
    implicit function theorem's ``du = -K^{-1} (dR/dargs) dargs`` (``K`` the tangent).

    The equilibrium does not depend on the Newton start, so ``u``'s own tangent is dropped.
    Reverse mode transposes this rule: one solve with ``K^T`` (= ``K``, a Hessian).
    """
    del args, linear_solver
    return u


@_at_equilibrium.def_jvp
def _at_equilibrium_jvp(primals, tangents, *, linear_solver):
    u, args = primals
    _, t_args = tangents
    no_tangent = jax.tree_util.tree_map(_is_none, t_args, is_leaf=_is_none)
    fixed, varied = eqx.partition(args, no_tangent, is_leaf=_is_none)
    _, dr = jax.jvp(lambda a: masked_residual(u, eqx.combine(a, fixed)), (varied,), (t_args,))
    K = lx.JacobianLinearOperator(masked_residual, u, args, tags=lx.symmetric_tag)
    du = -lx.linear_solve(K, dr, linear_solver).value
    return u, du


def _full_space_solver(solver, all_free: Boundary):
    """`solver` for `_solve`'s unknowns (every component): a `BlockTridiagonal` built for a
    boundary's free components is rebuilt for `all_free` (`Boundary.all_free` of it)."""
    linear = getattr(solver, "linear_solver", None)
    if isinstance(linear, BlockTridiagonal) and linear.free_index.shape[0] != all_free.start.size:
        full = BlockTridiagonal.for_boundary(all_free, probe_batch=linear.probe_batch)
        solver = eqx.tree_at(lambda s: s.linear_solver, solver, full)
    return solver


class SolveSettings(eqx.Module):
    """What `_solve` reads of the stepping and the check, as traced data: every stepping and
    check share one compiled program (the Newton iteration cap, static, does not)."""

    step: StepSettings
    check: Bool[Array, ""]
    singular_tol: Float[Array, ""]

    @classmethod
    def build(cls, stepping, check: TangentCheck | None) -> "SolveSettings":
        tol = TangentCheck().singular_tol if check is None else check.singular_tol
        return cls(stepping.settings(), np.asarray(check is not None), np.asarray(tol, np.float64))


def check_method(check: TangentCheck | None, n_free: int, dense_only: bool = False, pairs: bool = False) -> str:
    """``"dense"``, ``"structured"`` or ``"coupled"``: how `check` analyses the tangent of
    `n_free` free unknowns (``"auto"``: dense up to `EIGEN_THRESHOLD`, and with `dense_only`
    -- a tangent that is not block tridiagonal, `requires_dense_tangent` -- dense, except
    that element-pair contact alone (`pairs`) takes the coupled inertia above
    `COUPLED_THRESHOLD`)."""
    method = "auto" if check is None else check.method
    if method == "auto":
        if pairs and n_free > COUPLED_THRESHOLD:
            return "coupled"
        return "dense" if n_free <= EIGEN_THRESHOLD or dense_only else "structured"
    if dense_only and method == "structured":
        raise ValueError("TangentCheck(method='structured') needs a block-tridiagonal tangent, and self-contact "
                         "couples distant nodes: use method='dense' or 'auto'")
    if method == "coupled" and not pairs:
        raise ValueError("TangentCheck(method='coupled') is for element-pair contact (self-contact or contact "
                         "between rods) without joints: use 'dense', 'structured' or 'auto'")
    return method


def solve_arguments(rod: Rod, boundary: Boundary, solver, X0=None, scales: Scales | None = None, *,
                    stepping: LoadStepping | DirectSolve | None = None, check: TangentCheck | None = None):
    """`_solve`'s arguments after the two loads: ``(boundary, free, X0, scales, solver,
    max_newton, settings, check_method)``.  The boundary's prescribed components become the traced mask
    ``free``, so every boundary of a rod of N elements shares one compiled program per
    solver type (`solve_equilibrium` and `benchmarks/bench_compile.py` build them here)."""
    stepping = LoadStepping() if stepping is None else stepping
    X0 = rod.reference.nodes if X0 is None else X0
    scales = default_scales(rod) if scales is None else scales
    free = jnp.asarray(~boundary.fixed.reshape(-1))
    b_all = boundary.all_free()
    return (b_all, free, X0, scales, _full_space_solver(solver, b_all), stepping.max_newton,
            SolveSettings.build(stepping, check),
            check_method(check, boundary.n_free, requires_dense_tangent(boundary),
                         pairs=boundary.contact is not None and boundary.contact.pairs and not boundary.ties))


@eqx.filter_jit
def _solve(rod, boundary, free, load, load_start, X0, scales, solver, max_newton, settings: SolveSettings,
           check_method: str = "dense"):
    step = settings.step
    load = jnp.asarray(load, jnp.float64)
    load_sg, load_start = jax.lax.stop_gradient((load, load_start))
    # `continuation` is traced, so the direct solve (the paper's Newton from an elastica
    # guess) and load stepping share one compiled program: without continuation the path
    # starts at the target itself, and `step_load` makes exactly one attempt.
    # The unknowns are every component, the prescribed ones pinned by `masked_residual`'s
    # rows: the boundary's structure is data (`free`), not the program's shape.
    lam0 = jnp.where(step.continuation, load_start, load_sg)
    u0 = jax.lax.stop_gradient(masked_unknowns(boundary, scales, X0, lam0))

    # The load path is not differentiated (only the final solve below is), so its inputs
    # are cut from autodiff: this keeps jvp/vjp away from the iterations altogether.
    rod_c, boundary_c, scales_c, free_c = jax.lax.stop_gradient((rod, boundary, scales, free))
    # `DenseNewton` returns the tangent and residual at its last iterate: the check below
    # reads them instead of compiling a second tangent
    keeps_tangent = isinstance(solver, DenseNewton)
    keeps_blocks = isinstance(solver, BlockNewton)
    # BlockNewton with element pairs' coupling: blocks plus the nearest pairs (`pair_hessians`)
    coupled = keeps_blocks and solver.coupling is not None

    def attempt(u_pred, lam):
        lam = jax.lax.stop_gradient(lam)
        sol = optx.root_find(
            masked_residual, solver, u_pred, (rod_c, boundary_c, lam, scales_c, free_c),
            max_steps=max_newton, throw=False, adjoint=optx.RecursiveCheckpointAdjoint(),
        )
        X = masked_state(boundary_c, scales_c, free_c, sol.value, lam)
        # The residual is NaN exactly where J <= 0 or det Fbar <= 0, which `min_jacobian`
        # checks without a second residual evaluation in the compiled program.
        ok = (sol.result == optx.RESULTS.successful) & jnp.all(jnp.isfinite(sol.value))
        ok = ok & (min_jacobian(rod_c, X) > 0)
        n_it = sol.stats["num_steps"]
        if keeps_tangent:
            # the path goes on from optimistix.Newton's answer (the last step applied); the
            # check works at the iterate the tangent belongs to
            kept = (sol.state.tangent, sol.state.f, sol.value)
            # (the sign of det K = (-1)^(negative eigenvalues): stepping's stability guard)
            parity = (jnp.linalg.slogdet(sol.state.tangent)[0] < 0).astype(jnp.int32)
            return newton_answer(sol), ok, n_it, kept, parity
        if keeps_blocks:
            kept = (sol.state.blocks, sol.state.factor)
            return newton_answer(sol), ok, n_it, kept, negative_parity(sol.state.factor)
        return sol.value, ok, n_it, (), jnp.array(-1, jnp.int32)

    n_u = u0.shape[0]
    # the tangent of an accepted state comes from its Newton solve: a path already at its
    # load (load == load_start) still takes one (from X0, at the load)
    if keeps_tangent:
        kept0 = (jnp.zeros((n_u, n_u)), jnp.zeros(n_u), jnp.zeros(n_u))
    elif keeps_blocks:
        kept0 = jax.tree_util.tree_map(lambda a: jnp.zeros(a.shape, a.dtype),
                                       jax.eval_shape(solver.factor_at, u0, (rod_c, boundary_c, lam0, scales_c, free_c)))
    else:
        kept0 = ()

    def solve_kept(kept, r):
        # K^{-1} r with the tangent the last accepted Newton solve kept (dense, or its blocks' elimination)
        if keeps_tangent:
            return jnp.linalg.solve(kept[0], r)
        return kept[1].solve(r.reshape(kept[1].c.shape[0], 9, 1)).reshape(-1)

    def rate(kept, u, lam):
        # du/dlam = -K^{-1} dR/dlam with the tangent the last accepted Newton solve kept
        # (at its last iterate, as good as at u): the tangent predictor of the next increment
        _, dr = jax.jvp(lambda l: masked_residual(u, (rod_c, boundary_c, l, scales_c, free_c)), (lam,),
                        (jnp.ones_like(lam),))
        return -solve_kept(kept, dr)

    limit = move = None
    if boundary.contact is not None:
        limit = lambda u_from, u_to, lam: masked_step_fraction(u_from, u_to, (rod_c, boundary_c, lam, scales_c, free_c))
    update = getattr(solver, "update", None)
    if update is not None:  # the predictor moves as Newton's steps do
        move = lambda u_from, u_to, lam: update(u_from, u_to, (rod_c, boundary_c, lam, scales_c, free_c))

    def predictor_error(kept, u_from, u_pred, lam):
        # the first Newton correction at the predictor, by the last accepted state's tangent,
        # against the predictor's own step (only for a rotating predictor: an additive one's
        # error is mostly the stretch its rotations make, which Newton's first step removes)
        r = masked_residual(u_pred, (rod_c, boundary_c, lam, scales_c, free_c))
        du = solve_kept(kept, r)
        step_size = jnp.max(jnp.abs(u_pred - u_from), initial=0.0)
        return jnp.max(jnp.abs(du), initial=0.0) / jnp.maximum(step_size, jnp.finfo(step_size.dtype).tiny)

    path = step_load(attempt, u0, lam0, load_sg, step, kept0, rate if (keeps_tangent or keeps_blocks) else None,
                     limit, move, predictor_error if move is not None and (keeps_tangent or keeps_blocks) else None)
    loop_ok = path.reached
    # a failed direct solve reached no load at all
    lam_f = jnp.where(loop_ok, load, jax.lax.stop_gradient(jnp.where(step.continuation, path.lam, 0.0)))
    u = jax.lax.stop_gradient(path.u)
    args_c = (rod_c, boundary_c, jax.lax.stop_gradient(lam_f), scales_c, free_c)
    n_modes = min(N_EIGEN, u.shape[0])
    n_elements = boundary.start.shape[0] - 1
    singular_tol = settings.singular_tol * min(1.0, (SINGULAR_TOL_N / max(n_elements, 1)) ** 2)

    def checked(u):
        # Tangent and residual from one forward-mode pass; its eigen-decomposition gives the
        # stability report and a last Newton step with the pseudo-inverse (zero modes left
        # out), which brings the residual to round-off also where Newton converged only
        # linearly (a singular tangent, e.g. k = 0).
        if keeps_tangent:  # at the iterate before Newton's last step
            K, r0, base = path.kept
        elif coupled:
            # element-pair contact: the blocks and the pairs' coupling, assembled (a jacfwd of
            # the residual would evaluate every pair once per component)
            K = coupled_dense_tangent(solver.blocks(u, args_c), *solver.coupling(u, args_c))
            r0, base = masked_residual(u, args_c), u
        else:
            K, r0 = jax.jacfwd(lambda v: (masked_residual(v, args_c),) * 2, has_aux=True)(u)
            base = u
        w, v, zero, scale, step_, negative = tangent_eigen_check(K, r0, free_c, singular_tol)
        # (only on a completed path: a failed one returns the start of its failed increment)
        u = jnp.where(loop_ok & jnp.all(jnp.isfinite(step_)), base - step_, u)
        modes = _modes(v[:, :n_modes].T)
        w = w[:n_modes]
        if keeps_tangent:  # a failed first increment accepted no state, so has no tangent
            scale, w, modes = (jnp.where(path.steps > 0, a, jnp.nan) for a in (scale, w, modes))
            negative = jnp.where(path.steps > 0, negative, -1)
        return u, jnp.any(zero), scale, w, modes, negative

    def _modes(vecs):
        """Eigenvectors (k, 9 (N+1)) of the scaled tangent -> nodal increments (k, N+1, 3, 3)."""
        R = boundary_c.frames_at(args_c[2])
        s = component_scale(boundary_c, scales_c).reshape(boundary_c.start.shape)
        return jax.vmap(lambda vec: jnp.einsum("njab,nja->njb", R, vec.reshape(s.shape) * s))(vecs)

    def checked_structured(u):
        # The O(N) check: the tangent's 9 x 9 blocks from 27 coloured probes, its inertia
        # and lowest eigenpairs from block LDL^T factorisations (`lowest_eigenpairs`), and
        # the last Newton step by the unshifted factorisation (none where a zero mode makes
        # the tangent singular: the pseudo-inverse would need the whole null space).
        n_nodes = boundary_c.start.shape[0]
        if keeps_blocks:  # BlockNewton's tangent at the iterate before its last step
            blocks = path.kept[0]
        else:
            blocks = masked_probe_blocks(u, args_c)
            r0, base = masked_residual(u, args_c), u
        free_nb = free_c.reshape(n_nodes, 9)
        spec = lowest_eigenpairs(blocks, free_nb, n_modes)
        zero = jnp.abs(spec.values) <= singular_tol * spec.scale
        if not keeps_blocks:
            step_ = block_ldl(blocks, free_nb).solve(r0.reshape(n_nodes, 9, 1)).reshape(-1)
            ok = loop_ok & jnp.all(jnp.isfinite(step_)) & ~jnp.any(zero)
            u = jnp.where(ok, base - jnp.where(free_c, step_, 0.0), u)
        # (BlockNewton's answer is already that step from its kept tangent: u = base - diff)
        return u, jnp.any(zero), spec.scale, spec.values, _modes(spec.vectors.reshape(n_modes, -1)), spec.negative

    def unchecked(u):
        nan = jnp.full((n_modes,) + boundary.start.shape, jnp.nan)
        return u, jnp.array(False), jnp.array(jnp.nan), jnp.full((n_modes,), jnp.nan), nan, jnp.array(-1)

    def checked_coupled(u):
        # element-pair contact above COUPLED_THRESHOLD: the blocks plus the pairs' coupling,
        # the inertia by Haynsworth and the lowest eigenpairs by shift-invert subspace
        # iteration with Woodbury's solves (`lowest_eigenpairs(coupling=)`), O(N); BlockNewton's
        # answer is already its last step
        blocks = solver.blocks(u, args_c)
        coupling = solver.coupling(u, args_c)
        free_nb = free_c.reshape(boundary_c.start.shape[0], 9)
        spec = lowest_eigenpairs(blocks, free_nb, n_modes, coupling=coupling)
        zero = jnp.abs(spec.values) <= singular_tol * spec.scale
        return u, jnp.any(zero), spec.scale, spec.values, _modes(spec.vectors.reshape(n_modes, -1)), spec.negative

    # traced: a check is one program with the unchecked solve (the eigen-analysis compiles once)
    if check_method == "coupled" and not coupled:
        check_method = "dense"  # a dense or user-given solver: its tangent is checked densely
    check_fn = {"structured": checked_structured, "coupled": checked_coupled}.get(check_method, checked)
    u, singular, scale, min_eigs, modes, negative = jax.lax.cond(settings.check, check_fn, unchecked, u)

    # The state reached carries the implicit-function derivative: nothing of the load
    # stepping is differentiated, and the primal program holds no second Newton solve.
    args = (rod, boundary, lam_f, scales, free)
    u_f = _at_equilibrium(u, args, linear_solver=_linear_solver(solver, boundary))
    X = masked_state(boundary, scales, free, u_f, lam_f)
    r = masked_residual(u_f, args)
    res_norm = jnp.max(jnp.abs(r)) if r.size else jnp.array(0.0)
    finite = jnp.all(jnp.isfinite(X)) & jnp.isfinite(res_norm)

    # the swept broad phase may have missed pairs where it overflowed
    overflow = neighbour_overflow(rod_c, boundary_c.contact, jax.lax.stop_gradient(X))
    # a tangent that couples only the nearest element pairs (BlockNewton's coupling) misses
    # the stiffness of any further pair inside d_hat: its eigen-check cannot certify the
    # state, and a Newton that failed on it may have failed for that reason
    beyond = (coupling_overflow(rod_c, boundary_c.contact, jax.lax.stop_gradient(X)) if coupled
              else jnp.array(False))
    converged = loop_ok & finite & ~singular & ~overflow & ~(beyond & settings.check)
    # The state's own defects explain the outcome only where the load path was completed;
    # a failed path keeps its reason (its last state is the start of the failed increment,
    # whose tangent may be meaningless: from a residual that is NaN, jacfwd gives zeros).
    code = RESULTS.where(loop_ok & ~finite, RESULTS.nonfinite_state, path.code)
    code = RESULTS.where(loop_ok & singular, RESULTS.singular_tangent, code)
    code = RESULTS.where(beyond & (settings.check | ~loop_ok), RESULTS.coupling_overflow, code)
    code = RESULTS.where(overflow, RESULTS.neighbour_overflow, code)
    return StaticSolution(
        X=X,
        load_factor=lam_f,
        target=load,
        converged=converged,
        result=code,
        iterations=path.iterations,
        load_steps=path.steps,
        residual=res_norm,
        min_jacobian=jax.lax.stop_gradient(min_jacobian(rod, X)),
        min_eigenvalues=min_eigs,
        null_modes=modes,
        tangent_scale=scale,
        negative_eigenvalues=negative,
    )


def _on_bucket(rod: Rod, boundary: Boundary, X: Directors, scales: Scales | None, pad: bool):
    """The problem padded to the rod's size bucket (`padded_elements`; unchanged without
    `pad`), with the scales of the rod itself: ``(rod, boundary, X, scales)``."""
    scales = default_scales(rod) if scales is None else scales
    if pad:
        rod, X, boundary = pad_problem(rod, X, boundary)
    return rod, boundary, X, scales


def attach_equilibrium(rod: Rod, boundary: Boundary, X: Directors, load=1.0, *,
                       scales: Scales | None = None, tangent: str = "auto", pad: bool = True) -> Directors:
    """An equilibrium ``X`` (N+1, 3, 3) of `rod` under `boundary` at load factor `load`,
    returned as a differentiable function of the rod and the boundary.

    The value is ``X`` itself (for instance `solve_equilibrium`'s converged state, solved
    apart); its derivative is the implicit function theorem's, the same that
    `solve_equilibrium` carries (`_at_equilibrium`: one solve with the tangent).  A
    gradient program built on it holds no Newton solve and no load stepping -- `fit`'s
    ``prepare`` hook solves the equilibria with the shared compiled solve, and the
    observable attaches them here.  ``X`` must be converged: its derivative is otherwise
    that of a non-equilibrium.  `scales`, `tangent`, `pad` as in `solve_equilibrium`.
    """
    boundary.check(rod.reference)
    solver = choose_solver(boundary, None, tangent)
    n = rod.n_elements
    rod, boundary, X, scales = _on_bucket(rod, boundary, jnp.asarray(X, jnp.float64), scales, pad)
    b_all, free, X, scales, solver, *_ = solve_arguments(rod, boundary, solver, X, scales)
    lam = jnp.asarray(load, jnp.float64)
    u = jax.lax.stop_gradient(masked_unknowns(b_all, scales, X, lam))
    u_f = _at_equilibrium(u, (rod, b_all, lam, scales, free), linear_solver=_linear_solver(solver, b_all))
    return masked_state(b_all, scales, free, u_f, lam)[..., : n + 1, :, :]


_STEPPING_SHORTHAND = {"load_steps": "steps", "adaptive": "adaptive", "max_increments": "max_increments",
                       "min_increment": "min_increment", "max_newton": "max_newton"}
_CHECK_SHORTHAND = ("check_tangent", "singular_tol")


def _settings_from_shorthand(stepping, check, shorthand: dict):
    """``(stepping, check, singular_tol)`` from the legacy keywords of `solve_equilibrium`
    (``singular_tol``: the one for an ``"auto"`` check, None for the default)."""
    unknown = sorted(set(shorthand) - set(_STEPPING_SHORTHAND) - set(_CHECK_SHORTHAND) - {"continuation"})
    if unknown:
        raise TypeError(f"solve_equilibrium() got unexpected keyword argument(s) {unknown}")
    on_stepping = {k: v for k, v in shorthand.items() if k in _STEPPING_SHORTHAND or k == "continuation"}
    on_check = {k: v for k, v in shorthand.items() if k in _CHECK_SHORTHAND}
    tol = None
    if on_stepping:
        if stepping is not None:
            raise TypeError(f"solve_equilibrium(): give {sorted(on_stepping)} as fields of stepping=, not beside it")
        fields = {_STEPPING_SHORTHAND[k]: v for k, v in on_stepping.items() if k != "continuation"}
        if on_stepping.get("continuation", True):
            stepping = LoadStepping(**fields)
        else:  # no load path: only the Newton iteration cap applies
            stepping = DirectSolve(**{k: v for k, v in fields.items() if k == "max_newton"})
    if on_check:
        if not (isinstance(check, str) and check == "auto"):
            raise TypeError(f"solve_equilibrium(): give {sorted(on_check)} through check=, not beside it")
        tol = on_check.get("singular_tol")
        flag = on_check.get("check_tangent")
        if flag is not None:
            check = TangentCheck(**({} if tol is None else {"singular_tol": tol})) if flag else None
    if shorthand:
        new = ([f"stepping={stepping!r}"] if on_stepping else []) + (
            [f"check={check!r}" if not isinstance(check, str) else "check=TangentCheck(singular_tol=...)"]
            if on_check else [])
        warn_shorthand("solve_equilibrium", shorthand, ", ".join(new))
    return stepping, check, tol


def _resolve_check(check, n_free: int, singular_tol=None) -> TangentCheck | None:
    """The eigen-check to run: `check` itself, or for ``"auto"`` the default `TangentCheck`
    (dense or O(N) by the number of free unknowns: `check_method`)."""
    if isinstance(check, str):
        if check != "auto":
            raise ValueError(f"check must be a TangentCheck, None or 'auto', got {check!r}")
        return TangentCheck() if singular_tol is None else TangentCheck(singular_tol=singular_tol)
    if check is not None and not isinstance(check, TangentCheck):
        raise TypeError(f"check must be a TangentCheck, None or 'auto', got {type(check).__name__}")
    return check


def solve_equilibrium(
    rod: Rod,
    boundary: Boundary,
    *,
    load=1.0,
    X0: Directors | None = None,
    load_start=0.0,
    stepping: LoadStepping | DirectSolve | None = None,
    solver: optx.AbstractRootFinder | None = None,
    check: TangentCheck | None | str = "auto",
    scales: Scales | None = None,
    tangent: str = "auto",
    pad: bool = True,
    throw: bool = True,
    **shorthand,
) -> StaticSolution:
    """Solve for static equilibrium at load factor `load`.

    Arguments:
        rod: the rod model.
        boundary: boundary conditions and dead loads (`Boundary`), scaled by the load factor.
            Its prescribed components enter the compiled solve as data: every boundary of
            a rod of N elements shares one compilation.  Its `Contact` (obstacles,
            self-contact, contact between joined rods) is a barrier in the potential; every
            Newton step and predictor is then shortened to keep the gaps positive, and the
            start `X0` must be free of contact (a `ValueError` otherwise).  With friction
            the load is reached in `Contact.increments` quasi-static increments
            (`solve_load_history`; `DirectSolve`: one), with concrete loads only.
        load: target load factor (a JAX scalar is fine: one compilation serves all loads,
            and `jax.vmap` over it batches load cases).
        X0: initial state (N+1, 3, 3); defaults to the reference.  With `DirectSolve` it is
            the Newton starting guess at the full load (the paper's procedure with an
            elastica guess); with `LoadStepping` an equilibrium at `load_start`.
        load_start: load factor at which the load path starts from `X0`; 0 by default.
        stepping: how the load is reached: `LoadStepping()` (default: error-controlled
            increments, 25 Newton iterations each; it stops at a fold or bifurcation
            instead of stepping past it) or `DirectSolve()`.
        solver: an optimistix root finder; default (`default_solver`, rtol = atol = 1e-10)
            `DenseNewton` or `BlockNewton`, as `tangent` chooses.
        check: the eigen-check of the tangent at the state reached (`TangentCheck`: lowest
            eigenvalues and modes, a singular tangent reported as
            `RESULTS.singular_tangent` instead of returning an arbitrary state, the number of
            negative eigenvalues); ``None`` skips it; ``"auto"`` (default): `TangentCheck()`,
            dense up to `EIGEN_THRESHOLD` free unknowns, O(N) above.
        scales: scales of unknowns and residual (default: rod length, ``E* V_rod``).
        tangent: how the default solver forms and solves the exact tangent: ``"dense"``
            (jacfwd + LU), ``"hessian"`` (element Hessians + block-tridiagonal, O(N):
            `BlockNewton`), ``"probes"`` (`BlockNewton` with the blocks from coloured
            probes), ``"structured"`` (coloured probes + block-tridiagonal, O(N)), or
            ``"auto"``: element Hessians above `STRUCTURED_THRESHOLD` free unknowns, dense
            below (a singular tangent, e.g. at k = 0, needs the dense pseudo-inverse
            step).  All reach the same equilibria; all but ``"structured"`` (whose
            steps are additive) take the same Newton iterates to round-off (without
            contact and joints each step is applied with its rotations exact:
            `masked_retraction`).  Only with the default `solver`.
        pad: solve the rod as one of `padded_elements(N)` elements (8, then multiples
            of 8; the extra elements carry no energy, the extra nodes are held), so that
            rods of N = 1..8, 9..16, ... share one compiled program (compiling takes
            seconds, a solve milliseconds).  The solution is that of the rod itself, to
            round-off; ``False`` compiles for N itself (faster runs of many solves of a
            rod far below its bucket's size: a dense Newton iteration costs O(N^2)).
        throw: raise if the solve did not converge; use ``throw=False`` under `vmap`.
        **shorthand: the keywords of earlier releases (``load_steps``, ``adaptive``,
            ``continuation``, ``max_newton``, ``max_increments``, ``min_increment``,
            ``check_tangent``, ``singular_tol``), kept for one release
            (`DeprecationWarning`).

    Returns:
        A `StaticSolution` (``X``, load factor reached, converged flag, result code,
        iterations, residual, lowest eigenvalues and their modes).
    """
    require_x64()
    boundary.check(rod.reference)
    stepping, check, singular_tol = _settings_from_shorthand(stepping, check, shorthand)
    stepping = LoadStepping() if stepping is None else stepping
    if not isinstance(stepping, (LoadStepping, DirectSolve)):
        raise TypeError(f"stepping must be a LoadStepping or a DirectSolve, got {type(stepping).__name__}")
    if boundary.n_free == 0:
        raise ValueError("the boundary prescribes every component: nothing to solve")
    X0 = rod.reference.nodes if X0 is None else jnp.asarray(X0, jnp.float64)
    if X0.shape != rod.reference.nodes.shape:
        raise ValueError(f"X0 must have shape {tuple(rod.reference.nodes.shape)}, got {tuple(X0.shape)}")
    check_feasible(rod, boundary.contact, X0, "the start state X0")
    contact = boundary.contact
    if contact is not None and contact.has_friction and contact.lag is None:
        sol, _ = frictional_path(rod, boundary, load, X0, load_start,
                                 dict(stepping=stepping, solver=solver, check=check, scales=scales, tangent=tangent))
        if throw:
            sol = eqx.tree_at(lambda s: s.X, sol, sol.result.error_if(sol.X, ~sol.converged))
        return sol
    solver = choose_solver(boundary, solver, tangent)
    check = _resolve_check(check, boundary.n_free, singular_tol)
    n = rod.n_elements
    rod, boundary, X0, scales = _on_bucket(rod, boundary, X0, scales, pad)
    m = rod.n_elements
    b_all, free, X0, scales, solver, max_newton, settings, method = solve_arguments(
        rod, boundary, solver, X0, scales, stepping=stepping, check=check)
    load = jnp.asarray(load, jnp.float64)  # an array, so new loads reuse the compilation
    load_start = jnp.asarray(load_start, jnp.float64)
    # a new process loads the traced program instead of tracing it (`exported_call`)
    sol = exported_call(_solve, (rod, b_all, free, load, load_start, X0, scales, solver, max_newton, settings,
                                 method))
    if m != n:  # the rod's own nodes
        sol = eqx.tree_at(lambda s: (s.X, s.null_modes), sol,
                          (sol.X[..., : n + 1, :, :], sol.null_modes[..., : n + 1, :, :]))
    # the lowest eigenpairs are those of the free components (the tangent's order)
    k = min(N_EIGEN, boundary.n_free)
    if k < sol.min_eigenvalues.shape[-1]:
        sol = eqx.tree_at(lambda s: (s.min_eigenvalues, s.null_modes), sol,
                          (sol.min_eigenvalues[..., :k], sol.null_modes[..., :k, :, :, :]))
    if throw:
        X = sol.result.error_if(sol.X, ~sol.converged)
        sol = eqx.tree_at(lambda s: s.X, sol, X)
    return sol


def solve_load_history(rod: Rod, history, *, X0: Directors | None = None, max_newton: int = 50,
                       **options) -> list[StaticSolution]:
    """Solve a quasi-static load history with friction: each entry an increment.

    Friction makes an equilibrium depend on the path, so a frictional problem is solved
    along a history of boundaries (loads, prescribed motions, gravity), each increment
    from the state the previous one reached with its friction lagged from there
    (`friction_lag`: slips measured from that state, in its contact frames; the normal
    forces are the barrier's at each iterate), by Newton (`DirectSolve`), then re-solved
    `Contact.lag_iterations` times with the contact frames of its own solution.
    A held contact creeps by less than ``eps_d`` per increment (`Contact`).  Without
    friction each entry is simply an equilibrium solved from the previous one.

    Arguments:
        rod: the rod model.
        history: a sequence of `Boundary` (at load factor 1) or ``(Boundary, load)``
            pairs, of one structure (the same prescribed components and `Contact`).
        X0: the state the history starts from (default the reference); free of contact.
        max_newton: Newton iterations allowed per solve.
        **options: ``solver``, ``check``, ``scales``, ``tangent`` of `solve_equilibrium`
            (``check`` applies without friction only: friction's tangent is unsymmetric,
            so a frictional increment has no eigen-check, and its `min_eigenvalues` are NaN).

    Returns:
        The `StaticSolution` of every increment solved, in order, up to and including the
        first that found no equilibrium (``converged`` False: e.g. a rope that friction can
        no longer hold slides off), which ends the history.
    """
    unknown = set(options) - {"solver", "check", "scales", "tangent"}
    if unknown:
        raise TypeError(f"solve_load_history got unexpected options {sorted(unknown)}")
    entries = [(h, 1.0) if isinstance(h, Boundary) else tuple(h) for h in history]
    if not entries:
        raise ValueError("history must hold at least one Boundary")
    X = rod.reference.nodes if X0 is None else jnp.asarray(X0, jnp.float64)
    out = []
    frictional_options = dict(options, check=None)
    for boundary, lam in entries:
        if not isinstance(boundary, Boundary):
            raise TypeError(f"history entries must be a Boundary or (Boundary, load), got {type(boundary).__name__}")
        contact = boundary.contact
        frictional = contact is not None and contact.has_friction
        lag = friction_lag(rod, contact, X) if frictional else None
        # friction's tangent is unsymmetric (no potential is at a minimum): no eigen-check
        increment_options = frictional_options if frictional else options
        iterations, start = 0, X
        for _ in range((contact.lag_iterations if frictional else 0) + 1):
            b = boundary.with_contact(dataclasses.replace(contact, lag=lag)) if frictional else boundary
            sol = solve_equilibrium(rod, b, load=lam, X0=start, stepping=DirectSolve(max_newton),
                                    pad=False, throw=False, **increment_options)
            iterations += int(sol.iterations)
            if not bool(sol.converged):
                break
            start = sol.X
            if frictional:
                lag = friction_lag(rod, contact, X, sol.X)
        out.append(eqx.tree_at(lambda s: s.iterations, sol, jnp.asarray(iterations, sol.iterations.dtype)))
        if not bool(sol.converged):
            break
        X = sol.X
    return out


def frictional_path(rod: Rod, boundary: Boundary, load, X0, load_start, options: dict):
    """`solve_equilibrium` with friction: `Contact.increments` equal increments of the load
    factor from `load_start` to `load` (`solve_load_history`).

    Returns:
        ``(solution, start)``: the last increment's `StaticSolution` with the iterations
        and increments of the whole path (failed: the state and load factor last held), and
        the state its increment started from (from which `contact_report` measures the
        obstacles' friction)."""
    lam0, lam1 = concrete(load_start), concrete(load)
    if lam0 is None or lam1 is None:
        raise ValueError("with friction the load path is solved increment by increment: load and load_start "
                         "must be concrete numbers (not traced, e.g. under jax.vmap)")
    lam0, lam1 = float(lam0), float(lam1)
    n = boundary.contact.increments
    if isinstance(options.get("stepping"), DirectSolve):  # the paper's procedure: one increment
        n = 1
    options = {k: v for k, v in options.items() if k != "stepping"}
    loads = lam0 + (lam1 - lam0) * np.arange(1, n + 1) / n
    path = solve_load_history(rod, [(boundary, lam) for lam in loads], X0=X0, **options)
    sol = path[-1]
    held = sum(bool(p.converged) for p in path)
    # a failed increment returns the state it started from: the load factor held there
    reached = loads[held - 1] if held else lam0
    sol = eqx.tree_at(lambda s: (s.target, s.load_factor, s.iterations, s.load_steps), sol,
                      (jnp.asarray(lam1), jnp.asarray(reached, sol.load_factor.dtype),
                       jnp.asarray(sum(int(p.iterations) for p in path), sol.iterations.dtype),
                       jnp.asarray(held, sol.load_steps.dtype)))
    return sol, (path[-2].X if len(path) > 1 else X0)
