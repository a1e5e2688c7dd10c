"""Dynamics: the equations of motion (147)-(148) of the free nodal directors, through diffrax.

The unknowns are the free local components ``u`` of a `Boundary` and their rates ``v``.  The
nodal directors are ``X(u, t) = boundary.full(u, motion(t))`` -- affine in ``u``, so the
prescribed components may move in time and the local frames may rotate.  Lagrange's
equations of ``1/2 Xdot . M Xdot - Pi`` give

    ``A^T M A  a = A^T (f_ext - f_int - f_damp - M c)``,   ``A = dX/du``,
    ``c = d^2/ds^2 X(u + s v, t + s)`` at ``s = 0`` (the acceleration with ``a = 0``),

with ``M`` the banded mass operator (147), ``f_int = dE/dX`` (forces by autodiff of the
strain energy), ``f_ext`` the dead loads and the body force (B.2) at load factor
``load(t)`` and ``f_damp`` the dissipative couples (40)-(41).  ``A^T M A`` is ``M`` in the
local frames with the prescribed rows and columns removed; it is solved as a 9x9-block
tridiagonal system (prescribed rows replaced by identity rows), factored once when the
frames do not rotate in time.  Never a dense inverse.

Time integration is `diffrax.diffeqsolve`: `diffrax.Tsit5` with a PID controller by
default, `diffrax.SemiImplicitEuler` (symplectic, fixed step) for long undamped runs, or an
implicit solver such as `diffrax.Kvaerno5` for stiff cases.  A diffrax `Event` stops the
run when an element inverts (``J <= 0``) or the state stops being finite.
"""

from collections.abc import Callable

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float, Int

from ._boundary import Boundary
from ._custom_types import Directors
from ._damping import Damping, damping_forces, dissipation_rate
from ._mass import mass_operator
from ._misc.linalg import block_tridiagonal_factor
from ._misc.validate import check_positive, concrete, require_x64
from ._model.energy import strain_energy
from ._model.kinematics import director_velocities, element_directors
from ._model.rod import Rod
from ._potential import external_work, min_jacobian
from ._solution import DYNAMICS_RESULTS


def kinetic_energy(rod: Rod, Xdot: Directors) -> Float[Array, ""]:
    """``sum_e 1/2 m y^{ij} w_i . w_j`` [J] (11a)."""
    w = director_velocities(Xdot, rod.reference)
    return 0.5 * jnp.einsum("n,nij,nia,nja->", rod.mass, rod.inertia, w, w)


def linear_momentum(rod: Rod, Xdot: Directors) -> Float[Array, "3"]:
    """``sum_e m y^{0j} w_j`` [kg m/s] (5b with i = 0)."""
    w = director_velocities(Xdot, rod.reference)
    return jnp.einsum("n,nj,nja->a", rod.mass, rod.inertia[:, 0, :], w)


def angular_momentum(rod: Rod, X: Directors, Xdot: Directors) -> Float[Array, "3"]:
    """``sum_e sum_ij d_i x m y^{ij} w_j`` about the origin [kg m^2/s] (7)."""
    L = rod.reference.elements.length
    d, w = element_directors(X, L), element_directors(Xdot, L)
    mw = jnp.einsum("n,nij,nja->nia", rod.mass, rod.inertia, w)
    return jnp.sum(jnp.cross(d, mw), axis=(0, 1))


class _Constant(eqx.Module):
    """A constant history ``t -> value`` (the value is traced: new values reuse the
    compilation)."""

    value: Float[Array, ""]

    def __call__(self, t):
        return self.value


def _as_history(f, name) -> Callable:
    if f is None:
        return _Constant(jnp.asarray(1.0))
    if callable(f):
        return f  # a user function: keyed by identity, pass the same object to reuse
    value = jnp.asarray(f, jnp.float64)
    if value.shape != ():
        raise ValueError(f"{name} must be a scalar or a callable t -> scalar, got shape {value.shape}")
    return _Constant(value)


class _Problem(eqx.Module):
    rod: Rod
    boundary: Boundary
    damping: Damping
    load: Callable
    motion: Callable
    moving: bool = eqx.field(static=True)  # prescribed components or frames move in time
    damped: bool = eqx.field(static=True)
    scalar_mass: bool = eqx.field(static=True)  # 9 decoupled tridiagonal systems (see below)

    def X(self, u, t):
        return self.boundary.full(u, self.motion(t))

    def X_and_rate(self, u, v, t):
        """``X``, ``Xdot`` and ``c`` (the acceleration of X when ``udot = 0``)."""
        if not self.moving:
            b = self.boundary
            R = b.frames_at(self.motion(t))
            rate = jnp.zeros(b.start.size).at[b.free_index].set(v).reshape(b.start.shape)
            Xdot = jnp.einsum("njab,nja->njb", R, rate)
            return self.X(u, t), Xdot, jnp.zeros_like(Xdot)

        def rate(s):
            return jax.jvp(lambda r: self.X(u + r * v, t + r), (s,), (jnp.ones_like(s),))[1]

        zero = jnp.zeros_like(jnp.asarray(t, jnp.float64))
        Xdot, c = jax.jvp(rate, (zero,), (jnp.ones_like(zero),))
        return self.X(u, t), Xdot, c


class _ScalarMass(eqx.Module):
    """``A^T M A`` as 9 scalar tridiagonal systems, one per (director family, axis): valid
    when the families decouple (``y^{ij}`` couples no two families, e.g. straight rods
    with symmetric sections) and the local frames are the global axes."""

    dl: Float[Array, "9 n"]
    d: Float[Array, "9 n"]
    du: Float[Array, "9 n"]

    def solve(self, rhs):  # rhs (n, 9, 1) -> (n, 9, 1)
        b = jnp.transpose(rhs, (1, 0, 2))
        x = jax.lax.linalg.tridiagonal_solve(self.dl, self.d, self.du, b)
        return jnp.transpose(x, (1, 0, 2))


def _scalar_mass_factor(problem: _Problem):
    b = problem.boundary
    mass = mass_operator(problem.rod)
    n = b.n_nodes
    fam_d = jnp.repeat(jnp.diagonal(mass.diag, axis1=1, axis2=2), 3, axis=1).T  # (9, n)
    fam_u = jnp.repeat(jnp.diagonal(mass.upper, axis1=1, axis2=2), 3, axis=1).T  # (9, n-1)
    free = jnp.asarray(~b.fixed.reshape(n, 9), jnp.float64).T  # (9, n)
    d = fam_d * free + (1.0 - free)
    up = fam_u * free[:, :-1] * free[:, 1:]
    zero = jnp.zeros((9, 1))
    return _ScalarMass(dl=jnp.concatenate([zero, up], 1), d=d, du=jnp.concatenate([up, zero], 1))


def _mass_structure_is_scalar(rod: Rod, boundary: Boundary) -> bool:
    mass = mass_operator(rod)
    vals = [concrete(a) for a in (mass.diag, mass.upper, boundary.frame, boundary.rotation)]
    if any(v is None for v in vals):
        return False
    diag, upper, frame, rotation = vals
    off = lambda a: a - np.einsum("nii->ni", a)[:, :, None] * np.eye(3)
    scale = np.abs(diag).max()
    return bool(np.abs(off(diag)).max() <= 1e-14 * scale and np.abs(off(upper)).max() <= 1e-14 * scale
                and np.array_equal(frame, np.broadcast_to(np.eye(3), frame.shape))
                and not np.any(rotation))


def _local_mass_factor(problem: _Problem, t):
    """Factor ``A^T M A`` as a 9x9-block tridiagonal matrix in the local frames."""
    if problem.scalar_mass:
        return _scalar_mass_factor(problem)
    b = problem.boundary
    mass = mass_operator(problem.rod)
    R = b.frames_at(problem.motion(t))  # (n, 3, 3, 3) [node, director, local, xyz]
    n = R.shape[0]
    diag = jnp.einsum("njl,njac,nlbc->njalb", mass.diag, R, R).reshape(n, 9, 9)
    upper = jnp.einsum("njl,njac,nlbc->njalb", mass.upper, R[:-1], R[1:]).reshape(n - 1, 9, 9)
    free = jnp.asarray(~b.fixed.reshape(n, 9), jnp.float64)
    diag = diag * free[:, :, None] * free[:, None, :] + jax.vmap(jnp.diag)(1.0 - free)
    upper = upper * free[:-1, :, None] * free[1:, None, :]
    return block_tridiagonal_factor(diag, upper)


def _acceleration(problem: _Problem, factor, f_ext_unit, t, u, v):
    """Free accelerations ``a`` and the dissipation rate at ``(t, u, v)``.

    ``f_ext_unit`` is the nodal external force at load factor 1 (the work of dead loads and
    the body force is linear in X).
    """
    rod, b = problem.rod, problem.boundary
    X, Xdot, c = problem.X_and_rate(u, v, t)
    energy, f_int = jax.value_and_grad(strain_energy, argnums=1)(rod, X)
    # J <= 0 somewhere (energy +inf): NaN rates, so an adaptive step into it is rejected
    f = jnp.where(jnp.isfinite(energy), problem.load(t) * f_ext_unit - f_int, jnp.nan)
    if problem.damped:
        f = f - damping_forces(rod, problem.damping, X, Xdot)
        rate = dissipation_rate(rod, problem.damping, X, Xdot)
    else:
        rate = jnp.zeros(())
    if problem.moving:
        f = f - mass_operator(rod).mv(c)
        factor = _local_mass_factor(problem, t)
    R = b.frames_at(problem.motion(t))
    f_loc = jnp.einsum("njab,njb->nja", R, f).reshape(-1)
    f_loc = jnp.zeros_like(f_loc).at[b.free_index].set(f_loc[b.free_index])
    a = factor.solve(f_loc.reshape(-1, 9, 1)).reshape(-1)
    return a[b.free_index], rate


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
        dissipated: (n,) energy dissipated since t0 (integral of (39)) [J].
        total: (n,) ``kinetic + strain + load_potential + dissipated``: constant for
            constant loads and no prescribed motion.
        momentum: (n, 3) linear momentum [kg m/s].
        angular_momentum: (n, 3) angular momentum about the origin (7) [kg m^2/s].
        saved: (n,) rows that were reached.
        t_reached: time reached [s] (``t1`` when successful).
        steps: accepted time steps.
        result: a `RESULTS` code (`RESULTS[result]` or `reason` explains it).
        completed: True when ``t1`` was reached with a valid state.
    """

    ts: Float[Array, " n"]
    X: Float[Array, "n nodes 3 3"]
    V: Float[Array, "n nodes 3 3"]
    kinetic: Float[Array, " n"]
    strain: Float[Array, " n"]
    load_potential: Float[Array, " n"]
    dissipated: Float[Array, " n"]
    total: Float[Array, " n"]
    momentum: Float[Array, "n 3"]
    angular_momentum: Float[Array, "n 3"]
    saved: Bool[Array, " n"]
    t_reached: Float[Array, ""]
    steps: Int[Array, ""]
    result: DYNAMICS_RESULTS
    completed: Bool[Array, ""]

    @property
    def reason(self) -> str:
        return DYNAMICS_RESULTS[self.result]


def _diagnostics(problem: _Problem, t, u, v, e):
    X, Xdot, _ = problem.X_and_rate(u, v, t)
    rod, b = problem.rod, problem.boundary
    kin = kinetic_energy(rod, Xdot)
    se = strain_energy(rod, X)
    lp = -external_work(rod, b, X, problem.load(t))
    return dict(
        X=X, V=Xdot, kinetic=kin, strain=se, load_potential=lp, dissipated=e,
        total=kin + se + lp + e, momentum=linear_momentum(rod, Xdot),
        angular_momentum=angular_momentum(rod, X, Xdot),
    )


@eqx.filter_jit
def _simulate(problem, u0, v0, t0, t1, ts, dt0, solver, controller, max_steps, progress,
              jacobian_floor, adjoint):
    symplectic = isinstance(solver, diffrax.SemiImplicitEuler)
    factor = _local_mass_factor(problem, t0)
    f_ext = jax.grad(lambda Y: external_work(problem.rod, problem.boundary, Y, 1.0))(
        problem.rod.reference.nodes)

    if symplectic:
        terms = (
            diffrax.ODETerm(lambda t, v, args: v),
            diffrax.ODETerm(lambda t, u, args: _acceleration(problem, factor, f_ext, t, u, jnp.zeros_like(u))[0]),
        )
        y0 = (u0, v0)
        unpack = lambda y: (y[0], y[1], jnp.zeros(()))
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
        saveat=diffrax.SaveAt(ts=ts, t1=True),
        stepsize_controller=controller,
        event=diffrax.Event(broken),
        max_steps=max_steps,
        throw=False,
        adjoint=adjoint,
        progress_meter=diffrax.TextProgressMeter() if progress else diffrax.NoProgressMeter(),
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
    completed = (sol.result == diffrax.RESULTS.successful) & (t_reached == t1)
    return Trajectory(
        ts=sol.ts, saved=saved, t_reached=t_reached, steps=sol.stats["num_accepted_steps"],
        result=code, completed=completed, **diag,
    )


def implicit_solver(tol=1e-6):
    """`diffrax.Kvaerno5` (L-stable, implicit) for stiff runs, with its chord iteration
    converged to `tol` instead of the step controller's tolerances: with diffrax's default
    the iteration is asked for ~1e-10 absolute on states of O(1-10^2) in SI units, fails on
    round-off, and the controller shrinks the step by two orders of magnitude."""
    return diffrax.Kvaerno5(root_finder=diffrax.VeryChord(rtol=tol, atol=tol))


def default_dynamics_solver():
    """`diffrax.Tsit5` (adaptive explicit, 5th order)."""
    return diffrax.Tsit5()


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
    solver: diffrax.AbstractSolver | None = None,
    rtol: float = 1e-8,
    atol: float = 1e-12,
    stepsize_controller: diffrax.AbstractStepSizeController | None = None,
    damping: Damping | None = None,
    load=None,
    motion=None,
    max_steps: int = 1_000_000,
    jacobian_floor: float = 0.01,
    adjoint: diffrax.AbstractAdjoint | None = None,
    progress: bool = False,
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
        dt0: initial (or, for fixed-step solvers, the) step [s]; required for
            `diffrax.SemiImplicitEuler`.
        solver: a diffrax solver: default `diffrax.Tsit5`; `diffrax.SemiImplicitEuler()`
            is symplectic (undamped runs, no rotating frames); `implicit_solver()`
            (Kvaerno5 with a suitable chord tolerance) for stiff cases.
        rtol, atol: tolerances of the default PID controller (atol in SI units).
        stepsize_controller: overrides the default (`diffrax.PIDController` for adaptive
            solvers, `diffrax.ConstantStepSize` for fixed-step ones).
        damping: the dissipative couples of (41) (`Damping`); default none.
        load: load factor of the dead loads and body force: a scalar or a callable
            ``t -> scalar`` (default 1).
        motion: factor of the prescribed motion (`Boundary.full`'s load factor): a scalar
            or a callable ``t -> scalar`` (default 1).
        max_steps: step budget of diffrax.
        jacobian_floor: the run stops (`DYNAMICS_RESULTS.element_inverted`) when an
            element's ``J`` or ``det Fbar`` falls to this value: an adaptive solver rejects
            steps into ``J <= 0`` (the rates are NaN there), so it would otherwise creep
            towards the inversion with ever smaller steps.
        adjoint: how `jax.grad` differentiates the solve: diffrax's
            `RecursiveCheckpointAdjoint` (default, reverse mode), `ForwardMode` for `jax.jvp`
            and `jax.jacfwd` (cheaper for few parameters), or `BacksolveAdjoint`.
        progress: show diffrax's text progress meter.
        throw: raise when the run did not reach ``t1`` (use ``throw=False`` under vmap).

    Returns:
        A `Trajectory`: saved states, energies, momenta, the time reached and a result code.
    """
    require_x64()
    boundary.check(rod.reference)
    damping = Damping() if damping is None else damping
    check_positive("density", rod.density)
    t0c, t1c = concrete(t0), concrete(t1)
    if t0c is not None and t1c is not None and not (np.isfinite(t1c) and t1c > t0c):
        raise ValueError(f"t1 must be finite and > t0 = {float(t0c)}, got {t1!r}")
    if dt0 is not None:
        check_positive("dt0", dt0)
        dt0 = jnp.asarray(dt0, jnp.float64)  # traced, so a new step reuses the compilation
    if boundary.n_free == 0:
        raise ValueError("the boundary prescribes every component: nothing moves")
    shape = tuple(rod.reference.nodes.shape)
    X0 = rod.reference.nodes if X0 is None else jnp.asarray(X0, jnp.float64)
    V0 = jnp.zeros(shape) if V0 is None else jnp.asarray(V0, jnp.float64)
    for name, arr in (("X0", X0), ("V0", V0)):
        if tuple(arr.shape) != shape:
            raise ValueError(f"{name} must have shape {shape}, got {tuple(arr.shape)}")
    solver = default_dynamics_solver() if solver is None else solver
    symplectic = isinstance(solver, diffrax.SemiImplicitEuler)
    problem = _Problem(
        rod=rod, boundary=boundary, damping=damping,
        load=_as_history(load, "load"), motion=_as_history(motion, "motion"),
        moving=callable(motion), damped=not damping.is_zero,
        scalar_mass=_mass_structure_is_scalar(rod, boundary),
    )
    if symplectic:
        if problem.damped:
            raise ValueError("SemiImplicitEuler integrates undamped runs only; set damping=None")
        if problem.moving:
            raise ValueError("SemiImplicitEuler integrates fixed constraints only; pass motion=None")
        if dt0 is None:
            raise ValueError("dt0 is required for the fixed-step SemiImplicitEuler")
    if stepsize_controller is None:
        if symplectic:
            stepsize_controller = diffrax.ConstantStepSize()
        else:
            check_positive("rtol", rtol)
            check_positive("atol", atol)
            stepsize_controller = diffrax.PIDController(rtol=rtol, atol=atol)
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
    traj = _simulate(problem, u0, v0, t0, t1, ts, dt0, solver, stepsize_controller, max_steps, progress,
                     jnp.asarray(jacobian_floor, jnp.float64),
                     diffrax.RecursiveCheckpointAdjoint() if adjoint is None else adjoint)
    if throw:
        tr = concrete(traj.t_reached)
        if tr is not None and not bool(traj.completed):
            raise RuntimeError(f"simulate stopped at t = {float(tr):.6g} s of t1 = {float(t1):.6g} s: "
                               f"{traj.reason or 'the step budget or step size limit was reached'}")
    return traj
