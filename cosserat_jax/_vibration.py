"""Linear vibration about an equilibrium: the generalized eigenproblem ``K v = w^2 M v``.

``K`` is the Hessian of the total potential and ``M`` the mass operator (147), both on the
free (local) components of a `Boundary`.  All pairs: dense (O(n^3)), the mass assembled
from its banded form.  The lowest few (``modes=k``) above `EIGEN_THRESHOLD` free unknowns:
both matrices as 9 x 9 blocks (element Hessians, the banded mass in the local frames) and
shift-invert subspace iteration on their block factorisations
(`lowest_generalized_eigenpairs`), O(N).
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ._boundary import Boundary
from ._mass import local_mass_blocks, mass_operator
from ._misc.arrays import to_jax, traced
from ._misc.exported import exported_jit
from ._misc.linalg import generalized_eigh
from ._model.rod import Rod
from ._padding import pad_problem
from ._potential import total_potential
from ._solver.block_tridiagonal import TangentBlocks
from ._solver.spectrum import lowest_generalized_eigenpairs
from ._static.hessian import masked_tangent_blocks, requires_dense_tangent
from ._static.scaling import Scales, masked_unknowns
from ._static.solve import EIGEN_THRESHOLD


class Vibration(eqx.Module):
    """Natural frequencies and mode shapes.

    Attributes:
        omega2: eigenvalues ``w^2`` [1/s^2], ascending (rigid modes ~ 0).
        frequencies_hz: ``sqrt(max(w^2, 0)) / 2 pi`` [Hz].
        modes: (n_free, N+1, 3, 3) mass-normalized mode shapes as nodal director increments.
    """

    omega2: Float[Array, " n"]
    frequencies_hz: Float[Array, " n"]
    modes: Float[Array, "n nodes 3 3"]


def free_matrices(rod: Rod, boundary: Boundary, X, lam=1.0):
    """Dense stiffness and mass matrices on the free local components at ``(X, lam)``.

    With joints (`Boundary.ties`) a follower's tied components move with its leader's:
    the kinetic energy of ``X = full(u)`` is ``u'^T J^T M J u' / 2`` with ``J = dX/du``,
    so the mass is ``J^T M J`` (`tied_mass`) and ``K`` the Hessian of the potential in
    ``u``, the linearisation of the motion in the reduced coordinates about ``X``.
    """
    lam = jnp.asarray(lam, jnp.float64)
    K = _free_stiffness(rod, boundary, X, lam)
    if boundary.ties:
        return K, tied_mass(rod, boundary, X, lam)[0]
    frames = boundary.frames_at(lam)  # (n, 3, 3, 3): [node, director, local, xyz]
    Mfull = mass_operator(rod).as_dense().reshape(frames.shape[0], 3, 3, frames.shape[0], 3, 3)
    Mloc = jnp.einsum("ijab,ijbkcd,kced->ijakce", frames, Mfull, frames)
    n = frames.shape[0] * 9
    Mloc = Mloc.reshape(n, n)[boundary.free_index][:, boundary.free_index]
    return K, 0.5 * (Mloc + Mloc.T)


def _free_stiffness(rod: Rod, boundary: Boundary, X, lam):
    """The symmetrised Hessian of the total potential in the free local components."""
    pot = lambda u: total_potential(rod, boundary, boundary.full(u, lam), lam)
    K = jax.hessian(pot)(boundary.reduce(X, lam))
    return 0.5 * (K + K.T)


def tied_mass(rod: Rod, boundary: Boundary, X, lam=1.0):
    """``(J^T M J, J)``: the mass on the free local components ``u`` of a boundary with
    joints, and ``J = d full(u) / du`` (N+1 x 9, n_free) at ``X``, which turns an increment
    of ``u`` (a mode) into one of the nodal directors, the followers' included."""
    lam = jnp.asarray(lam, jnp.float64)
    J = jax.jacfwd(lambda u: boundary.full(u, lam).reshape(-1))(boundary.reduce(X, lam))
    M = J.T @ mass_operator(rod).as_dense() @ J
    return 0.5 * (M + M.T), J


@exported_jit
def _tied_matrices(rod: Rod, boundary: Boundary, X, lam):
    """`free_matrices` with joints, and their ``J`` (`tied_mass`): one program per system."""
    lam = jnp.asarray(lam, jnp.float64)
    return (_free_stiffness(rod, boundary, X, lam),) + tied_mass(rod, boundary, X, lam)


@exported_jit
def _bucket_matrices(rod: Rod, all_free: Boundary, X, lam):
    """`free_matrices` over every local component of a padded rod, and its local frames:
    one compiled program per size bucket (`padded_elements`)."""
    K, M = free_matrices(rod, all_free, X, lam)
    return K, M, all_free.frames_at(jnp.asarray(lam, jnp.float64))


@exported_jit
def _lowest_modes(rod: Rod, all_free: Boundary, free, X, lam, k: int):
    """The `k` lowest pairs of ``K v = w2 M v`` by `lowest_generalized_eigenpairs`, and the
    modes as global nodal increments (k, N+1, 3, 3)."""
    lam = jnp.asarray(lam, jnp.float64)
    unit = Scales(length=jnp.asarray(1.0), energy=jnp.asarray(1.0))
    u = masked_unknowns(all_free, unit, X, lam)
    K = masked_tangent_blocks(u, (rod, all_free, lam, unit, free))  # [J per unit^2], identity where held
    mop = mass_operator(rod)
    F = all_free.frames_at(lam)  # (n, 3, 3, 3): [node, director, local, xyz]
    keep = free.reshape(-1, 9).astype(F.dtype)
    diag, upper = local_mass_blocks(mop, F, keep)
    M = TangentBlocks(diag=diag, upper=upper, lower=jnp.swapaxes(upper, 1, 2))
    spec = lowest_generalized_eigenpairs(K, M, free.reshape(-1, 9), k)
    local = spec.vectors.reshape((k,) + all_free.start.shape)
    return spec.values, jnp.einsum("njab,mnja->mnjb", F, local), spec.residual


def natural_frequencies(rod: Rod, boundary: Boundary, X, lam=1.0, *, modes: int | None = None) -> Vibration:
    """Natural frequencies and modes about the equilibrium ``X`` at load factor ``lam``.

    Arguments:
        rod: the rod (its inertia preset and density define ``M``).
        boundary: constraints; only free components vibrate.
        X: equilibrium nodal directors (N+1, 3, 3).
        lam: load factor of the equilibrium (loads enter ``K`` through the potential).
        modes: how many of the lowest pairs to return (default all).  Above
            `EIGEN_THRESHOLD` free unknowns they come from the O(N) shift-invert
            iteration on the block factorisations, to a relative residual 1e-10; below,
            from the dense problem.

    Called with concrete arrays, the matrices come from one compiled program per size
    bucket (the rod padded with inert elements as in `solve_equilibrium`: a rod of 4
    elements and one of 8 share it) and the eigen-analysis runs in NumPy; under a JAX
    transformation (`jit`, `vmap`) everything is traced.  A system with joints
    (`join_rods`) takes the dense problem in its reduced coordinates (`free_matrices`).
    """
    if modes is not None:
        if int(modes) < 1 or int(modes) > boundary.n_free:
            raise ValueError(f"modes must be between 1 and the {boundary.n_free} free unknowns, got {modes}")
        if boundary.n_free > EIGEN_THRESHOLD and not requires_dense_tangent(boundary):
            rod_p, X_p, b_p = pad_problem(rod, X, boundary)
            free = jnp.asarray(~b_p.fixed.reshape(-1))
            w2, shapes, residual = _lowest_modes(rod_p, b_p.all_free(), free, X_p, lam, int(modes))
            # (converged pairs reach 1e-10; a stalled iteration is an error, not an answer)
            w2 = eqx.error_if(w2, jnp.max(residual) > 1e-6,
                              "natural_frequencies: the shift-invert iteration did not converge "
                              "(relative residual above 1e-6)")
            return Vibration(omega2=w2, frequencies_hz=jnp.sqrt(jnp.maximum(w2, 0.0)) / (2 * jnp.pi),
                             modes=shapes[:, : boundary.n_nodes])
        full = natural_frequencies(rod, boundary, X, lam)
        return jax.tree_util.tree_map(lambda a: a[: int(modes)], full)
    if boundary.ties:
        # joints: the dense problem in the reduced coordinates (`free_matrices`), the modes
        # mapped to every node by J (the followers move with their leaders)
        xp = jnp if traced(rod, boundary, X, lam) else np
        K, M, J = (xp.asarray(a) for a in _tied_matrices(rod, boundary, X, lam))
        w2, vecs = generalized_eigh(K, M, xp)
        shapes = (J @ vecs).T.reshape((vecs.shape[1],) + boundary.start.shape)
        out = Vibration(omega2=w2, frequencies_hz=xp.sqrt(xp.maximum(w2, 0.0)) / (2 * np.pi), modes=shapes)
        return out if xp is jnp else to_jax(out)
    if traced(rod, boundary, X, lam):
        K, M = free_matrices(rod, boundary, X, lam)
        w2, vecs = generalized_eigh(K, M, jnp)
        lam = jnp.asarray(lam, jnp.float64)
        zero = boundary.full(jnp.zeros(boundary.n_free), lam)
        modes = jax.vmap(lambda v: boundary.full(v, lam) - zero)(vecs.T)
        return Vibration(omega2=w2, frequencies_hz=jnp.sqrt(jnp.maximum(w2, 0.0)) / (2 * jnp.pi), modes=modes)
    # (the padded nodes are held, and an inert element has no energy and no mass: the free
    # block of the padded rod's matrices is the rod's own)
    rod_p, X_p, b_p = pad_problem(rod, X, boundary)
    K, M, frames = (np.asarray(a) for a in _bucket_matrices(rod_p, b_p.all_free(), X_p, lam))
    free = np.asarray(boundary.free_index)
    block = np.ix_(free, free)
    w2, vecs = generalized_eigh(K[block], M[block], np)
    # a mode is an increment of the free local components, in global components
    local = np.zeros((free.size, boundary.start.size))
    local[:, free] = vecs.T
    local = local.reshape((free.size,) + boundary.start.shape)
    modes = np.einsum("njab,mnja->mnjb", frames[: boundary.n_nodes], local)
    return to_jax(Vibration(omega2=w2, frequencies_hz=np.sqrt(np.maximum(w2, 0.0)) / (2 * np.pi), modes=modes))
