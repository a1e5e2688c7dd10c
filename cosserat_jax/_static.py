"""Static equilibrium: Newton with the exact tangent (``jax.jacfwd``), through optimistix.

Equilibrium is stationarity of the total potential ``Pi(X) = E(X) - lam * W_ext(X)`` over the
free components (dead loads are conservative, so the tangent is the Hessian of ``Pi``).  The
unknowns are scaled (``d0*`` by the rod length, ``d1*, d2*`` as they are) and the residual is
the gradient of ``Pi / (E* V_rod)``, so tolerances are dimensionless.

`solve_equilibrium` runs adaptive load stepping in a single jitted `lax.while_loop`: each
increment is an `optimistix.root_find` with `DenseNewton` (or `optimistix.Newton` with the
structured tangent) from a secant predictor; an
increment whose Newton solve fails -- including one whose iterates reach ``J <= 0``, where
the residual is NaN by construction -- is cut in half and retried.  The state reached
carries the implicit-function derivative (`_at_equilibrium`), so `jax.grad` of anything
computed from the solution differentiates the equilibrium, not the iterations.

Inside the compiled solve the unknowns are all ``9 (N+1)`` components, the prescribed ones
pinned by identity rows of `masked_residual` under a traced mask: which components a
boundary prescribes is data, not the program's shape, so every boundary of a rod of N
elements shares one compilation (the free components' Newton iterates, tangent
eigenvalues and modes are those of the free-space `residual`).  `solve_equilibrium`
also pads the rod to its bucket of sizes (`_padding`: N = 1..8, 9..16, ... share a
program).
"""

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import lineax as lx
import optimistix as optx

from ._banded import BlockTridiagonal
from ._boundary import Boundary, moment_work
from ._custom_types import Directors
from ._energy import Rod, element_energies
from ._kinematics import element_directors, rod_kinematics
from ._newton import DenseNewton, newton_answer
from ._padding import pad_problem
from ._solution import RESULTS, StaticSolution
from ._validate import require_x64

N_EIGEN = 6
# Free unknowns above which `solve_equilibrium` assembles the tangent by coloured probes and
# solves it block-tridiagonally (O(N)) instead of a dense jacfwd + LU (O(N^2) + O(N^3)).
# benchmarks/bench_newton.py measured the two equal at N = 8 (74 unknowns, 0.75 ms per
# iteration) and the structured one 10x faster at N = 32, 90x at N = 128.
STRUCTURED_THRESHOLD = 80
# Free unknowns up to which the dense eigen-check of the tangent is on by default (its
# O(n^3) cost stays below that of the solve it checks: ~50 ms at N = 64).
EIGEN_THRESHOLD = 600


def gravity_work(rod: Rod, X: Directors, g) -> jax.Array:
    """Work of a uniform body force ``g`` per unit mass: ``sum_e m sum_i y^{0i} g . d_i`` [J].

    With ``b*`` uniform, (B.2) gives ``m B^i = m y^{0i} b*`` (``y^{00} = 1``).
    """
    d = element_directors(X, rod.reference.elements.length)
    return jnp.einsum("n,ni,nik,k->", rod.mass, rod.inertia[:, 0, :], d, g)


def external_work(rod: Rod, boundary: Boundary, X: Directors, lam) -> jax.Array:
    """Work of the dead loads, end moments and body force at load factor ``lam`` [J]."""
    return lam * (jnp.sum(boundary.loads * X) + gravity_work(rod, X, boundary.body_force)
                  + moment_work(rod.reference.nodes, boundary.moments, X))


def total_potential(rod: Rod, boundary: Boundary, X: Directors, lam) -> jax.Array:
    """``Pi = E(X) - W_ext(X)`` [J]; ``+inf`` when an element has ``J <= 0``."""
    return jnp.sum(element_energies(rod, X)) - external_work(rod, boundary, X, lam)


class Scales(eqx.Module):
    """Scales of the unknowns (``d0*`` / length) and of the potential (energy)."""

    length: jax.Array
    energy: jax.Array


def default_scales(rod: Rod) -> Scales:
    el = rod.reference.elements
    return Scales(
        length=rod.reference.total_length,
        energy=rod.material.young * jnp.sum(el.dhalf * el.volume),
    )


def _component_scale(boundary: Boundary, scales: Scales):
    """Scale of every component: ``d0*`` by the rod length, ``d1*, d2*`` as they are."""
    return jnp.ones(boundary.start.shape).at[:, 0, :].set(scales.length).reshape(-1)


def _unknown_scale(boundary: Boundary, scales: Scales):
    return _component_scale(boundary, scales)[boundary.free_index]


def to_state(boundary: Boundary, scales: Scales, u, lam) -> Directors:
    """Scaled free unknowns -> nodal directors."""
    return boundary.full(u * _unknown_scale(boundary, scales), lam)


def to_unknowns(boundary: Boundary, scales: Scales, X, lam):
    """Nodal directors -> scaled free unknowns."""
    return boundary.reduce(X, lam) / _unknown_scale(boundary, scales)


def _scaled_potential(u, args):
    rod, boundary, lam, scales = args
    X = to_state(boundary, scales, u, lam)
    return total_potential(rod, boundary, X, lam) / scales.energy


def residual(u, args):
    """Scaled residual: gradient of ``Pi / E_scale`` w.r.t. the scaled free unknowns.

    NaN wherever an element has ``J <= 0`` (infinite energy), so Newton rejects such states.
    """
    val, g = jax.value_and_grad(_scaled_potential)(u, args)
    return jnp.where(jnp.isfinite(val), g, jnp.nan)


def tangent(u, args):
    """Exact tangent ``d residual / d u`` by forward-mode autodiff (``jax.jacfwd``)."""
    return jax.jacfwd(residual)(u, args)


def min_jacobian(rod: Rod, X: Directors) -> jax.Array:
    """Smallest of ``J`` and ``det Fbar`` over the elements (inert padding elements of
    `_padding`, ``D^{1/2} V = 0``, left out)."""
    kin = rod_kinematics(X, rod.reference)
    real = ~rod.reference.elements.inert
    return jnp.minimum(jnp.min(jnp.where(real, kin.J, jnp.inf)), jnp.min(jnp.where(real, kin.Jbar, jnp.inf)))


def default_solver(rtol=1e-10, atol=1e-10, boundary: Boundary | None = None, tangent: str = "dense"):
    """Newton's method with dimensionless tolerances suited to the scaled residual.

    ``tangent="dense"``: `DenseNewton`, the exact tangent materialised by forward mode and
    LU-factored, kept in its state for the stability check (same iterates as
    `optimistix.Newton`).  ``tangent="structured"``: `optimistix.Newton` with the same exact tangent
    recovered block by block from 27 coloured Jacobian-vector products and solved by block
    Thomas elimination (`BlockTridiagonal`), O(N); needs the `boundary`.
    """
    if tangent == "dense":
        return DenseNewton(rtol=rtol, atol=atol)
    if tangent == "structured":
        if boundary is None:
            raise ValueError("tangent='structured' needs the boundary (its free components)")
        return optx.Newton(rtol=rtol, atol=atol, linear_solver=BlockTridiagonal.for_boundary(boundary))
    raise ValueError(f"tangent must be 'dense' or 'structured', got {tangent!r}")


def choose_solver(boundary: Boundary, solver, tangent: str = "auto"):
    """The given `solver`, or the default Newton with the tangent path `tangent` selects
    (``"auto"``: structured above `STRUCTURED_THRESHOLD` free unknowns)."""
    if tangent not in ("auto", "dense", "structured"):
        raise ValueError(f"tangent must be 'auto', 'dense' or 'structured', got {tangent!r}")
    if solver is not None:
        return solver
    if tangent == "auto":
        tangent = "structured" if boundary.n_free > STRUCTURED_THRESHOLD else "dense"
    return default_solver(boundary=boundary, tangent=tangent)


def _linear_solver(solver):
    """The root finder's own linear solver (optimistix's default where it carries none)."""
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


def _all_free(boundary: Boundary) -> Boundary:
    """The `boundary` with every component free: the arrays `_solve` reads, under a pytree
    structure shared by every boundary of the rod (the prescribed components travel as a
    traced mask instead), so that one compiled program serves them all."""
    size = boundary.start.size
    return dataclasses.replace(boundary, mask=(False,) * size, free_index=jnp.arange(size))


def _full_space_solver(solver, all_free: Boundary):
    """`solver` for `_solve`'s unknowns (every component): a `BlockTridiagonal` built for a
    boundary's free components is rebuilt for `all_free` (`_all_free` of it)."""
    linear = getattr(solver, "linear_solver", None)
    if isinstance(linear, BlockTridiagonal) and linear.free_index.shape[0] != all_free.start.size:
        full = BlockTridiagonal.for_boundary(all_free, probe_batch=linear.probe_batch)
        solver = eqx.tree_at(lambda s: s.linear_solver, solver, full)
    return solver


def _masked_state(boundary: Boundary, scales: Scales, free, u, lam) -> Directors:
    """`to_state` over every component: ``u`` (all components, scaled) where `free`, the
    prescribed values elsewhere (so those entries of ``u`` never reach the energy)."""
    local = jnp.where(free, u * _component_scale(boundary, scales), boundary.prescribed_at(lam).reshape(-1))
    local = local.reshape(boundary.start.shape)
    return jnp.einsum("njab,nja->njb", boundary.frames_at(lam), local)


def _masked_unknowns(boundary: Boundary, scales: Scales, X, lam):
    """`to_unknowns` over every component (the inverse of `_masked_state` on free entries)."""
    local = jnp.einsum("njab,njb->nja", boundary.frames_at(lam), X).reshape(-1)
    return local / _component_scale(boundary, scales)


def _masked_potential(u, args):
    rod, boundary, lam, scales, free = args
    X = _masked_state(boundary, scales, free, u, lam)
    return total_potential(rod, boundary, X, lam) / scales.energy


def masked_residual(u, args):
    """`residual` over every component, for a boundary given as a traced mask.

    ``args = (rod, all-free boundary, lam, scales, free)``: rows of free components are the
    scaled gradient of ``Pi``; a prescribed component ``i`` has the row ``u_i - p_i`` (its
    prescribed value, scaled), so its tangent row is the identity and its column is zero in
    the free rows.  Newton's iterates on the free components are those of `residual`.
    NaN where an element has ``J <= 0``.
    """
    rod, boundary, lam, scales, free = args
    val, g = jax.value_and_grad(_masked_potential)(u, args)
    r = jnp.where(free, g, u - boundary.prescribed_at(lam).reshape(-1) / _component_scale(boundary, scales))
    return jnp.where(jnp.isfinite(val), r, jnp.nan)


def solve_settings(max_newton=25, check_tangent=True, load_steps=10, max_increments=400, min_increment=1e-7,
                   singular_tol=1e-11, adaptive=True, continuation=True):
    """`_solve`'s settings as ``(cfg, dyn)``: ``cfg`` changes the compiled program (Newton's
    iteration cap), ``dyn`` is traced data shared by one compilation."""
    cfg = (max_newton,)
    dyn = (jnp.asarray(load_steps, jnp.float64), jnp.asarray(max_increments),
           jnp.asarray(min_increment, jnp.float64), jnp.asarray(singular_tol, jnp.float64),
           jnp.asarray(bool(adaptive)), jnp.asarray(bool(continuation)), jnp.asarray(bool(check_tangent)))
    return cfg, dyn


def solve_arguments(rod: Rod, boundary: Boundary, solver, X0=None, scales: Scales | None = None,
                    *, check_tangent=True, **settings):
    """`_solve`'s positional arguments after the two loads: ``(boundary, free, X0, scales,
    solver, cfg, dyn)``.  The boundary's prescribed components become the traced mask
    ``free``, so every boundary of a rod of N elements shares one compiled program per
    solver type (`solve_equilibrium` and `benchmarks/bench_compile.py` build them here)."""
    X0 = rod.reference.nodes if X0 is None else X0
    scales = default_scales(rod) if scales is None else scales
    free = jnp.asarray(~boundary.fixed.reshape(-1))
    cfg, dyn = solve_settings(check_tangent=check_tangent, **settings)
    b_all = _all_free(boundary)
    return (b_all, free, X0, scales, _full_space_solver(solver, b_all), cfg, dyn)


def _check_tangent(K, r0, free, singular_tol):
    """Eigen-analysis of the full-space tangent ``K`` at the state reached, residual ``r0``.

    A prescribed component's row and column are the identity's; its diagonal entry is
    raised above the spectrum of the free block (Gershgorin), so the eigenvalues of the free
    block come first, in ascending order, exactly as the free-space tangent's.

    Returns ``(w, v, zero, scale, step)``: eigenpairs, which of the free block's eigenvalues
    count as zero (``|w| <= singular_tol * scale``, ``scale`` the largest
    ``|w|`` of the free block), and the pseudo-inverse Newton step (zero modes left out).
    """
    Ks = 0.5 * (K + K.T)
    fixed = ~free
    top = 1.0 + 2.0 * jnp.max(jnp.where(free, jnp.sum(jnp.abs(Ks), axis=1), 0.0))
    Ks = Ks + jnp.diag(jnp.where(fixed, top - 1.0, 0.0))
    w, v = jnp.linalg.eigh(Ks)  # ascending: the free block's eigenvalues, then `top`s
    n_free = jnp.sum(free)
    in_block = jnp.arange(w.shape[0]) < n_free
    scale = jnp.maximum(jnp.abs(w[0]), jnp.abs(w[jnp.maximum(n_free - 1, 0)]))
    zero = in_block & (jnp.abs(w) <= singular_tol * scale)
    step = v @ (jnp.where(zero, 0.0, 1.0 / jnp.where(zero, 1.0, w)) * (v.T @ r0))
    return w, v, zero, scale, step


@eqx.filter_jit
def _solve(rod, boundary, free, load, load_start, X0, scales, solver, cfg, dyn):
    (max_newton,) = cfg
    load_steps, max_increments, min_increment, singular_tol, adaptive, continuation, check_tangent = dyn
    load = jnp.asarray(load, jnp.float64)
    load_sg, load_start = jax.lax.stop_gradient((load, load_start))
    # `continuation` and `adaptive` are traced, so the direct solve (the paper's Newton from
    # an elastica guess) and load stepping share one compiled program: without continuation
    # the path starts at the target itself, and the loop below makes exactly one attempt.
    # The unknowns are every component, the prescribed ones pinned by `masked_residual`'s
    # rows: the boundary's structure is data (`free`), not the program's shape.
    lam0 = jnp.where(continuation, load_start, load_sg)
    u0 = jax.lax.stop_gradient(_masked_unknowns(boundary, scales, X0, lam0))

    # The load path is not differentiated (only the final solve below is), so its inputs
    # are cut from autodiff: this keeps jvp/vjp away from the iterations altogether.
    rod_c, boundary_c, scales_c, free_c = jax.lax.stop_gradient((rod, boundary, scales, free))
    # `DenseNewton` returns the tangent and residual at its last iterate: the check below
    # reads them instead of compiling a second tangent
    keeps_tangent = isinstance(solver, DenseNewton)

    def attempt(u_pred, lam):
        lam = jax.lax.stop_gradient(lam)
        sol = optx.root_find(
            masked_residual, solver, u_pred, (rod_c, boundary_c, lam, scales_c, free_c),
            max_steps=max_newton, throw=False, adjoint=optx.RecursiveCheckpointAdjoint(),
        )
        X = _masked_state(boundary_c, scales_c, free_c, sol.value, lam)
        # The residual is NaN exactly where J <= 0 or det Fbar <= 0, which `min_jacobian`
        # checks without a second residual evaluation in the compiled program.
        ok = (sol.result == optx.RESULTS.successful) & jnp.all(jnp.isfinite(sol.value))
        ok = ok & (min_jacobian(rod_c, X) > 0)
        if keeps_tangent:
            # the path goes on from optimistix.Newton's answer (the last step applied); the
            # check works at the iterate the tangent belongs to
            at = (sol.state.tangent, sol.state.f, sol.value)
            return newton_answer(sol), ok, sol.stats["num_steps"], at
        return sol.value, ok, sol.stats["num_steps"], ()

    dlam0 = (load_sg - lam0) / load_steps
    # carry: lam, dlam, u, u_prev, lam_prev, steps, iters, attempts, status, code, and
    # `DenseNewton`'s tangent and residual at its last iterate (u before the last step)
    def cond(c):
        return c[8] == 0

    def body(c):
        lam, dlam, u, u_prev, lam_prev, steps, iters, attempts, status, code, at = c
        lam_try = jnp.where(jnp.abs(load_sg - lam) <= jnp.abs(dlam), load_sg, lam + dlam)
        slope = jnp.where(steps > 0, (u - u_prev) / jnp.where(steps > 0, lam - lam_prev, 1.0), 0.0)
        u_pred = u + (lam_try - lam) * slope
        u_new, ok, n_it, at_new = attempt(u_pred, lam_try)
        iters = iters + n_it
        attempts = attempts + 1
        lam_n = jnp.where(ok, lam_try, lam)
        u_prev_n = jnp.where(ok, u, u_prev)
        lam_prev_n = jnp.where(ok, lam, lam_prev)
        u_n = jnp.where(ok, u_new, u)
        at_n = jax.tree_util.tree_map(lambda new, old: jnp.where(ok, new, old), at_new, at)
        steps = steps + ok.astype(steps.dtype)
        grow = jnp.where(n_it <= 4, 1.5, 1.0)
        dlam_n = jnp.where(ok, jnp.sign(dlam0) * jnp.minimum(jnp.abs(dlam * grow), jnp.abs(dlam0)),
                           0.5 * dlam)
        done = ok & (lam_try == load_sg)
        # (<=: a path of zero length, load == load_start, cannot shrink its increment)
        too_small = (~ok) & (jnp.abs(dlam_n) <= min_increment * jnp.abs(load_sg - lam0))
        fail_now = (~ok) & ~(adaptive & continuation)
        out_of_steps = attempts >= max_increments
        status_n = jnp.where(done, 1, jnp.where(fail_now | too_small | out_of_steps, 2, 0))
        code_n = RESULTS.where(
            done, RESULTS.successful,
            RESULTS.where(fail_now, RESULTS.not_adaptive,
                          RESULTS.where(too_small, RESULTS.load_step_failed,
                                        RESULTS.where(out_of_steps, RESULTS.max_load_steps, code))))
        return (lam_n, dlam_n, u_n, u_prev_n, lam_prev_n, steps, iters, attempts, status_n, code_n, at_n)

    zero_i = jnp.array(0)
    n_u = u0.shape[0]
    # the tangent of an accepted state comes from its Newton solve: a path already at its
    # load (load == load_start) still takes one (from X0, at the load)
    at0 = (jnp.zeros((n_u, n_u)), jnp.zeros(n_u), jnp.zeros(n_u)) if keeps_tangent else ()
    init = (lam0, dlam0, u0, u0, lam0, zero_i, zero_i, zero_i, jnp.array(0), RESULTS.successful, at0)
    lam, _, u, _, _, steps, iters, _, status, code, at = jax.lax.while_loop(cond, body, init)
    loop_ok = status == 1
    # a failed direct solve reached no load at all
    lam_f = jnp.where(loop_ok, load, jax.lax.stop_gradient(jnp.where(continuation, lam, 0.0)))
    u = jax.lax.stop_gradient(u)
    args_c = (rod_c, boundary_c, jax.lax.stop_gradient(lam_f), scales_c, free_c)
    n_modes = min(N_EIGEN, u.shape[0])

    def checked(u):
        # Tangent and residual from one forward-mode pass; its eigen-decomposition gives the
        # stability report and a last Newton step with the pseudo-inverse (zero modes left
        # out), which brings the residual to round-off also where Newton converged only
        # linearly (a singular tangent, e.g. k = 0).
        if keeps_tangent:  # at the iterate before Newton's last step
            K, r0, base = at
        else:
            K, r0 = jax.jacfwd(lambda v: (masked_residual(v, args_c),) * 2, has_aux=True)(u)
            base = u
        w, v, zero, scale, step = _check_tangent(K, r0, free_c, singular_tol)
        # (only on a completed path: a failed one returns the start of its failed increment)
        u = jnp.where(loop_ok & jnp.all(jnp.isfinite(step)), base - step, u)
        R = boundary_c.frames_at(args_c[2])
        s = _component_scale(boundary_c, scales_c).reshape(boundary_c.start.shape)
        modes = jax.vmap(lambda vec: jnp.einsum("njab,nja->njb", R, vec.reshape(s.shape) * s))(v[:, :n_modes].T)
        w = w[:n_modes]
        if keeps_tangent:  # a failed first increment accepted no state, so has no tangent
            scale, w, modes = (jnp.where(steps > 0, a, jnp.nan) for a in (scale, w, modes))
        return u, jnp.any(zero), scale, w, modes

    def unchecked(u):
        nan = jnp.full((n_modes,) + boundary.start.shape, jnp.nan)
        return u, jnp.array(False), jnp.array(jnp.nan), jnp.full((n_modes,), jnp.nan), nan

    # traced: a check is one program with the unchecked solve (the eigh compiles once)
    u, singular, scale, min_eigs, modes = jax.lax.cond(check_tangent, checked, unchecked, u)

    # The state reached carries the implicit-function derivative: nothing of the load
    # stepping is differentiated, and the primal program holds no second Newton solve.
    args = (rod, boundary, lam_f, scales, free)
    u_f = _at_equilibrium(u, args, linear_solver=_linear_solver(solver))
    X = _masked_state(boundary, scales, free, u_f, lam_f)
    r = masked_residual(u_f, args)
    res_norm = jnp.max(jnp.abs(r)) if r.size else jnp.array(0.0)
    finite = jnp.all(jnp.isfinite(X)) & jnp.isfinite(res_norm)

    converged = loop_ok & finite & ~singular
    # The state's own defects explain the outcome only where the load path was completed;
    # a failed path keeps its reason (its last state is the start of the failed increment,
    # whose tangent may be meaningless: from a residual that is NaN, jacfwd gives zeros).
    code = RESULTS.where(loop_ok & ~finite, RESULTS.nonfinite_state, code)
    code = RESULTS.where(loop_ok & singular, RESULTS.singular_tangent, code)
    return StaticSolution(
        X=X,
        load_factor=lam_f,
        target=load,
        converged=converged,
        result=code,
        iterations=iters,
        load_steps=steps,
        residual=res_norm,
        min_jacobian=jax.lax.stop_gradient(min_jacobian(rod, X)),
        min_eigenvalues=min_eigs,
        null_modes=modes,
        tangent_scale=scale,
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
    b_all, free, X, scales, solver, _, _ = solve_arguments(rod, boundary, solver, X, scales, check_tangent=False)
    lam = jnp.asarray(load, jnp.float64)
    u = jax.lax.stop_gradient(_masked_unknowns(b_all, scales, X, lam))
    u_f = _at_equilibrium(u, (rod, b_all, lam, scales, free), linear_solver=_linear_solver(solver))
    return _masked_state(b_all, scales, free, u_f, lam)[..., : n + 1, :, :]


def solve_equilibrium(
    rod: Rod,
    boundary: Boundary,
    *,
    load=1.0,
    X0: Directors | None = None,
    load_start=0.0,
    solver: optx.AbstractRootFinder | None = None,
    load_steps: int = 10,
    adaptive: bool = True,
    continuation: bool = True,
    max_newton: int = 25,
    max_increments: int = 400,
    min_increment: float = 1e-7,
    check_tangent: bool | None = None,
    singular_tol: float = 1e-11,
    scales: Scales | None = None,
    tangent: str = "auto",
    pad: bool = True,
    throw: bool = True,
) -> StaticSolution:
    """Solve for static equilibrium at load factor `load`.

    Arguments:
        rod: the rod model.
        boundary: boundary conditions and dead loads (`Boundary`), scaled by the load factor.
            Its prescribed components enter the compiled solve as data: every boundary of
            a rod of N elements shares one compilation.
        load: target load factor (a JAX scalar is fine: one compilation serves all loads,
            and `jax.vmap` over it batches load cases).
        load_start: load factor at which the continuation starts from `X0` (an
            equilibrium there); 0 by default.
        X0: initial state (N+1, 3, 3); defaults to the reference.  With
            ``continuation=False`` it is the Newton starting guess at the full load (the
            paper's procedure with an elastica guess).
        solver: an optimistix root finder; default (`default_solver`, rtol = atol = 1e-10)
            `DenseNewton`, or `optimistix.Newton` with `BlockTridiagonal`, as `tangent` chooses.
        load_steps: nominal number of equal load increments (also the largest increment).
        adaptive: cut a failed increment in half and retry (otherwise fail at once).
        continuation: step the load from 0 (True) or solve directly at `load` (False).
        max_newton: Newton iterations allowed per increment.
        max_increments: total increments attempted before giving up.
        min_increment: smallest increment, relative to `load`.
        check_tangent: compute the lowest tangent eigenvalues (dense, O(n^3)) and flag a
            singular tangent (`RESULTS.singular_tangent`) instead of returning an
            arbitrary state.  Default: on up to `EIGEN_THRESHOLD` free unknowns.
        singular_tol: relative size below which a tangent eigenvalue counts as zero.
        scales: scales of unknowns and residual (default: rod length, ``E* V_rod``).
        tangent: how the default solver forms and solves the exact tangent: ``"dense"``
            (jacfwd + LU), ``"structured"`` (coloured probes + block-tridiagonal, O(N)), or
            ``"auto"``: structured above `STRUCTURED_THRESHOLD` free unknowns.  Both give
            the same Newton iterates to round-off.  Ignored when `solver` is given.
        pad: solve the rod as one of `padded_elements(N)` elements (8, then multiples
            of 8; the extra elements carry no energy, the extra nodes are held), so that
            rods of N = 1..8, 9..16, ... share one compiled program (compiling takes
            seconds, a solve milliseconds).  The solution is that of the rod itself, to
            round-off; ``False`` compiles for N itself (faster runs of many solves of a
            rod far below its bucket's size: a dense Newton iteration costs O(N^2)).
        throw: raise if the solve did not converge; use ``throw=False`` under `vmap`.

    Returns:
        A `StaticSolution` (``X``, load factor reached, converged flag, result code,
        iterations, residual, lowest eigenvalues and their modes).
    """
    require_x64()
    boundary.check(rod.reference)
    if not (isinstance(load_steps, int) and load_steps >= 1):
        raise ValueError(f"load_steps must be an integer >= 1, got {load_steps!r}")
    if not (isinstance(max_newton, int) and max_newton >= 1):
        raise ValueError(f"max_newton must be an integer >= 1, got {max_newton!r}")
    if boundary.n_free == 0:
        raise ValueError("the boundary prescribes every component: nothing to solve")
    X0 = rod.reference.nodes if X0 is None else jnp.asarray(X0, jnp.float64)
    if X0.shape != rod.reference.nodes.shape:
        raise ValueError(f"X0 must have shape {tuple(rod.reference.nodes.shape)}, got {tuple(X0.shape)}")
    solver = choose_solver(boundary, solver, tangent)
    if check_tangent is None:
        check_tangent = boundary.n_free <= EIGEN_THRESHOLD
    n = rod.n_elements
    rod, boundary, X0, scales = _on_bucket(rod, boundary, X0, scales, pad)
    m = rod.n_elements
    b_all, free, X0, scales, solver, cfg, dyn = solve_arguments(
        rod, boundary, solver, X0, scales, check_tangent=check_tangent, max_newton=max_newton,
        load_steps=load_steps, max_increments=max_increments, min_increment=min_increment,
        singular_tol=singular_tol, adaptive=adaptive, continuation=continuation)
    load = jnp.asarray(load, jnp.float64)  # an array, so new loads reuse the compilation
    load_start = jnp.asarray(load_start, jnp.float64)
    sol = _solve(rod, b_all, free, load, load_start, X0, scales, solver, cfg, dyn)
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
