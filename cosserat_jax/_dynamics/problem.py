"""The equations of motion (147)-(148) of the free nodal directors: the problem a time
integrator sees.

The unknowns are the free local components ``u`` of a `Boundary` and their rates ``v``.  The
nodal directors are ``X(u, t) = boundary.full(u, motion(t))`` -- affine in ``u``, so the
prescribed components may move in time and the local frames may rotate.  Lagrange's
equations of ``1/2 Xdot . M Xdot - Pi`` give

    ``A^T M A  a = A^T (f_ext - f_int - f_damp - M c)``,   ``A = dX/du``,
    ``c = d^2/ds^2 X(u + s v, t + s)`` at ``s = 0`` (the acceleration with ``a = 0``),

with ``M`` the banded mass operator (147), ``f_int = dE/dX`` (forces by autodiff of the
strain energy), ``f_ext`` the dead loads and the body force (B.2) at load factor
``load(t)`` and ``f_damp`` the dissipative couples (40)-(41) and Rayleigh's.  ``A^T M A`` is
``M`` in the local frames with the prescribed rows and columns removed; it is solved as a
9x9-block tridiagonal system (prescribed rows replaced by identity rows), factored once
when the frames do not rotate in time.  Never a dense inverse.
"""

from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._boundary import Boundary, moment_work, rotation_matrix
from .._contact import contact_energy, friction_forces
from .._custom_types import Directors
from .._damping import Damping, Rayleigh, damping_forces, dissipation_rate, rayleigh_forces
from .._mass import local_mass_blocks, mass_operator
from .._misc.linalg import block_tridiagonal_factor
from .._misc.validate import concrete
from .._model.energy import strain_energy
from .._model.kinematics import director_velocities, element_directors
from .._model.rod import Rod
from .._potential import gravity_work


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


class PiecewiseLinear(eqx.Module):
    """A history ``t -> value`` linear between the rows of a table and constant outside it
    (the table is traced: new values reuse the compilation).

    Attributes:
        ts: (n,) strictly increasing times [s].
        values: (n,) values at those times.
    """

    ts: Float[Array, " n"]
    values: Float[Array, " n"]

    def __check_init__(self):
        ts = concrete(self.ts)
        if ts is not None and (np.ndim(ts) != 1 or np.any(np.diff(ts) <= 0)):
            raise ValueError("PiecewiseLinear: ts must be a strictly increasing 1-D table of times")

    def __call__(self, t):
        return jnp.interp(t, self.ts, self.values)


class ClampedMotion(eqx.Module):
    """A prescribed rigid motion of a clamped node's section: its centroid translated by
    ``x(t)`` and the section turned about its centroid by the rotation vector ``r(t)``,
    both linear between the rows of a table and constant outside it (the table is traced:
    new values reuse the compilation).

    At time ``t`` the node's directors are ``d0* = D0 + x(t)``, ``d_alpha* = exp([r(t)]_x)
    D_alpha`` with ``D`` the node's held directors (`Boundary`'s prescribed values).  The
    node must be clamped (all nine components prescribed).

    Attributes:
        node: the node index (negative counts from the end); static.
        ts: (k,) strictly increasing times [s].
        translation: (k, 3) centroid displacements [m].
        rotation: (k, 3) rotation vectors of the section [rad].
    """

    node: int = eqx.field(static=True)
    ts: Float[Array, " k"]
    translation: Float[Array, "k 3"]
    rotation: Float[Array, "k 3"]

    def __check_init__(self):
        ts = concrete(self.ts)
        if ts is not None and (np.ndim(ts) != 1 or np.size(ts) < 1 or np.any(np.diff(ts) <= 0)):
            raise ValueError("ClampedMotion: ts must be a strictly increasing 1-D table of times")
        k = np.shape(self.ts)[0]
        for name in ("translation", "rotation"):
            value = getattr(self, name)
            if np.shape(value) != (k, 3):
                raise ValueError(f"ClampedMotion: {name} must have shape ({k}, 3), got {np.shape(value)}")
            c = concrete(value)
            if c is not None and not np.all(np.isfinite(c)):
                raise ValueError(f"ClampedMotion: {name} must be finite")

    def pose(self, t) -> tuple[Float[Array, "3"], Float[Array, "3"]]:
        """``(x(t), r(t))``: the translation [m] and rotation vector [rad] at ``t``."""
        interp = lambda col: jnp.interp(t, self.ts, col)
        return jax.vmap(interp, in_axes=1)(self.translation), jax.vmap(interp, in_axes=1)(self.rotation)

    def __call__(self, t, held: Directors) -> Float[Array, "3 3"]:
        """The node's directors (3, 3) at ``t`` from its held directors ``held`` (3, 3)."""
        x, r = self.pose(t)
        R = rotation_matrix(r)
        return jnp.concatenate([held[:1] + x, held[1:] @ R.T], axis=0)


def clamped_motions(motions, boundary: Boundary) -> tuple:
    """`simulate`'s ``end_motion`` as a tuple of `ClampedMotion` with non-negative nodes,
    checked against ``boundary`` (each node clamped, no node twice)."""
    if motions is None:
        return ()
    motions = (motions,) if isinstance(motions, ClampedMotion) else tuple(motions)
    out, seen = [], set()
    for m in motions:
        if not isinstance(m, ClampedMotion):
            raise ValueError(f"end_motion must be a ClampedMotion or a sequence of them, got {type(m).__name__}")
        n = boundary.n_nodes
        if not -n <= m.node < n:
            raise ValueError(f"end_motion: node must be in [-{n}, {n - 1}], got {m.node}")
        node = m.node % n
        if not boundary.fixed[node].all():
            raise ValueError(f"end_motion: node {node} must be clamped (all of d0*, d1*, d2* prescribed)")
        if node in seen:
            raise ValueError(f"end_motion: node {node} is given two motions")
        seen.add(node)
        out.append(m if node == m.node else ClampedMotion(node, m.ts, m.translation, m.rotation))
    return tuple(out)


class _UserHistory(eqx.Module):
    """A user's function ``t -> scalar``, held as a static field (keyed by identity: pass the
    same object to reuse the compilation), so that the problem stays a pytree of arrays."""

    fn: Callable = eqx.field(static=True)

    def __call__(self, t):
        return self.fn(t)


def _as_history(f, name) -> Callable:
    if f is None:
        return _Constant(jnp.asarray(1.0))
    if isinstance(f, eqx.Module):
        return f
    if callable(f):
        return _UserHistory(f)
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
    damped: bool = eqx.field(static=True)  # the couples (41)
    scalar_mass: bool = eqx.field(static=True)  # 9 decoupled tridiagonal systems (see below)
    rayleigh: Rayleigh = eqx.field(default_factory=Rayleigh)
    rayleigh_damped: bool = eqx.field(static=True, default=False)
    end_motions: tuple = ()  # `ClampedMotion`s (their nodes are clamped)
    hessian_tangent: bool = eqx.field(static=True, default=False)  # `hessian_tangent_applies`

    def X(self, u, t):
        X = self.boundary.full(u, self.motion(t))
        for m in self.end_motions:
            X = X.at[m.node].set(m(t, X[m.node]))
        return X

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


def hessian_tangent_applies(boundary: Boundary, *, moving: bool, damped: bool, rayleigh: Rayleigh) -> bool:
    """Whether the implicit step's tangent may be assembled from element Hessians and the
    mass blocks (`implicit._alpha_blocks`): no couples (41) (whose linearisation in the
    rates the probes take), Rayleigh damping mass-proportional only, and the local frames of
    every director with a free component fixed in time -- a prescribed motion (turning
    clamps, `ClampedMotion`, moving prescribed values) then enters the residual through
    terms independent of the free components.  Decided on concrete values (traced ones
    take the probes)."""
    if damped or (boundary.contact is not None and boundary.contact.has_friction):
        return False  # (friction's velocity dependence: the probes take it)
    beta = concrete(rayleigh.beta)
    if beta is None or beta != 0.0:
        return False
    if moving:
        rotation = concrete(boundary.rotation)
        if rotation is None:
            return False
        has_free = ~boundary.fixed.all(axis=-1)  # (N+1, 3): a director with a free component
        if np.any(np.asarray(rotation)[has_free] != 0.0):
            return False
    return True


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
    free = jnp.asarray(~b.fixed.reshape(b.n_nodes, 9), jnp.float64)
    diag, upper = local_mass_blocks(mass_operator(problem.rod), b.frames_at(problem.motion(t)), free)
    return block_tridiagonal_factor(diag + jax.vmap(jnp.diag)(1.0 - free), upper)


def dissipative_forces(problem: _Problem, X: Directors, Xdot: Directors):
    """Nodal dissipative forces (40)-(41) plus Rayleigh's and contact friction's
    (`friction_forces`) (N+1, 3, 3), and their power [W] (the rate of physical dissipation,
    (39) plus ``Xdot . f_Rayleigh`` plus friction's)."""
    rod = problem.rod
    f = jnp.zeros_like(X)
    rate = jnp.zeros((), X.dtype)
    if problem.damped:
        f = damping_forces(rod, problem.damping, X, Xdot)
        rate = dissipation_rate(rod, problem.damping, X, Xdot)
    if problem.rayleigh_damped:
        f_r = rayleigh_forces(rod, problem.rayleigh, mass_operator(rod).mv, X, Xdot)
        f = f + f_r
        rate = rate + jnp.sum(f_r * Xdot)
    contact = problem.boundary.contact
    if contact is not None and contact.has_friction:
        # smoothed Coulomb friction with the barrier's normal forces at X (a force against
        # the motion: minus it is what the dissipative forces oppose)
        f_f, rate_f = friction_forces(rod, contact, X, Xdot)
        f = f - f_f
        rate = rate + rate_f
    return f, rate


def to_local(problem: _Problem, t, f: Directors):
    """Nodal forces (N+1, 3, 3) -> their components in the local frames at ``t``, padded
    to ``9 (N+1)`` with zeros at the prescribed components (``A^T f``)."""
    b = problem.boundary
    f_loc = jnp.einsum("njab,njb->nja", b.frames_at(problem.motion(t)), f).reshape(-1)
    return jnp.zeros_like(f_loc).at[b.free_index].set(f_loc[b.free_index])


def dead_force_unit(rod: Rod, boundary: Boundary) -> Directors:
    """The nodal force (N+1, 3, 3) of the loads that are linear in ``X`` -- dead forces on
    the directors and the body force -- at load factor 1: a constant, formed once per run
    (the end moments are not: `local_forces` adds their couples at each state)."""
    def work(Y):
        return jnp.sum(boundary.loads * Y) + gravity_work(rod, Y, boundary.body_force)

    return jax.grad(work)(rod.reference.nodes)


def local_forces(problem: _Problem, f_ext_unit, t, u, v):
    """The generalized forces on the free local components at ``(t, u, v)``, padded, and
    the rate of physical dissipation.

    ``A^T (f_ext - f_int - f_damp - M c)`` in the local frames at ``t``, on all
    ``9 (N+1)`` components with zeros at the prescribed ones: the right-hand side of
    ``A^T M A a = ...``.  ``f_ext_unit`` is the nodal force of the linear loads at load
    factor 1 (`dead_force_unit`); the end moments' couples are formed here at ``X``.
    Where an element has ``J <= 0`` (energy +inf) the forces are NaN, so a step into it
    is rejected.

    Returns:
        ``(f, rate)``: (9 (N+1),) [N, N m] and the dissipation (39) plus Rayleigh's [W].
    """
    rod = problem.rod
    X, Xdot, c = problem.X_and_rate(u, v, t)
    # the barrier of the boundary's `Contact` is part of the potential: its forces act with
    # the elastic ones (+inf energy, hence NaN forces, at a gap <= 0)
    energy, f_int = jax.value_and_grad(
        lambda Y: strain_energy(rod, Y) + contact_energy(rod, problem.boundary.contact, Y))(X)
    # the end moments' couples are the gradient of their work at the current X (it is
    # nonlinear: the couples turn with the section); `f_ext_unit` holds the linear loads
    f_moment = jax.grad(moment_work, argnums=2)(rod.reference.nodes, problem.boundary.moments, X)
    f = jnp.where(jnp.isfinite(energy), problem.load(t) * (f_ext_unit + f_moment) - f_int, jnp.nan)
    f_d, rate = dissipative_forces(problem, X, Xdot)
    f = f - f_d
    if problem.moving:
        f = f - mass_operator(rod).mv(c)
    return to_local(problem, t, f), rate


# jitted so that its trace is kept: an explicit solver evaluates the vector field at each
# stage, and diffrax traces its step three or four times (28 traces of the forces for
# Tsit5); later ones hit the cache
@eqx.filter_jit
def _acceleration(problem: _Problem, factor, f_ext_unit, t, u, v):
    """Free accelerations ``a`` and the dissipation rate at ``(t, u, v)``."""
    f_loc, rate = local_forces(problem, f_ext_unit, t, u, v)
    if problem.moving:
        factor = _local_mass_factor(problem, t)
    a = factor.solve(f_loc.reshape(-1, 9, 1)).reshape(-1)
    return a[problem.boundary.free_index], rate
