"""Dynamics through diffrax: `simulate` and its `Trajectory`.

The equations of motion are those of `problem` ((147)-(148) on the free local components).
Time integration is `diffrax.diffeqsolve`: `diffrax.Tsit5` with a PID controller,
`diffrax.SemiImplicitEuler` (symplectic, fixed step), any other diffrax solver, or the
implicit second-order integrators `GeneralizedAlpha` and `EnergyMomentum` (`implicit`),
whose steps are not bounded by the section modes.  The default (``solver="auto"``) picks
from the estimated highest frequency and the time span.  A diffrax `Event` stops the run
when an element inverts (``J <= 0``) or the state stops being finite.
"""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float, Int

from .._boundary import Boundary
from .._contact import check_feasible, contact_energy
from .._custom_types import Directors
from .._damping import Damping, Rayleigh
from .._misc.validate import check_positive, concrete, require_x64
from .._model.energy import strain_energy
from .._model.rod import Rod
from .._potential import external_work, min_jacobian
from .results import DYNAMICS_RESULTS
from .._vibration import natural_frequencies
from .implicit import (AbstractMechanicalSolver, EnergyMomentum, GeneralizedAlpha, MechanicalTerm, NewtonStepHalving,
                       TripleJump)
from .problem import (
    _acceleration,
    _as_history,
    _local_mass_factor,
    _mass_structure_is_scalar,
    _Problem,
    clamped_motions,
    hessian_tangent_applies,
    angular_momentum,
    kinetic_energy,
    linear_momentum,
    local_forces,
)


class Trajectory(eqx.Module):
    """A time history and its diagnostics (SI units), one row per saved time.

    Rows after `t_reached` (a run stopped early) hold ``inf``, as diffrax does; `saved`
    marks the valid rows.

    Attributes:
        ts: (n,) saved times [s]; the last row is the time reached.
        X: (n, N+1, 3, 3) nodal directors.
        V: (n, N+1, 3, 3) nodal director rates.
        kinetic: (n,) kinetic energy (11a) [J].
        strain: (n,) strain energy [J].
        load_potential: (n,) ``-W_ext(X)`` of the dead loads and body force at ``load(t)`` [J].
        contact_energy: (n,) the barrier energy of the boundary's `Contact` (0 without) [J].
        dissipated: (n,) energy dissipated since t0 (integral of (39)) [J].
        total: (n,) ``kinetic + strain + load_potential + contact_energy + dissipated``:
            constant for constant loads and no prescribed motion.
        momentum: (n, 3) linear momentum [kg m/s].
        angular_momentum: (n, 3) angular momentum about the origin (7) [kg m^2/s].
        saved: (n,) rows that were reached.
        t_reached: time reached [s] (``t1`` when successful).
        steps: accepted time steps.
        rejected_steps: steps tried and retried shorter (an implicit step whose Newton
            iteration failed; an adaptive solver's step over its tolerance).
        result: a `RESULTS` code (`RESULTS[result]` or `reason` explains it).
        completed: True when ``t1`` was reached with a valid state.
        newton_iterations: Newton iterations of the accepted steps (implicit solvers; 0
            for the others).
        dt: the step (the first step of an adaptive solver) [s].
        method: the integrator used (``"generalized-alpha"``, ``"energy-conserving"``,
            ``"symplectic-euler"``, ``"tsit5"`` or the diffrax solver's class name).
    """

    ts: Float[Array, " n"]
    X: Float[Array, "n nodes 3 3"]
    V: Float[Array, "n nodes 3 3"]
    kinetic: Float[Array, " n"]
    strain: Float[Array, " n"]
    load_potential: Float[Array, " n"]
    contact_energy: Float[Array, " n"]
    dissipated: Float[Array, " n"]
    total: Float[Array, " n"]
    momentum: Float[Array, "n 3"]
    angular_momentum: Float[Array, "n 3"]
    saved: Bool[Array, " n"]
    t_reached: Float[Array, ""]
    steps: Int[Array, ""]
    result: DYNAMICS_RESULTS
    completed: Bool[Array, ""]
    newton_iterations: Int[Array, ""]
    dt: Float[Array, ""]
    method: str = eqx.field(static=True)
    rejected_steps: Int[Array, ""] = eqx.field(default_factory=lambda: jnp.zeros((), jnp.int32))

    @property
    def reason(self) -> str:
        return DYNAMICS_RESULTS[self.result]

    @property
    def numerical_dissipation(self) -> Float[Array, " n"]:
        """``total[0] - total`` [J]: the energy the scheme has lost (or gained) beyond the
        physical dissipation, for constant loads and no prescribed motion."""
        return self.total[0] - self.total


def _diagnostics(problem: _Problem, t, u, v, e):
    X, Xdot, _ = problem.X_and_rate(u, v, t)
    rod, b = problem.rod, problem.boundary
    kin = kinetic_energy(rod, Xdot)
    se = strain_energy(rod, X)
    lp = -external_work(rod, b, X, problem.load(t))
    ce = contact_energy(rod, b.contact, X)
    return dict(
        X=X, V=Xdot, kinetic=kin, strain=se, load_potential=lp, contact_energy=ce, dissipated=e,
        total=kin + se + lp + ce + e, momentum=linear_momentum(rod, Xdot),
        angular_momentum=angular_momentum(rod, X, Xdot),
    )


def _method_name(solver) -> str:
    names = {GeneralizedAlpha: "generalized-alpha", EnergyMomentum: "energy-conserving", TripleJump: "triple-jump",
             diffrax.SemiImplicitEuler: "symplectic-euler", diffrax.Tsit5: "tsit5"}
    return names.get(type(solver), type(solver).__name__)


def _progress_meter(progress) -> diffrax.AbstractProgressMeter:
    """The diffrax meter of `simulate`'s ``progress`` argument (a `ValueError` names it)."""
    if isinstance(progress, diffrax.AbstractProgressMeter):
        return progress
    if isinstance(progress, str) and progress == "tqdm":
        return diffrax.TqdmProgressMeter()
    if isinstance(progress, bool):
        return diffrax.TextProgressMeter() if progress else diffrax.NoProgressMeter()
    raise ValueError(f"progress must be True, False, 'tqdm' or a diffrax progress meter, got {progress!r}")


@eqx.filter_jit
def _simulate(problem, u0, v0, t0, t1, ts, dt0, solver, controller, max_steps, meter,
              jacobian_floor, adjoint):
    symplectic = isinstance(solver, diffrax.SemiImplicitEuler)
    implicit = isinstance(solver, AbstractMechanicalSolver)
    # the mass factorisation and the unit external force, once (the implicit solvers' term
    # carries them; the explicit vector fields use them)
    term = MechanicalTerm.of(problem, t0)
    factor, f_ext = term.factor, term.f_ext

    if symplectic:
        terms = (
            diffrax.ODETerm(lambda t, v, args: v),
            diffrax.ODETerm(lambda t, u, args: _acceleration(problem, factor, f_ext, t, u, jnp.zeros_like(u))[0]),
        )
        y0 = (u0, v0)
        unpack = lambda y: (y[0], y[1], jnp.zeros(()))
    elif implicit:
        terms = term
        y0 = (u0, v0, jnp.zeros(()))
        unpack = lambda y: y
    else:

        def vf(t, y, args):
            u, v, _ = y
            a, rate = _acceleration(problem, factor, f_ext, t, u, v)
            return v, a, rate

        terms = diffrax.ODETerm(vf)
        y0 = (u0, v0, jnp.zeros(()))
        unpack = lambda y: y

    def broken(t, y, args, **kwargs):
        u, v, e = unpack(y)
        finite = jnp.all(jnp.isfinite(u)) & jnp.all(jnp.isfinite(v)) & jnp.isfinite(e)
        X = problem.X(jnp.where(finite, u, u0), t)
        return (~finite) | (min_jacobian(problem.rod, X) <= jacobian_floor)

    sol = diffrax.diffeqsolve(
        terms, solver, t0, t1, dt0, y0,
        saveat=diffrax.SaveAt(ts=ts, t1=True, solver_state=implicit),
        stepsize_controller=controller,
        event=diffrax.Event(broken),
        max_steps=max_steps,
        throw=False,
        adjoint=adjoint,
        progress_meter=meter,
    )
    u, v, e = unpack(sol.ys)
    saved = jnp.isfinite(sol.ts) & jnp.all(jnp.isfinite(u), axis=1)
    safe = lambda a, a0: jnp.where(saved.reshape((-1,) + (1,) * (a.ndim - 1)), a, a0)
    ts_safe = safe(sol.ts, t0)
    diag = jax.vmap(lambda t, uu, vv, ee: _diagnostics(problem, t, uu, vv, ee))(
        ts_safe, safe(u, u0), safe(v, v0), safe(e, 0.0)
    )
    # a row is valid when its state and energies are finite (the state at which an event
    # stopped the run may have J <= 0: its energy is +inf)
    saved = saved & jnp.isfinite(diag["total"])
    diag = {k: jnp.where(saved.reshape((-1,) + (1,) * (x.ndim - 1)), x, jnp.inf) for k, x in diag.items()}
    t_reached = jnp.max(jnp.where(jnp.isfinite(sol.ts), sol.ts, -jnp.inf))
    # the final row is t_reached; a stop by the event is diagnosed from that state
    u_last, v_last = u[-1], v[-1]
    finite_last = jnp.all(jnp.isfinite(u_last)) & jnp.all(jnp.isfinite(v_last))
    stopped = sol.result == diffrax.RESULTS.event_occurred
    code = DYNAMICS_RESULTS.where(
        stopped,
        DYNAMICS_RESULTS.where(finite_last, DYNAMICS_RESULTS.element_inverted, DYNAMICS_RESULTS.nonfinite_state),
        DYNAMICS_RESULTS.promote(sol.result),
    )
    if implicit:
        code = DYNAMICS_RESULTS.where(sol.result == diffrax.RESULTS.dt_min_reached,
                                      DYNAMICS_RESULTS.newton_failed, code)
        iterations = sol.solver_state.iterations
    else:
        iterations = jnp.zeros((), jnp.int32)
    completed = (sol.result == diffrax.RESULTS.successful) & (t_reached == t1)
    return Trajectory(
        ts=sol.ts, saved=saved, t_reached=t_reached, steps=sol.stats["num_accepted_steps"],
        rejected_steps=sol.stats["num_rejected_steps"], result=code, completed=completed, newton_iterations=iterations,
        dt=jnp.asarray(jnp.nan if dt0 is None else dt0, jnp.float64), method=_method_name(solver), **diag,
    )


def implicit_solver(tol=1e-6):
    """`diffrax.Kvaerno5` (L-stable, implicit) for stiff runs, with its chord iteration
    converged to `tol` instead of the step controller's tolerances: with diffrax's default
    the iteration is asked for ~1e-10 absolute on states of O(1-10^2) in SI units, fails on
    round-off, and the controller shrinks the step by two orders of magnitude."""
    return diffrax.Kvaerno5(root_finder=diffrax.VeryChord(rtol=tol, atol=tol))


def default_dynamics_solver():
    """`diffrax.Tsit5` (adaptive explicit, 5th order): what ``solver="auto"`` picks for
    runs short against the highest period."""
    return diffrax.Tsit5()


METHODS = ("auto", "generalized-alpha", "energy-conserving", "symplectic-euler", "tsit5", "triple-jump")
"""The integrator names `simulate` and problem files accept (`solver_named`)."""
AUTO_EXPLICIT_STEPS = 20_000  # "auto" goes implicit when an explicit run would take more
EXPLICIT_STABILITY = 3.0  # |w h| an explicit step stands (Tsit5 ~3.4, symplectic Euler 2)
STEPS_PER_PERIOD = 40  # "auto"'s implicit step: T1 / 40 (period error ~ (w h)^2/12 = 2e-3)


def solver_named(method: str, rho_inf: float = 0.8) -> diffrax.AbstractSolver:
    """The solver of a method name (the CLI's and problem files' ``method``):
    ``"generalized-alpha"`` (`GeneralizedAlpha` with `rho_inf`), ``"energy-conserving"``
    (`EnergyMomentum`), ``"symplectic-euler"`` (`diffrax.SemiImplicitEuler`), ``"tsit5"``,
    ``"triple-jump"`` (`TripleJump`, fourth order)."""
    table = {"generalized-alpha": lambda: GeneralizedAlpha(rho_inf=rho_inf), "energy-conserving": EnergyMomentum,
             "symplectic-euler": diffrax.SemiImplicitEuler, "tsit5": diffrax.Tsit5, "triple-jump": TripleJump}
    if method not in table:
        raise ValueError(f"method must be one of {', '.join(METHODS)}; got {method!r}")
    return table[method]()


@eqx.filter_jit
def _omega_max(problem: _Problem, u, t, iterations: int = 40):
    """A power-iteration estimate of the highest frequency ``sqrt(lambda_max(M^-1 K))``
    [rad/s] of the free components at ``(u, t)`` (a lower bound, close after 40
    iterations: the top of a rod's spectrum is a dense band of section modes)."""
    factor = _local_mass_factor(problem, t)
    zero = jnp.zeros_like(problem.rod.reference.nodes)
    b = problem.boundary

    def op(x):
        kx = -jax.jvp(lambda w: local_forces(problem, zero, t, w, jnp.zeros_like(w))[0], (u,), (x,))[1]
        return factor.solve(kx.reshape(-1, 9, 1)).reshape(-1)[b.free_index]

    x0 = jnp.sin(1.0 + jnp.arange(u.shape[0], dtype=jnp.float64) * 0.7548776662)

    def body(x, _):
        y = op(x)
        return y / jnp.linalg.norm(y), jnp.linalg.norm(y)

    _, lam = jax.lax.scan(body, x0 / jnp.linalg.norm(x0), None, length=iterations)
    return jnp.sqrt(lam[-1])


RIGID_MODE_RATIO = 1e-13
"""A mode whose ``w^2`` is below this fraction of the highest is a rigid motion: a rigid
mode's ``w^2`` is round-off (~1e-16 of the highest), while a slender rod's first bending
mode sits far above it (L0/H = 100, N = 8: 8e-9)."""


def _auto_step(rod, boundary, X0, lam, save_dt, w_max):
    """``min(save_dt, T1 / STEPS_PER_PERIOD)`` with ``T1`` the period of the lowest
    non-rigid mode at ``X0`` (`natural_frequencies`)."""
    k = min(boundary.n_free, 8)
    w2 = np.asarray(natural_frequencies(rod, boundary, X0, lam, modes=k).omega2)
    # (a threshold of 1e-8 took a slender rod's first bending mode for a rigid one, and
    # so stepped at a fortieth of the second mode's period)
    elastic = w2[w2 > RIGID_MODE_RATIO * w_max**2]
    if elastic.size == 0:
        return save_dt
    return min(save_dt, 2.0 * np.pi / np.sqrt(elastic[0]) / STEPS_PER_PERIOD)


def _problem(rod, boundary, damping, rayleigh, load, motion, end_motion) -> _Problem:
    """The equations of motion of `simulate`'s arguments (histories wrapped, end motions
    checked, the static flags decided)."""
    end_motions = clamped_motions(end_motion, boundary)
    moving = callable(motion) or bool(end_motions)
    return _Problem(
        rod=rod, boundary=boundary, damping=damping, rayleigh=rayleigh,
        load=_as_history(load, "load"), motion=_as_history(motion, "motion"),
        moving=moving, damped=not damping.is_zero,
        rayleigh_damped=not rayleigh.is_zero, scalar_mass=_mass_structure_is_scalar(rod, boundary),
        end_motions=end_motions,
        hessian_tangent=hessian_tangent_applies(boundary, moving=moving, damped=not damping.is_zero,
                                                rayleigh=rayleigh),
    )


def simulate(
    rod: Rod,
    boundary: Boundary,
    *,
    t1,
    X0: Directors | None = None,
    V0: Directors | None = None,
    t0=0.0,
    ts=None,
    n_save: int = 201,
    dt0=None,
    solver: diffrax.AbstractSolver | str | None = None,
    rtol: float = 1e-8,
    atol: float = 1e-12,
    stepsize_controller: diffrax.AbstractStepSizeController | None = None,
    damping: Damping | None = None,
    rayleigh: Rayleigh | None = None,
    load=None,
    motion=None,
    end_motion=None,
    max_steps: int = 1_000_000,
    jacobian_floor: float = 0.01,
    adjoint: diffrax.AbstractAdjoint | None = None,
    progress: bool | str | diffrax.AbstractProgressMeter = False,
    throw: bool = True,
) -> Trajectory:
    """Integrate the equations of motion (147)-(148) from ``t0`` to ``t1``.

    Arguments:
        rod: the rod (material, constants, inertia preset, density).
        boundary: constraints, dead loads and body force (`Boundary`).
        t1: final time [s] (> t0).
        X0: initial nodal directors (N+1, 3, 3); default the reference.  Its prescribed
            components are replaced by the boundary's values at ``motion(t0)``.
        V0: initial nodal director rates (N+1, 3, 3) [m/s, 1/s]; default zero.  Only
            the free components are used.
        t0: initial time [s].
        ts: times to save (increasing, in [t0, t1]); default `n_save` equally spaced.
        dt0: the step of a fixed-step or implicit solver, the first step of an adaptive
            one [s]; required for `diffrax.SemiImplicitEuler`.
        solver: ``"auto"`` (default, also ``None``), a name of `METHODS`, or a diffrax
            solver.  ``"auto"`` estimates the highest frequency ``w_max`` at ``X0``: if an
            explicit run would take more than `AUTO_EXPLICIT_STEPS` steps
            (``(t1 - t0) w_max / 3``) it takes `GeneralizedAlpha` (``rho_inf = 0.8``) with
            `dt0`, or by default ``min(save interval, T1 / 40)`` (``T1`` the lowest elastic
            period at ``X0``), else `diffrax.Tsit5`; under a JAX transformation (values
            not concrete) it takes `GeneralizedAlpha` when `dt0` is given, else Tsit5.
            `Trajectory.method` and `Trajectory.dt` say what was used.  The implicit
            `GeneralizedAlpha` and `EnergyMomentum` (energy and momenta conserved; fixed
            constraints) take steps far above ``2 / w_max``; `diffrax.SemiImplicitEuler()`
            is symplectic (undamped runs, no rotating frames); `implicit_solver()`
            (Kvaerno5 with a suitable chord tolerance) is diffrax's stiff solver.
        rtol, atol: tolerances of the default PID controller (atol in SI units).
        stepsize_controller: overrides the default (`diffrax.PIDController` for adaptive
            solvers, `diffrax.ConstantStepSize` for fixed-step ones, `NewtonStepHalving`
            for the implicit ones: steps of at most ``dt0`` ending on the save times, halved
            where Newton fails).
        damping: the dissipative couples of (41) (`Damping`); default none.
        rayleigh: Rayleigh damping ``alpha M + beta K`` (`Rayleigh`); default none.
        load: load factor of the dead loads and body force: a scalar or a callable
            ``t -> scalar`` (default 1).
        motion: factor of the prescribed motion (`Boundary.full`'s load factor): a scalar
            or a callable ``t -> scalar`` (default 1).
        end_motion: a `ClampedMotion` (or a sequence of them, one per node): the rigid
            motion of a clamped node's section in time (translation and rotation tables).
        max_steps: step budget of diffrax.
        jacobian_floor: the run stops (`DYNAMICS_RESULTS.element_inverted`) when an
            element's ``J`` or ``det Fbar`` falls to this value: an adaptive solver rejects
            steps into ``J <= 0`` (the rates are NaN there), so it would otherwise creep
            towards the inversion with ever smaller steps.
        adjoint: how `jax.grad` differentiates the solve: diffrax's
            `RecursiveCheckpointAdjoint` (default, reverse mode), `ForwardMode` for `jax.jvp`
            and `jax.jacfwd` (cheaper for few parameters), or `BacksolveAdjoint`.  The
            implicit solvers' Newton solves are differentiated by the implicit function
            theorem.
        progress: ``True`` shows diffrax's text progress meter, ``"tqdm"`` its tqdm bar (for a
            notebook); any `diffrax.AbstractProgressMeter` is used as given.
        throw: raise when the run did not reach ``t1`` (use ``throw=False`` under vmap).

    Returns:
        A `Trajectory`: saved states, energies, momenta, the time reached, a result code,
        the method and step used.
    """
    require_x64()
    meter = _progress_meter(progress)
    boundary.check(rod.reference)
    boundary.refuse_joints("simulate")
    if boundary.held_loads is not None:
        raise ValueError("simulate: the boundary has held loads (load(..., ramp=False)); in dynamics every dead "
                         "load follows the load history `load` (give them as ramped loads)")
    damping = Damping() if damping is None else damping
    rayleigh = Rayleigh() if rayleigh is None else rayleigh
    check_positive("density", rod.density)
    t0c, t1c = concrete(t0), concrete(t1)
    if t0c is not None and t1c is not None and not (np.isfinite(t1c) and t1c > t0c):
        raise ValueError(f"t1 must be finite and > t0 = {float(t0c)}, got {t1!r}")
    if dt0 is not None:
        check_positive("dt0", dt0)
    if boundary.n_free == 0:
        raise ValueError("the boundary prescribes every component: nothing moves")
    shape = tuple(rod.reference.nodes.shape)
    X0 = rod.reference.nodes if X0 is None else jnp.asarray(X0, jnp.float64)
    V0 = jnp.zeros(shape) if V0 is None else jnp.asarray(V0, jnp.float64)
    for name, arr in (("X0", X0), ("V0", V0)):
        if tuple(arr.shape) != shape:
            raise ValueError(f"{name} must have shape {shape}, got {tuple(arr.shape)}")
        c = concrete(arr)
        if c is not None and not np.all(np.isfinite(c)):
            raise ValueError(f"{name} must be finite")
    problem = _problem(rod, boundary, damping, rayleigh, load, motion, end_motion)
    t0 = jnp.asarray(t0, jnp.float64)
    t1 = jnp.asarray(t1, jnp.float64)
    if ts is None:
        if not (isinstance(n_save, int) and n_save >= 2):
            raise ValueError(f"n_save must be an integer >= 2, got {n_save!r}")
        ts = jnp.linspace(t0, t1, n_save)
    ts = jnp.asarray(ts, jnp.float64)
    tsc = concrete(ts)
    if tsc is not None and t0c is not None and t1c is not None:
        if tsc.ndim != 1 or np.any(np.diff(tsc) < 0) or tsc[0] < t0c or tsc[-1] > t1c:
            raise ValueError("ts must be an increasing 1-D array inside [t0, t1]")
    lam0 = problem.motion(t0)
    u0 = boundary.reduce(X0, lam0)
    # rates of the free local components: v = A^T (Xdot - dX/dt at fixed u)
    _, Xt, _ = problem.X_and_rate(u0, jnp.zeros_like(u0), t0)
    v0 = jnp.einsum("njab,njb->nja", boundary.frames_at(lam0), V0 - Xt).reshape(-1)[boundary.free_index]
    solver, dt0 = _choose_solver(solver, problem, u0, t0c, t1c, tsc, dt0, X0)
    symplectic = isinstance(solver, diffrax.SemiImplicitEuler)
    implicit = isinstance(solver, AbstractMechanicalSolver)
    if symplectic or isinstance(solver, EnergyMomentum):
        name = "SemiImplicitEuler" if symplectic else "EnergyMomentum"
        if symplectic and problem.damped:
            raise ValueError("SemiImplicitEuler integrates undamped runs only; set damping=None")
        if problem.moving:
            raise ValueError(f"{name} integrates fixed constraints only; pass motion=None and "
                             "end_motion=None (GeneralizedAlpha takes prescribed motion)")
        if isinstance(solver, EnergyMomentum) and np.any(np.asarray(boundary.moments) != 0):
            # its discrete gradient is that of the strain energy (a function of the element
            # metric); an end moment's work is not, so energy would not be conserved
            raise ValueError("EnergyMomentum integrates dead loads only; the boundary has end moments "
                             "(GeneralizedAlpha takes them)")
    contact = boundary.contact
    if contact is not None:
        check_feasible(rod, contact, X0, "the initial state X0")
        if contact.has_friction and symplectic:
            raise ValueError("SemiImplicitEuler integrates undamped runs only, and friction dissipates: use "
                             "GeneralizedAlpha, EnergyMomentum or a diffrax solver")
    if (symplectic or implicit) and dt0 is None:
        raise ValueError(f"dt0 is required for the fixed-step {type(solver).__name__}")
    if symplectic and problem.rayleigh_damped:
        raise ValueError("SemiImplicitEuler integrates undamped runs only; set rayleigh=None")
    if stepsize_controller is None:
        if symplectic:
            stepsize_controller = diffrax.ConstantStepSize()
        elif implicit:
            stepsize_controller = NewtonStepHalving(step_ts=ts)
        else:
            check_positive("rtol", rtol)
            check_positive("atol", atol)
            stepsize_controller = diffrax.PIDController(rtol=rtol, atol=atol)
    if dt0 is not None:
        dt0 = jnp.asarray(dt0, jnp.float64)  # traced, so a new step reuses the compilation
    traj = _simulate(problem, u0, v0, t0, t1, ts, dt0, solver, stepsize_controller, max_steps, meter,
                     jnp.asarray(jacobian_floor, jnp.float64),
                     diffrax.RecursiveCheckpointAdjoint() if adjoint is None else adjoint)
    if throw:
        tr = concrete(traj.t_reached)
        if tr is not None and not bool(traj.completed):
            raise RuntimeError(f"simulate stopped at t = {float(tr):.6g} s of t1 = {float(t1):.6g} s: "
                               f"{traj.reason or 'the step budget or step size limit was reached'}")
    return traj


def resolve_solver(rod: Rod, boundary: Boundary, *, t1, solver="auto", t0=0.0, ts=None, dt0=None,
                   X0: Directors | None = None, motion=None, end_motion=None):
    """The integrator and step that `simulate` would take for these arguments (its
    ``"auto"`` choice made once, e.g. for a run split into pieces that must all use the
    choice for the whole span).  Returns ``(solver, dt0)``."""
    X0 = rod.reference.nodes if X0 is None else jnp.asarray(X0, jnp.float64)
    problem = _problem(rod, boundary, Damping(), Rayleigh(), None, motion, end_motion)
    ts = np.linspace(float(t0), float(t1), 2) if ts is None else np.asarray(ts, float)
    u0 = boundary.reduce(X0, problem.motion(t0))
    return _choose_solver(solver, problem, u0, float(t0), float(t1), ts, dt0, X0)


def _choose_solver(solver, problem, u0, t0c, t1c, tsc, dt0, X0):
    """The solver and step of `simulate`'s ``solver`` argument (see there for "auto")."""
    if solver is None:
        solver = "auto"
    if not isinstance(solver, str):
        return solver, dt0
    if solver != "auto":
        return solver_named(solver), dt0
    X0c = concrete(X0)
    if any(v is None for v in (t0c, t1c, tsc, X0c)) or concrete(problem.rod.material.young) is None:
        return (default_dynamics_solver() if dt0 is None else GeneralizedAlpha()), dt0
    w_max = float(_omega_max(problem, u0, jnp.asarray(t0c, jnp.float64)))
    span = float(t1c - t0c)
    if not np.isfinite(w_max) or span * w_max / EXPLICIT_STABILITY <= AUTO_EXPLICIT_STEPS:
        return default_dynamics_solver(), dt0
    if dt0 is None:
        save_dt = float(np.min(np.diff(tsc))) if tsc.size > 1 else span
        save_dt = span if save_dt <= 0 else save_dt
        dt0 = _auto_step(problem.rod, problem.boundary, X0, problem.motion(t0c), save_dt, w_max)
    return GeneralizedAlpha(), dt0
