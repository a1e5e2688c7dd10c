"""Implicit second-order integrators of (147)-(148) as diffrax solvers (issue 26).

Each step is a Newton solve on the free local components, padded to ``9 (N+1)`` (identity
rows at the prescribed ones), whose tangent -- the effective tangent
``c_M M + c_C C + c_K K`` of the scheme -- is block tridiagonal with 9 x 9 blocks: it is
recovered exactly by 27 coloured Jacobian-vector products of the step's residual
(`tangent_blocks`), which carry the stiffness, the linearised dissipation (40)-(41),
Rayleigh's damping, the end moments and rotating frames alike, and factored by block
elimination (`BlockNewton`), O(N).  Never dense.  For undamped generalized-alpha runs with
fixed frames it is assembled instead from the element Hessians and the mass blocks
(`_alpha_blocks`: one pass over the elements, 1.4-2.2x cheaper per step from N = 128).

- `GeneralizedAlpha` (Chung and Hulbert 1993): second order, with the spectral radius at
  infinity ``rho_inf`` in [0, 1]; ``rho_inf = 1`` is the trapezoidal rule (average
  acceleration), smaller values damp the section and hour-glass modes far above ``1/h``
  while the slow modes keep second-order accuracy.  The forces are evaluated at the
  intermediate state ``u_{n+1-alpha_f}`` (the generalized-midpoint form).
- `EnergyMomentum`: a midpoint step with a discrete gradient of the strain energy in the
  space of the element metric ``G_ij = d_i . d_j`` (i, j = 1..5), in the manner of
  Simo-Tarnow (1992) and Gonzalez (2000): the strain energy is rotation invariant, so it is
  a function ``E(G)`` of the metric alone; its discrete gradient is the mean gradient
  along the straight path from ``G_n`` to ``G_{n+1}`` (the mean-value discrete gradient), so
  that ``E_{n+1} - E_n`` equals the work of the discrete forces, and the forces it gives
  are combinations of the midpoint directors with a symmetric matrix, so they exert no net
  force or moment.  Total energy is conserved to the Newton tolerance and the linear and
  angular momenta of a free rod to round-off, at any step.  (Implicit midpoint does not
  conserve a nonlinear energy.)

Both are `diffrax.AbstractSolver`s for a `MechanicalTerm`: `diffrax.diffeqsolve` drives
them, so `SaveAt`, the progress meter, events and adjoints work as with the explicit
solvers.  The state ``y = (u, v, e)`` (``e`` the physical dissipation so far) is diffrax's;
generalized-alpha's acceleration variable and the Newton count are the solver state.
`NewtonStepHalving` is the step controller: a step whose Newton iteration fails is
retried at half the step, and the step grows back to ``dt0`` after each success.
Gradients: the Newton solve is `optimistix.root_find`, differentiated by the implicit
function theorem with the same block-tridiagonal solver.
"""

import dataclasses
import functools
from collections.abc import Callable
from typing import ClassVar

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import jax.tree_util as jtu
import lineax as lx
import numpy as np
import optimistix as optx
from jaxtyping import Array, Float, Int

from .._boundary import rotation_matrix
from .._contact import (_without_pairs, feasible_fraction, local_points, midpoint_discrete_gradient, obstacle_terms,
                       pair_discrete_gradient, pair_discrete_gradient_jacobians, pair_friction_jacobians, pair_hessians)
from .._custom_types import Directors
from .._mass import local_mass_blocks, mass_operator
from .._misc.linalg import block_diagonal, det3
from .._misc.validate import check_positive
from .._model.energy import element_energy
from .._model.kinematics import element_directors
from .._model.material import material_axis
from .._model.rod import Rod
from .._solver.block_tridiagonal import BLOCK, BlockTridiagonal, TangentBlocks, default_probe_batch, tangent_blocks
from .._solver.newton import BlockNewton
from .._solver.spectrum import matvec
from .._static.hessian import in_local_components, stiffness_blocks
from .problem import (_acceleration, _local_mass_factor, _Problem, dead_force_unit, dissipative_forces,
                      local_forces, to_local)


class MechanicalTerm(diffrax.AbstractTerm):
    """The equations of motion of a rod as a diffrax term, for the implicit solvers.

    As a vector field it is the first-order form ``(u, v, e)' = (v, a, dissipation)``
    (what `diffrax.diffeqsolve` asks of a term, e.g. for the initial step); the implicit
    solvers use its parts instead: the forces (`local_forces`) and the mass blocks.

    Attributes:
        problem: the rod, boundary, damping, load and motion histories.
        factor: the local mass's block factorisation at ``t0`` (the first-order field).
        f_ext: nodal force of the linear loads at load factor 1 (N+1, 3, 3),
            `dead_force_unit`.
        scale: (9 (N+1),) component scale of the Newton unknowns (``d0*`` by the rod
            length): the Newton tolerance is relative to it.
    """

    problem: _Problem
    factor: eqx.Module
    f_ext: Directors
    scale: Float[Array, " dofs"]

    @classmethod
    def of(cls, problem: _Problem, t0=0.0) -> "MechanicalTerm":
        """The term of a problem whose run starts at ``t0``."""
        rod, b = problem.rod, problem.boundary
        f_ext = dead_force_unit(rod, b)
        scale = jnp.ones(b.start.shape).at[:, 0, :].set(rod.reference.total_length).reshape(-1)
        return cls(problem=problem, factor=_local_mass_factor(problem, t0), f_ext=f_ext, scale=scale)

    def vf(self, t, y, args):
        u, v, _ = y
        a, rate = _acceleration(self.problem, self.factor, self.f_ext, t, u, v)
        return v, a, rate

    def contr(self, t0, t1, **kwargs):
        return t1 - t0

    def prod(self, vf, control):
        return jtu.tree_map(lambda x: control * x, vf)

    @property
    def free(self):
        return ~self.problem.boundary.fixed.reshape(-1)

    def padded(self, x_free):
        b = self.problem.boundary
        return jnp.zeros(b.start.size, x_free.dtype).at[b.free_index].set(x_free)

    def free_part(self, x_padded):
        return x_padded[self.problem.boundary.free_index]

    def mass(self, t) -> TangentBlocks:
        """The local mass (prescribed rows and columns zero) at ``t``."""
        b = self.problem.boundary
        keep = jnp.asarray(self.free.reshape(b.n_nodes, BLOCK), jnp.float64)
        diag, upper = local_mass_blocks(mass_operator(self.problem.rod), b.frames_at(self.problem.motion(t)), keep)
        return TangentBlocks(diag=diag, upper=upper, lower=jnp.swapaxes(upper, 1, 2))

    def mass_times(self, t, a):
        n = self.problem.boundary.n_nodes
        return matvec(self.mass(t), a.reshape(n, BLOCK, 1)).reshape(-1)


class NewtonStepHalving(diffrax.AbstractStepSizeController):
    """Steps of at most ``dt0``; a step whose Newton iteration failed (its error is ``inf``)
    is retried at half the step, down to ``dt0 * min_fraction``, and the step doubles back
    towards ``dt0`` after each accepted one.  Below the smallest step the run stops with
    `diffrax.RESULTS.dt_min_reached` (reported as a Newton failure by `simulate`).

    With ``step_ts`` (`simulate` passes its save times) the steps end on those times: each
    interval between them is cut into equal steps of at most the current step, so the saved
    states are step ends, not interpolations (between steps a stiff section's strain
    energy would be meaningless).  Without, steps end on the grid ``t0 + k dt``.  A step
    ending within ``1e-9 dt0`` of ``t1`` ends at ``t1``.

    Attributes:
        step_ts: increasing times the steps must end on, or None.
        min_fraction: the smallest step as a fraction of ``dt0`` (default 2**-10).
    """

    step_ts: Float[Array, " n"] | None = None
    min_fraction: float = 2.0**-10

    def wrap(self, direction):
        return self

    def _next_end(self, t_start, t0, step, nominal, t_end):
        if self.step_ts is None:
            k = jnp.round((t0 + step - t_start) / step)
            t1 = t_start + k * step
        else:
            ahead = self.step_ts > t0 + 1e-9 * nominal
            target = jnp.min(jnp.where(ahead, self.step_ts, t_end))
            pieces = jnp.maximum(jnp.ceil((target - t0) / step - 1e-9), 1.0)
            t1 = jnp.where(pieces == 1.0, target, t0 + (target - t0) / pieces)
        t1 = jnp.minimum(t1, t_end)
        return jnp.where(t_end - t1 < 1e-9 * nominal, t_end, t1)

    def init(self, terms, t0, t1, y0, dt0, args, func, error_order):
        del terms, y0, args, func, error_order
        if dt0 is None:
            raise ValueError("dt0 is required for the implicit integrators (the step, or the first step)")
        dt0 = jnp.asarray(dt0, jnp.float64)
        t0, t1 = jnp.asarray(t0, jnp.float64), jnp.asarray(t1, jnp.float64)
        return self._next_end(t0, t0, dt0, dt0, t1), (t0, dt0, dt0, t1)

    def adapt_step_size(self, t0, t1, y0, y1_candidate, args, y_error, error_order, controller_state):
        del y0, y1_candidate, args, error_order
        t_start, nominal, current, t_end = controller_state
        failed = jnp.any(jnp.stack([jnp.any(~jnp.isfinite(e)) for e in jtu.tree_leaves(y_error)]))
        # a step cut short (to a save time, or t1) does not shrink the next one
        new = jnp.where(failed, 0.5 * jnp.minimum(current, t1 - t0), jnp.minimum(2.0 * current, nominal))
        too_small = failed & (new < nominal * self.min_fraction)
        next_t0 = jnp.where(failed, t0, t1)
        next_t1 = self._next_end(t_start, next_t0, new, nominal, t_end)
        result = diffrax.RESULTS.where(too_small, diffrax.RESULTS.dt_min_reached, diffrax.RESULTS.successful)
        return ~failed, next_t0, next_t1, False, (t_start, nominal, new, t_end), result


class _StepNewtonState(eqx.Module):
    inner: eqx.Module  # BlockNewton's state: iterate, blocks, factor, residual, step
    size: Float[Array, ""]  # the last correction over the tolerance (max norm)
    previous: Float[Array, ""]  # the one before


class _StepNewton(optx.AbstractRootFinder):
    """`BlockNewton` that stops on the size of the correction alone: the residual of a time
    step is a force, whose scale ``(w h)^2`` varies over the modes by many orders.  It has
    converged when ``|dx| < atol + rtol |x|`` (max norm, ``x`` the scaled unknowns); when the
    next correction that quadratic convergence predicts, ``|dx|^2 / |dx_prev|``, is (the
    iterate returned has ``dx`` applied, so that is its error); or when the correction is
    within 1e3 of the tolerance and no longer falls (it has reached the round-off of the
    effective tangent, whose condition grows like ``(w_max h)^2``).

    Attributes:
        rtol, atol: tolerances on the correction.
        blocks: ``(x, args) -> TangentBlocks`` of the residual (static).
        limit: ``(x, x_next, args) -> alpha``, the fraction of each correction taken (contact).
    """

    rtol: float
    atol: float
    blocks: Callable = eqx.field(static=True)
    norm: Callable = eqx.field(static=True, default=optx.max_norm)
    limit: Callable | None = eqx.field(static=True, default=None)  # `BlockNewton`'s step limit
    coupling: Callable | None = eqx.field(static=True, default=None)  # `BlockNewton`'s (element pairs)

    @property
    def _newton(self):
        # (the tangent is not wanted after a step's solve: not kept, not traced in init)
        return BlockNewton(rtol=self.rtol, atol=self.atol, blocks=self.blocks, norm=self.norm, limit=self.limit,
                           coupling=self.coupling, keep_tangent=False)

    def init(self, fn, y, args, options, f_struct, aux_struct, tags):
        inner = self._newton.init(fn, y, args, options, f_struct, aux_struct, tags)
        inf = jnp.asarray(jnp.inf, y.dtype)
        return _StepNewtonState(inner=inner, size=inf, previous=inf)

    def step(self, fn, y, args, options, state, tags):
        y, inner, aux = self._newton.step(fn, y, args, options, state.inner, tags)
        size = self.norm(jnp.abs(inner.diff) / (self.atol + self.rtol * jnp.abs(inner.y)))
        return y, _StepNewtonState(inner=inner, size=size, previous=state.size), aux

    def terminate(self, fn, y, args, options, state, tags):
        del fn, y, args, options, tags
        # the iterate returned has this correction applied: under quadratic convergence its
        # error is about the next correction, size^2 / previous in units of the tolerance
        predicted = jnp.isfinite(state.previous) & (state.size * state.size < state.previous)
        stalled = (state.size < 1e3) & (state.size > 0.5 * state.previous)
        finite = jnp.all(jnp.isfinite(state.inner.diff))
        return (state.size < 1) | predicted | stalled | ~finite, optx.RESULTS.where(
            finite, optx.RESULTS.successful, optx.RESULTS.nonfinite)

    def postprocess(self, fn, y, aux, args, options, state, tags, result):
        return y, aux, {}


# jitted so that its trace is kept: diffrax traces a solver's step three or four times
# (shape inference of its loop body twice, then the body), and each retrace of a step's
# Newton solve (residual, tangent, coupling, adjoint) cost seconds; the functions passed
# are module-level (or cached, `_probe_blocks_without_pairs`), so later traces hit the cache
@eqx.filter_jit
def _newton_solve(residual, x0, args, tol, max_iterations, n_nodes, blocks=None, limit=None, start=None,
                  coupling=None):
    """Solve ``residual(x, args) = 0`` (``(9 n,) -> (9 n,)``, with aux) by `_StepNewton`
    on its exact block tangent: ``blocks(x, args)`` when given, else 27 coloured JVPs of the
    residual.  With ``limit`` (contact) each correction, and the move from ``start`` (the
    step's initial state) to the predictor ``x0``, is shortened to keep the gaps positive.
    ``coupling(x, args) -> (index, H)``: the tangent's part outside the block tridiagonal
    (element pairs in contact), by Woodbury (`BlockNewton`); the blocks must then leave it
    out.  Returns ``(x, aux at x, iterations, converged)``."""
    if limit is not None:
        x0 = start + limit(start, x0, args) * (x0 - start)

    def probe_blocks(x, a):
        jvp = lambda t: jax.jvp(lambda z: residual(z, a)[0], (x,), (t,))[1]
        return tangent_blocks(jvp, n_nodes, np.arange(x.shape[0]), np.zeros((n_nodes, 3, 3), bool),
                              default_probe_batch())

    blocks = probe_blocks if blocks is None else blocks

    solver = _StepNewton(rtol=tol, atol=tol, blocks=blocks, limit=limit, coupling=coupling)
    # the implicit derivative: the pairs couple distant nodes, which the block-tridiagonal
    # solver's coloured probes would alias (a dense solve: small N)
    linear = (lx.AutoLinearSolver(well_posed=None) if coupling is not None else
              BlockTridiagonal(free_index=jnp.arange(x0.shape[0]), mask=(False,) * x0.shape[0], n_nodes=n_nodes))
    sol = optx.root_find(residual, solver, x0, args=args, has_aux=True, max_steps=max_iterations, throw=False,
                         adjoint=optx.ImplicitAdjoint(linear_solver=linear))
    x = sol.value - sol.state.inner.diff
    r, aux = residual(x, args)
    ok = (sol.result == optx.RESULTS.successful) & jnp.all(jnp.isfinite(x)) & jnp.all(jnp.isfinite(r))
    return x, aux, sol.stats["num_steps"], ok


def _mechanical(terms) -> MechanicalTerm:
    """The `MechanicalTerm` inside diffrax's wrappers (`diffrax.diffeqsolve` wraps terms to
    integrate in the direction of ``t1 - t0``; our runs go forwards)."""
    while not isinstance(terms, MechanicalTerm):
        terms = terms.term
    return terms


class _ImplicitState(eqx.Module):
    a: Float[Array, " free"]  # generalized-alpha's acceleration variable (zeros otherwise)
    iterations: Int[Array, ""]  # Newton iterations of the accepted steps so far


class AbstractMechanicalSolver(diffrax.AbstractSolver):
    """An implicit integrator of a `MechanicalTerm`: `GeneralizedAlpha`, `EnergyMomentum`.

    Subclasses define `_step`; the Newton tolerance `tol` is on the correction of the
    scaled unknowns (``d0*`` over the rod length), `max_iterations` bounds each solve.
    """

    term_structure: ClassVar = MechanicalTerm
    interpolation_cls: ClassVar = diffrax.ThirdOrderHermitePolynomialInterpolation
    tol: eqx.AbstractVar[float]
    max_iterations: eqx.AbstractVar[int]

    def order(self, terms):
        return 2

    def func(self, terms, t0, y0, args):
        return terms.vf(t0, y0, args)

    def init(self, terms, t0, t1, y0, args):
        return _ImplicitState(a=jnp.zeros_like(y0[0]), iterations=jnp.zeros((), jnp.int32))

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        del args, made_jump
        h = t1 - t0
        (u1, v1, e1), a1, its, ok = self._step(_mechanical(terms), t0, h, y0, solver_state)
        y1 = (u1, v1, e1)
        _, v0, e0 = y0
        # Hermite in u (its rate v is known at both ends), linear in v and e
        k0 = (h * v0, v1 - v0, e1 - e0)
        k1 = (h * v1, v1 - v0, e1 - e0)
        dense = {"y0": y0, "y1": y1, "k0": k0, "k1": k1}
        # a failed solve: an infinite error makes `NewtonStepHalving` retry at half the step
        y_error = jtu.tree_map(lambda x: jnp.where(ok, jnp.zeros_like(x), jnp.inf), y1)
        state = _ImplicitState(a=a1, iterations=solver_state.iterations + its)
        result = diffrax.RESULTS.where(ok, diffrax.RESULTS.successful, diffrax.RESULTS.nonlinear_divergence)
        return y1, y_error, dense, state, result


class GeneralizedAlpha(AbstractMechanicalSolver):
    """The generalized-alpha method (Chung and Hulbert 1993), second order, implicit.

    With ``a_m = (2 rho - 1) / (rho + 1)``, ``a_f = rho / (rho + 1)``,
    ``gamma = 1/2 - a_m + a_f`` and ``beta = (1 - a_m + a_f)^2 / 4``, each step solves

        ``M [(1 - a_m) a_{n+1} + a_m a_n] = F(t_{n+1-a_f}, u_{n+1-a_f}, v_{n+1-a_f})``

    with Newmark's updates of ``u`` and ``v``; the effective tangent is
    ``(1 - a_m) / (beta h^2) M + (1 - a_f) (gamma / (beta h) C + K)``.  The amplification of
    a mode of frequency ``w`` tends to ``rho_inf`` as ``w h`` grows; ``rho_inf = 1`` is the
    trapezoidal rule (no numerical dissipation on a linear problem).

    Attributes:
        rho_inf: spectral radius at infinite ``w h``, in [0, 1] (default 0.8).
        tol: Newton tolerance on the scaled correction (default 1e-8: the iteration
            converges quadratically, so the state it returns -- with that correction
            applied -- is good to its square).
        max_iterations: Newton iterations per step before the step is halved (default 12).
    """

    rho_inf: float = 0.8
    tol: float = 1e-8
    max_iterations: int = eqx.field(static=True, default=12)

    def __check_init__(self):
        r = self.rho_inf
        if not (0.0 <= float(r) <= 1.0):
            raise ValueError(f"rho_inf must be in [0, 1], got {r!r}")
        check_positive("tol", self.tol)

    @property
    def coefficients(self):
        """``(alpha_m, alpha_f, beta, gamma)``."""
        r = self.rho_inf
        am, af = (2.0 * r - 1.0) / (r + 1.0), r / (r + 1.0)
        return am, af, 0.25 * (1.0 - am + af) ** 2, 0.5 - am + af

    def init(self, terms, t0, t1, y0, args):
        return _consistent_state(_mechanical(terms), t0, y0)

    def _step(self, terms: MechanicalTerm, t0, h, y0, state):
        return _newmark_step(terms, self.coefficients, self.tol, self.max_iterations, t0, h, y0, state)


def _consistent_state(terms: MechanicalTerm, t0, y0) -> "_ImplicitState":
    """The acceleration that satisfies the equations of motion at ``t0`` (second order)."""
    u, v, _ = y0
    a, _ = _acceleration(terms.problem, terms.factor, terms.f_ext, t0, u, v)
    return _ImplicitState(a=a, iterations=jnp.zeros((), jnp.int32))


def _predictor(terms: MechanicalTerm, u, v, t0, h):
    """Newton's first iterate for a step ``h`` from ``(u, v)`` at ``t0`` (padded free
    components; returned scaled): each centroid moved at its velocity, each section turned
    rigidly by ``h w`` (``w`` its angular velocity, from the rates of ``d1*, d2*``) with its
    shape kept, and the prescribed components at ``t0 + h``.

    The sections' own deformation is a stiff mode (the penalty bulk modulus of a nearly
    incompressible section: ``w h ~ 1e3``), which an implicit step leaves at its
    quasi-static state while generalized-alpha's velocity of it decays only like
    ``rho_inf`` per step.  Extrapolating that velocity, or turning a section by a linear
    step of its director components (which stretches it by ``(w h)^2 / 2``), puts a large
    spurious strain on the stiff mode.  On the twist experiment's turning rod, constant
    velocity in the components took 8.8 Newton iterations a step and halved steps (1718
    iterations for the first 3 s at ``T1 / 40``); this takes 5.9, none halved (405).
    (Newmark's ``a_{n+1} = a_n`` moves each mode by ``(w h)^2 / 2`` times its static
    response to the step's force: for the section modes that inverts elements.)"""
    problem = terms.problem
    X, Xdot, _ = problem.X_and_rate(terms.free_part(u), terms.free_part(v), t0)
    d, r = X[:, 1:], Xdot[:, 1:]
    # sum_a d_a x dd_a / |d_a|^2 = w + (w . n) n for a rigid turn of orthogonal d1*, d2*
    # (n their unit normal), so w = s - (s . n) n / 2
    s = jnp.sum(jnp.cross(d, r) / jnp.sum(d * d, axis=-1, keepdims=True), axis=1)
    n = jnp.cross(d[:, 0], d[:, 1])
    n = n / jnp.linalg.norm(n, axis=-1, keepdims=True)
    w = s - 0.5 * jnp.sum(s * n, axis=-1, keepdims=True) * n
    turned = jnp.einsum("nij,naj->nai", rotation_matrix(h * w), d)
    X1 = jnp.concatenate([X[:, :1] + h * Xdot[:, :1], turned], axis=1)
    u1 = terms.padded(problem.boundary.reduce(X1, problem.motion(t0 + h)))
    return jnp.where(terms.free, u1 / terms.scale, 0.0)


def _newmark_step(terms: MechanicalTerm, coefficients, tol, max_iterations, t0, h, y0, state):
    """One step of the generalized-alpha family with ``coefficients = (am, af, beta,
    gamma)``: ``((u1, v1, e1), a1, Newton iterations, converged)`` on the free components."""
    am, af, beta, gamma = coefficients
    u, v, e = (terms.padded(y0[0]), terms.padded(y0[1]), y0[2])
    a = terms.padded(state.a)
    uhat = u + h * v + h * h * (0.5 - beta) * a
    vhat = v + h * (1.0 - gamma) * a
    ta = t0 + (1.0 - af) * h
    cm = (1.0 - am) / (beta * h * h)
    mdiag = jnp.einsum("nii->ni", terms.mass(ta).diag).reshape(-1)
    row = jnp.where(terms.free, cm * mdiag * terms.scale, 1.0)

    args = (terms, (am, af, beta, gamma), (u, v, a, uhat, vhat, ta, h, row))
    x0 = _predictor(terms, u, v, t0, h)
    contact = terms.problem.boundary.contact
    limit = _alpha_limit if contact is not None else None
    pairs = contact is not None and contact.pairs
    blocks = (_alpha_blocks if _hessian_tangent(terms.problem)
              else _probe_blocks_without_pairs(_alpha_residual) if pairs else None)
    x, (a1, v1, rate), its, ok = _newton_solve(_alpha_residual, x0, args, tol, max_iterations,
                                                terms.problem.boundary.n_nodes, blocks=blocks,
                                                limit=limit, start=_scaled(terms, u),
                                                coupling=_alpha_coupling if pairs else None)
    u1 = terms.free_part(x * terms.scale)
    return (u1, terms.free_part(v1), e + h * rate), terms.free_part(a1), its, ok


class TripleJump(AbstractMechanicalSolver):
    """A fourth-order implicit integrator: Yoshida's (1990) triple-jump composition of the
    trapezoidal rule (Newmark's average acceleration), substeps of ``g1 h, g2 h, g1 h``
    with ``g1 = 1 / (2 - 2^(1/3))`` and ``g2 = 1 - 2 g1`` (negative).

    The trapezoidal (average-acceleration Newmark) step with the forces at the end of the
    step, ``M a_{n+1} = F(u_{n+1})``, is a symmetric map of ``(u, v)`` -- stepping back by
    ``-h`` returns to the start -- so the composition cancels its second-order error (the
    acceleration stays consistent with the state, ``a = M^-1 F(u)``, after every substep,
    so the composed map is one of ``(u, v)`` alone).  The frequency error of a slow mode
    falls like ``(w h)^4``, against the trapezoidal rule's ``(w h)^2 / 12``: on the
    L0/H = 100 cantilever (`benchmarks/bench_implicit.py triple_jump`) -4.1e-5 at 40 steps
    per period, where the trapezoidal rule needs about 180.  Each step is three Newton
    solves.  No numerical dissipation: the section modes are kept, as with ``rho_inf = 1``.
    Damping and prescribed motion enter each substep as in `GeneralizedAlpha` (the
    dissipated energy summed over the substeps, the negative one counting negatively); the
    tests cover undamped runs with fixed constraints.

    Attributes:
        tol: Newton tolerance of each substep (default 1e-8, as `GeneralizedAlpha`).
        max_iterations: Newton iterations per substep before the step is halved (default 12).
    """

    tol: float = 1e-8
    max_iterations: int = eqx.field(static=True, default=12)

    def __check_init__(self):
        check_positive("tol", self.tol)

    def order(self, terms):
        return 4

    def init(self, terms, t0, t1, y0, args):
        return _consistent_state(_mechanical(terms), t0, y0)

    def _step(self, terms: MechanicalTerm, t0, h, y0, state):
        g1 = 1.0 / (2.0 - 2.0 ** (1.0 / 3.0))

        def substep(carry, g):
            t, y, a, its, ok = carry
            # Newmark's average acceleration: a_m = a_f = 0, beta = 1/4, gamma = 1/2
            y, a, it, o = _newmark_step(terms, (0.0, 0.0, 0.25, 0.5), self.tol, self.max_iterations, t, g * h, y,
                                        _ImplicitState(a=a, iterations=state.iterations))
            return (t + g * h, y, a, its + it, ok & o), None

        # a scan, not three unrolled solves: one Newton solve to compile
        gs = jnp.array([g1, 1.0 - 2.0 * g1, g1])
        carry = (t0, y0, state.a, jnp.zeros((), jnp.int32), jnp.asarray(True))
        (_, y, a, its, ok), _ = jax.lax.scan(substep, carry, gs)
        return y, a, its, ok


def _scaled(terms: MechanicalTerm, u):
    """Padded free components ``u`` as the steps' scaled unknowns (0 at the prescribed)."""
    return jnp.where(terms.free, u / terms.scale, 0.0)


def _feasible(terms: MechanicalTerm, t, x, x_next):
    """`feasible_fraction` of the step's move ``x -> x_next`` (scaled unknowns) at time ``t``."""
    problem = terms.problem
    X0 = problem.X(terms.free_part(x * terms.scale), t)
    X1 = problem.X(terms.free_part(x_next * terms.scale), t)
    return feasible_fraction(problem.rod, problem.boundary.contact, X0[:, 0], X1[:, 0])


def _alpha_limit(x, x_next, args):
    # the step's end time t0 + h = ta + af h (`_alpha_residual`'s arguments)
    terms, coefficients, data = args
    return _feasible(terms, data[5] + coefficients[1] * data[6], x, x_next)


def _energy_momentum_limit(x, x_next, args):
    terms, (_, _, _, t0, _, h, _) = args
    return _feasible(terms, t0 + h, x, x_next)


def _alpha_residual(x, args):
    # everything traced comes through args: optimistix differentiates the root through
    # them (a closure over a traced value would be baked into its jaxpr)
    terms, (am, af, beta, gamma), (u, v, a, uhat, vhat, ta, h, row) = args
    u1 = x * terms.scale
    a1 = (u1 - uhat) / (beta * h * h)
    v1 = vhat + gamma * h * a1
    ua, va = (1.0 - af) * u1 + af * u, (1.0 - af) * v1 + af * v
    f, rate = local_forces(terms.problem, terms.f_ext, ta, terms.free_part(ua), terms.free_part(va))
    r = (terms.mass_times(ta, (1.0 - am) * a1 + am * a) - f) / row
    return jnp.where(terms.free, r, x), (a1, v1, rate)


def _hessian_tangent(problem: _Problem) -> bool:
    """Whether `_alpha_blocks` gives the step's tangent (`hessian_tangent_applies`, decided
    when the problem was built)."""
    return problem.hessian_tangent


def _alpha_blocks(x, args) -> TangentBlocks:
    """``d _alpha_residual / d x`` from element Hessians and the mass blocks: the effective
    tangent ``[(1 - am)/(beta h^2) M + (1 - af) K(u_a)] S / row`` in the local frames (``S``
    the component scale), identity rows and columns at the prescribed components.  One
    vmapped pass over the elements instead of 27 passes of the whole step residual, each of
    which rebuilt the mass blocks and frames (where `_hessian_tangent` allows).
    Mass-proportional Rayleigh damping ``alpha M`` adds ``(1 - af) gamma alpha / (beta h)``
    to the coefficient of ``M`` (the rate at the ``1 - af`` state moves by that much per
    unit ``u_{n+1}``)."""
    terms, (am, af, beta, gamma), (u, v, a, uhat, vhat, ta, h, row) = args
    problem, b = terms.problem, terms.problem.boundary
    n = b.n_nodes
    ua = (1.0 - af) * x * terms.scale + af * u
    X = problem.X(terms.free_part(ua), ta)
    k_diag, k_upper = in_local_components(b.frames_at(problem.motion(ta)),
                                          *stiffness_blocks(problem.rod, b, X, problem.load(ta))[:2])
    keep = terms.free.reshape(n, 9).astype(jnp.float64)
    k_diag = k_diag * keep[:, :, None] * keep[:, None, :]
    k_upper = k_upper * keep[:-1, :, None] * keep[1:, None, :]
    m = terms.mass(ta)
    cm, ck = (1.0 - am) / (beta * h * h), 1.0 - af
    if problem.rayleigh_damped:
        cm = cm + ck * gamma * problem.rayleigh.alpha / (beta * h)
    col, rinv = terms.scale.reshape(n, 9), (1.0 / row).reshape(n, 9)
    diag = (cm * m.diag + ck * k_diag) * rinv[:, :, None] * col[:, None, :] + jax.vmap(jnp.diag)(1.0 - keep)
    upper = (cm * m.upper + ck * k_upper) * rinv[:-1, :, None] * col[1:, None, :]
    lower = (cm * m.lower + ck * jnp.swapaxes(k_upper, 1, 2)) * rinv[1:, :, None] * col[:-1, None, :]
    return TangentBlocks(diag=diag, upper=upper, lower=lower)


@functools.cache  # one closure per residual: `_newton_solve`'s traces are cached on it
def _probe_blocks_without_pairs(residual):
    """``(x, args) -> TangentBlocks``: the blocks of ``d residual / d x`` from 27 coloured
    probes of the residual without the element pairs' contact (barrier and friction), which
    couple distant nodes and enter by a coupling instead (the probes would alias them);
    ``args[0]`` is the `MechanicalTerm`."""
    def blocks(x, args):
        terms = args[0]
        problem = terms.problem
        contact = _without_pairs(problem.boundary.contact)
        alone = dataclasses.replace(terms, problem=dataclasses.replace(
            problem, boundary=problem.boundary.with_contact(contact)))
        local = (alone,) + tuple(args[1:])
        n = problem.boundary.n_nodes
        jvp = lambda t: jax.jvp(lambda z: residual(z, local)[0], (x,), (t,))[1]
        return tangent_blocks(jvp, n, np.arange(x.shape[0]), np.zeros((n, 3, 3), bool), default_probe_batch())
    return blocks


def _alpha_coupling(x, args):
    """The element pairs' part of ``d _alpha_residual / d x`` as ``(index (m,), H (m, m))``
    (`BlockNewton`'s coupling, ``E H E^T``): the `pair_hessians` of the barrier (and, with
    friction between elements, the Jacobians of its force in the pair's positions and
    velocities, ``d v_{n+1} / d u_{n+1} = gamma / (beta h)``) at the ``1 - af`` state,
    carried to the local components, scaled like the residual's rows and columns, zero at
    the prescribed components."""
    terms, (am, af, beta, gamma), (u, v, a, uhat, vhat, ta, h, row) = args
    problem, b = terms.problem, terms.problem.boundary
    u1 = x * terms.scale
    v1 = vhat + gamma * h * (u1 - uhat) / (beta * h * h)
    ua, va = (1.0 - af) * u1 + af * u, (1.0 - af) * v1 + af * v
    X, Xdot, _ = problem.X_and_rate(terms.free_part(ua), terms.free_part(va), ta)
    nodes, H = pair_hessians(problem.rod, b.contact, X)
    k = nodes.shape[0]
    H = H.reshape(k, 12, 12)
    if b.contact.friction > 0:
        fn, Jx, Jv = pair_friction_jacobians(problem.rod, b.contact, X, Xdot)
        nodes = jnp.concatenate([nodes, fn])
        # the force acts against the residual's forces: minus its Jacobian
        H = jnp.concatenate([H, -(Jx + gamma / (beta * h) * Jv)])
        k = nodes.shape[0]
    return _local_coupling(terms, nodes, H, problem.motion(ta), (1.0 - af) / row)


def _local_coupling(terms, nodes, H, motion, row_factor):
    """Pair blocks ``H`` (k, 12, 12) in the global components of the centroids ``nodes``
    (k, 4) as `BlockNewton`'s coupling ``(index (m,), H (m, m))`` of a step's residual:
    carried to the local components (the frames at ``motion``), the rows scaled by
    ``row_factor`` (the residual's row scale, (9 (N+1),)) and the columns by the unknowns'
    scale, zero at the prescribed components."""
    k = nodes.shape[0]
    F = terms.problem.boundary.frames_at(motion)[:, 0][nodes]  # (k, 4, 3, 3): X[n, 0, c] = F[n, a, c] u[n, a]
    H = jnp.einsum("kpab,kpbqd,kqcd->kpaqc", F, H.reshape(k, 4, 3, 4, 3), F).reshape(k, 12, 12)
    index = (nodes[:, :, None] * 9 + jnp.arange(3)).reshape(-1)
    free = terms.free.astype(jnp.float64)
    rows = (row_factor * free)[index].reshape(k, 12, 1)
    cols = (free * terms.scale)[index].reshape(k, 1, 12)
    return index, block_diagonal(H * rows * cols)


def _cholesky3(G):
    """Lower ``L`` with ``L L^T = G`` for a symmetric positive definite 3x3 ``G``,
    written out (cheap to differentiate)."""
    l11 = jnp.sqrt(G[0, 0])
    l21, l31 = G[1, 0] / l11, G[2, 0] / l11
    l22 = jnp.sqrt(G[1, 1] - l21 * l21)
    l32 = (G[2, 1] - l31 * l21) / l22
    l33 = jnp.sqrt(G[2, 2] - l31 * l31 - l32 * l32)
    z = jnp.zeros_like(l11)
    return jnp.array([[l11, z, z], [l21, l22, z], [l31, l32, l33]])


def _directors_of_metric(G):
    """Element directors (6, 3) whose metric ``d_i . d_j`` (i, j = 1..5) is ``G`` (5, 5), up to
    a rotation: ``d_1..d_3`` the columns of ``L^T`` (Cholesky of the 3x3 block, so the
    triple ``J > 0``), ``d_4, d_5`` from ``d_i . d_alpha = G_{i alpha}``; ``d_0 = 0`` (the
    energy does not depend on it)."""
    L = _cholesky3(G[:3, :3])
    d123 = L.T  # column i is d_i
    y = G[:3, 3:]  # (3, 2): rhs of L d_alpha = G[:3, alpha]
    y0 = y[0] / L[0, 0]
    y1 = (y[1] - L[1, 0] * y0) / L[1, 1]
    y2 = (y[2] - L[2, 0] * y0 - L[2, 1] * y1) / L[2, 2]
    d45 = jnp.stack([y0, y1, y2])  # (3, 2)
    return jnp.concatenate([jnp.zeros((1, 3)), d123.T, d45.T], axis=0)


# Gauss-Legendre rule on [0, 1] for the mean of the metric gradient along G_a -> G_b
_GAUSS_S = (0.5 - 0.5 * 0.6**0.5, 0.5, 0.5 + 0.5 * 0.6**0.5)
_GAUSS_W = (5.0 / 18.0, 8.0 / 18.0, 5.0 / 18.0)


def _element_discrete_couples(d_a, d_b, eref, material, psi_e):
    """The discrete director couples (6, 3) of one element between its directors ``d_a``
    and ``d_b`` (6, 3) at the two ends of a step.

    ``t_i = 2 sum_j Sbar_ij dm_j`` (i = 1..5, ``t_0 = 0``) with ``dm`` the midpoint directors
    and ``Sbar = int_0^1 dE/dG (G_a + s (G_b - G_a)) ds`` the mean gradient of ``E(G)`` along
    the straight path between the two metrics (symmetric).  ``G`` is quadratic in ``d``,
    so ``G_b - G_a = dm^T dd + dd^T dm`` and ``sum_i t_i . (d_b - d_a)_i = E(G_b) - E(G_a)``
    exactly when the mean is; and ``sum_i d_i x t_i = 0`` on the midpoint directors.

    The mean is a three-point Gauss rule: its error in the energy is of order
    ``|G_b - G_a|^7`` times the seventh derivative of the energy in the metric -- the metric
    changes with the strain only (rigid motions leave it alone), so below round-off for
    any step of an elastic rod.  (Gonzalez's midpoint formula, exact for any change,
    divides the cubic remainder ``E_b - E_a - S_m : dG`` by ``|dG|^2``: for the small
    strain increments of a time step that is round-off over round-off, and Newton's
    tangent through it is noise.)  An element with ``J <= 0`` at either end gets NaN.
    """
    Da, Db = d_a[1:].T, d_b[1:].T  # (3, 5), columns d_1..d_5
    Ga, Gb = Da.T @ Da, Db.T @ Db
    dG = Gb - Ga
    grad = jax.grad(lambda G: element_energy(_directors_of_metric(G), eref, material, psi_e))
    S = sum(w * grad(Ga + s * dG) for s, w in zip(_GAUSS_S, _GAUSS_W))
    S = 0.5 * (S + S.T)
    t = 2.0 * S @ (0.5 * (Da + Db)).T  # (5, 3)
    valid = (det3(Da[:, :3]) > 0) & (det3(Db[:, :3]) > 0)
    t = jnp.where(valid & jnp.all(jnp.isfinite(t)), t, jnp.nan)
    return jnp.concatenate([jnp.zeros((1, 3)), t], axis=0)


def discrete_gradient(rod: Rod, Xa: Directors, Xb: Directors) -> Directors:
    """The energy-momentum discrete gradient of the strain energy between two states
    (N+1, 3, 3): ``sum(g * (Xb - Xa)) = E(Xb) - E(Xa)`` (to the Gauss rule's error, far
    below round-off for the strain increments of a step),
    ``g`` exerts no net force or moment on the midpoint configuration, and ``g -> dE/dX``
    as ``Xb -> Xa``.  NaN where an element has ``J <= 0`` at either state."""
    el = rod.reference.elements
    da, db = element_directors(Xa, el.length), element_directors(Xb, el.length)
    # an inert element (padding, the link between the rods of a system) has no energy for
    # any directors: its couples are zero, from a well-posed stand-in (its own can have J <= 0)
    inert = el.inert[:, None, None]
    da, db = (jnp.where(inert, el.directors, d) for d in (da, db))
    t = jax.vmap(_element_discrete_couples, in_axes=(0, 0, 0, material_axis(rod.material), 0))(
        da, db, el, rod.material, rod.psi)
    t = jnp.where(inert, 0.0, t)
    _, pullback = jax.vjp(lambda Y: element_directors(Y, el.length), Xa)
    return pullback(t)[0]


def contact_discrete_gradient(rod: Rod, contact, Xa: Directors, Xb: Directors) -> Directors:
    """The discrete gradient of the barrier energy between two states: for each local term
    ``V`` of the obstacles (`obstacle_terms`, of one node's or one element's centroids
    ``p``) and each element pair (`pair_discrete_gradient`: self-contact, between rods)
    Gonzalez's (1996) midpoint rule ``g = dV(m) + (V(p_b) - V(p_a) - dV(m) . dp) dp / |dp|^2``
    (`midpoint_discrete_gradient`), so that ``sum(g * (Xb - Xa)) = V(Xb) - V(Xa)`` exactly,
    term by term; zero without contact."""
    if contact is None:
        return jnp.zeros_like(Xa)

    def term_gradient(energy):
        return lambda pa, pb, i: midpoint_discrete_gradient(lambda p: energy(p, i), pa, pb)

    g = jnp.zeros_like(Xa[:, 0])
    for points, energy in obstacle_terms(rod, contact):
        pa, pb = local_points(Xa[:, 0], points), local_points(Xb[:, 0], points)
        gk = jax.vmap(term_gradient(energy))(pa, pb, jnp.arange(pa.shape[0]))
        g = g + gk[:, 0] if points == 1 else g.at[:-1].add(gk[:, 0]).at[1:].add(gk[:, 1])
    if contact.pairs:
        g = g + pair_discrete_gradient(rod, contact, Xa, Xb)
    return jnp.zeros_like(Xa).at[:, 0].set(g)


class EnergyMomentum(AbstractMechanicalSolver):
    """The energy-momentum method: midpoint inertia with the discrete gradient of
    `discrete_gradient` (after Simo and Tarnow 1992, Gonzalez 2000), second order, implicit.

    Each step solves ``(2 / h^2) M (u_{n+1} - u_n - h v_n) = F_bar`` with ``F_bar`` the
    external forces at ``t_{n+1/2}`` minus the discrete gradient minus the dissipative
    forces at the midpoint state, and ``v_{n+1} = 2 (u_{n+1} - u_n) / h - v_n``.  Without
    damping and with constant loads the total energy is conserved to the Newton tolerance
    and a free rod's linear and angular momenta to round-off, at any step size; with
    damping the mechanical energy falls by exactly the dissipation of the step.  Fixed
    constraints only (the prescribed components and frames may not move in time), and dead
    loads only (an end moment's work is not a function of the element metric).  A
    boundary's `Contact` (obstacles, self-contact, between rods) enters by the midpoint
    discrete gradient of its barrier terms (`contact_discrete_gradient`), so the energy
    stays conserved through impacts; element pairs enter Newton's tangent by Woodbury's
    identity (their discrete gradient's Jacobians), as in `GeneralizedAlpha`.

    Attributes:
        tol: Newton tolerance on the scaled correction (default 1e-10; the energy error of
            a step is of the order of the residual left, the square of the last correction).
        max_iterations: Newton iterations per step before the step is halved (default 12).
    """

    tol: float = 1e-10
    max_iterations: int = eqx.field(static=True, default=12)

    def __check_init__(self):
        check_positive("tol", self.tol)

    def _step(self, terms: MechanicalTerm, t0, h, y0, state):
        problem = terms.problem
        u, v, e = (terms.padded(y0[0]), terms.padded(y0[1]), y0[2])
        tm = t0 + 0.5 * h
        mdiag = jnp.einsum("nii->ni", terms.mass(tm).diag).reshape(-1)
        row = jnp.where(terms.free, 2.0 / (h * h) * mdiag * terms.scale, 1.0)
        Xa = problem.X(y0[0], t0)
        args = (terms, (u, v, Xa, t0, tm, h, row))
        x0 = _predictor(terms, u, v, t0, h)
        contact = problem.boundary.contact
        limit = _energy_momentum_limit if contact is not None else None
        # element pairs couple distant nodes: the probes leave them out, Woodbury takes them
        pairs = contact is not None and contact.pairs
        blocks = _probe_blocks_without_pairs(_energy_momentum_residual) if pairs else None
        x, (v1, rate), its, ok = _newton_solve(_energy_momentum_residual, x0, args, self.tol, self.max_iterations,
                                               problem.boundary.n_nodes, blocks=blocks, limit=limit,
                                               start=_scaled(terms, u),
                                               coupling=_energy_momentum_coupling if pairs else None)
        u1 = terms.free_part(x * terms.scale)
        return (u1, terms.free_part(v1), e + h * rate), state.a, its, ok


def _energy_momentum_coupling(x, args):
    """The element pairs' part of ``d _energy_momentum_residual / d x`` (`BlockNewton`'s
    coupling): the Jacobians of their discrete gradient in the end state
    (`pair_discrete_gradient_jacobians`) and, with friction between elements, those of
    its force at the midpoint (``d X_m / d u_{n+1} = 1/2``, ``d Xdot_m / d u_{n+1} = 1/h``)."""
    terms, (u, v, Xa, t0, tm, h, row) = args
    problem, contact = terms.problem, terms.problem.boundary.contact
    u1 = x * terms.scale
    Xb = problem.X(terms.free_part(u1), t0)
    nodes, H = pair_discrete_gradient_jacobians(problem.rod, contact, Xa, Xb)
    if contact.friction > 0:
        _, Xdot, _ = problem.X_and_rate(terms.free_part(0.5 * (u + u1)), terms.free_part((u1 - u) / h), tm)
        fn, Jx, Jv = pair_friction_jacobians(problem.rod, contact, 0.5 * (Xa + Xb), Xdot)
        # the force acts against the residual's forces: minus its Jacobian
        nodes, H = jnp.concatenate([nodes, fn]), jnp.concatenate([H, -(0.5 * Jx + Jv / h)])
    return _local_coupling(terms, nodes, H, problem.motion(t0), 1.0 / row)


def _energy_momentum_residual(x, args):
    terms, (u, v, Xa, t0, tm, h, row) = args
    problem = terms.problem
    u1 = x * terms.scale
    um, vm = 0.5 * (u + u1), (u1 - u) / h
    Xb = problem.X(terms.free_part(u1), t0)
    _, Xdot, _ = problem.X_and_rate(terms.free_part(um), terms.free_part(vm), tm)
    f_d, rate = dissipative_forces(problem, 0.5 * (Xa + Xb), Xdot)
    f = (problem.load(tm) * terms.f_ext - discrete_gradient(problem.rod, Xa, Xb)
         - contact_discrete_gradient(problem.rod, problem.boundary.contact, Xa, Xb) - f_d)
    r = (2.0 / (h * h) * terms.mass_times(tm, u1 - u - h * v) - to_local(problem, tm, f)) / row
    return jnp.where(terms.free, r, x), (2.0 * vm - v, rate)
