"""Continuation of a rod's equilibria: in the load factor, between two load states, in a rod
parameter, the Newton homotopy from a guess, and the switch onto a bifurcating branch.

Each is `pseudo_arclength` on the rod's scaled residual (`_static.residual`) along its own
path parameter; the load continuation and `continue_between` share one residual
(`rod_residual`), so they share their compiled corrector per rod size.  Their result is a
`LoadPath`: the `Path` with the states and per-point observables.

Above `STRUCTURED_THRESHOLD` free unknowns each passes its residual's tangent as element-
Hessian blocks (the ``*_blocks`` functions beside the residuals), so the corrector, the
path's tangent and the stability of every point are O(N) (`correct_bordered`).

With contact on the boundary a corrected point is accepted only where the straight move to
it from the last point keeps every gap positive (`feasible_fraction`, conservative
advancement; a refused step is retried shorter), and the path carries the contact state of
every point (`LoadPath.contact`).  Infeasible predictors and corrector iterates are refused
by the barrier itself (infinite energy, a non-finite residual).
"""

import warnings
from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._boundary import Boundary
from .._contact import ContactReport, contact_report, feasible_fraction
from .._misc.arrays import pad_rows
from .._misc.buckets import power_of_two_bucket
from .._misc.exported import exported_jit
from .._model.rod import Rod
from .._postprocess import clamp_curvature, hourglass_indicator
from .._solution import CONTINUATION_RESULTS
from .._solver.arclength import (
    Path,
    PseudoArclength,
    SpecialPoint,
    arclength_settings,
    pseudo_arclength,
)
from .._solver.spectrum import lowest_eigenpairs
from .._static import (
    STRUCTURED_THRESHOLD,
    default_scales,
    requires_dense_tangent,
    residual,
    residual_blocks,
    residual_blocks_coupled,
    to_state,
    to_unknowns,
)

# the step control of the rod continuations: shorter steps than `pseudo_arclength`'s
ROD_CONTINUATION = PseudoArclength(ds=0.02, ds_max=0.1)


def rod_residual(u, t, args):
    """The rod's residual along a path parameter ``t``: loads, moments and body force of
    ``b0`` moved a fraction ``t`` towards ``b1``'s, at load factor ``lam0 + t dlam``.  Load
    continuation is ``b0 = b1``, ``(lam0, dlam) = (0, 1)``; `continue_between` is
    ``(1, 0)``.  One residual for both, so they share their compiled steps per rod size."""
    rod, b0, b1, lam0, dlam, scales = args
    return residual(u, (rod, _blend(b0, b1, t), lam0 + t * dlam, scales))


def rod_residual_blocks(u, t, args):
    """``d rod_residual / d u`` as padded blocks and the free mask (`residual_blocks`)."""
    rod, b0, b1, lam0, dlam, scales = args
    return residual_blocks(u, (rod, _blend(b0, b1, t), lam0 + t * dlam, scales))


def rod_residual_coupled_blocks(u, t, args):
    """`rod_residual_blocks` and the element pairs' coupling (`residual_blocks_coupled`)."""
    rod, b0, b1, lam0, dlam, scales = args
    return residual_blocks_coupled(u, (rod, _blend(b0, b1, t), lam0 + t * dlam, scales))


def _blocks_for(boundary: Boundary, blocks_fn, coupled_fn=None):
    """The corrector's tangent: `blocks_fn` where the O(N) corrector pays (above
    `STRUCTURED_THRESHOLD` free unknowns) and the tangent is block tridiagonal;
    `coupled_fn` (the blocks and the pairs' coupling) there with element-pair contact;
    None (the dense Jacobian) otherwise, and with joints (their ties are not a coupling of
    the blocks but a change of unknowns)."""
    if boundary.n_free <= STRUCTURED_THRESHOLD or boundary.ties:
        return None
    if requires_dense_tangent(boundary):  # element pairs (no ties here)
        return coupled_fn
    return blocks_fn


def load_residual_args(rod, boundary, scales):
    """`rod_residual`'s arguments for continuation in the load factor."""
    return (rod, boundary, boundary, jnp.asarray(0.0), jnp.asarray(1.0), scales)


# `to_unknowns` as one program for the eager calls below (its small operations would each
# be compiled anew per rod size)
scaled_unknowns = exported_jit(to_unknowns)


class LoadPath(eqx.Module):
    """A rod's equilibrium path in the load factor, with per-point observables (SI).

    Attributes:
        path: the underlying `Path` (scaled unknowns).
        X: (n, N+1, 3, 3) states.
        lam: (n,) load factors.
        tip: (n, 3) last-node ``d0*``.
        kappa0: (n,) clamp curvature.
        hourglass: (n,) `hourglass_indicator`.
        eigenvalues: (n, k) lowest eigenvalues of the scaled tangent.
        stable: (n,) whether each state is stable.
        boundary: the problem's boundary.
        scales: the problem's scales (`state` maps path unknowns).
        contact: with contact on the boundary, the `ContactReport` of every point (each
            field with a leading point axis: ``min_gap`` (n,), ``rod_contact_force`` (n,),
            ...); None without.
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
    contact: ContactReport | None = None

    @property
    def result(self) -> CONTINUATION_RESULTS:
        return self.path.result

    @property
    def reason(self) -> str:
        return self.path.reason

    @property
    def completed(self) -> bool:
        return self.path.completed

    @property
    def limit_points(self):
        return [p.lam for p in self.path.folds]

    def state(self, u, lam):
        """Nodal directors of path unknowns ``u`` at load factor ``lam``."""
        return to_state(self.boundary, self.scales, jnp.asarray(u), lam)


def continue_load(rod: Rod, boundary: Boundary, *, lam_stop, X0=None, lam0=0.0, solver: PseudoArclength | None = None,
                  lam_scale=None, direction=1.0, stop_at_first_fold=False, **shorthand) -> LoadPath:
    """Pseudo-arclength continuation of a rod's equilibria in the load factor.

    Arguments:
        rod, boundary: the problem (loads and prescribed values scale with the factor).
        lam_stop: load factor to stop at.
        X0: an equilibrium at `lam0` (default the reference, an equilibrium at 0).
        solver: the step control and corrector (default `ROD_CONTINUATION`,
            ``PseudoArclength(ds=0.02, ds_max=0.1)``).
        lam_scale: scale of the load factor in the arclength (default ``|lam_stop - lam0|``).
        direction, stop_at_first_fold: as in `pseudo_arclength`.
        **shorthand: the fields of `PseudoArclength` as keywords, kept for one release.
    """
    s = arclength_settings(solver, ROD_CONTINUATION, shorthand, "continue_load")
    scales = default_scales(rod)
    X0 = rod.reference.nodes if X0 is None else jnp.asarray(X0, jnp.float64)
    lam_scale = abs(float(lam_stop) - float(lam0)) if lam_scale is None else float(lam_scale)
    u0 = scaled_unknowns(boundary, scales, X0, lam0)
    path = pseudo_arclength(rod_residual, u0, lam0, load_residual_args(rod, boundary, scales), lam_stop=lam_stop,
                            solver=s, lam_scale=lam_scale or 1.0, direction=direction,
                            stop_at_first_fold=stop_at_first_fold,
                            tangent_blocks=(blocks := _blocks_for(boundary, rod_residual_blocks,
                                                                  rod_residual_coupled_blocks)),
                            accept=_feasibility(rod, boundary, scales, lam_scale or 1.0))
    return _load_path(rod, boundary, scales, path, None, blocks is rod_residual_coupled_blocks)


def switch_branch(rod: Rod, boundary: Boundary, point: SpecialPoint, *, lam_stop, side=1.0,
                  solver: PseudoArclength | None = None, lam_scale=None, stop_at_first_fold=False,
                  **shorthand) -> LoadPath:
    """Leave a bifurcation of a load path along its null mode and follow the new branch.

    At a symmetric (pitchfork) bifurcation the branches cross there and the new branch's
    tangent is the null vector of the tangent stiffness with no load component; the first
    arclength step is taken along it.  A multiple zero eigenvalue (a symmetry of the
    problem, e.g. a rod that may buckle in any direction) leaves a family of branches:
    remove it with a constraint that picks one member (see `paper.twisted_rod`).

    Arguments:
        rod, boundary: the problem of the path the point was found on.
        point: a ``"bifurcation"`` `SpecialPoint` of that path (``LoadPath.path.bifurcations``).
        lam_stop: load factor to stop at.
        side: sign of the null mode for the first step (the two halves of a pitchfork).
        solver, lam_scale, stop_at_first_fold, **shorthand: as in `continue_load`.

    Returns:
        the `LoadPath` of the new branch, starting at the bifurcation point.
    """
    if point.kind != "bifurcation":
        raise ValueError(f"point must be a bifurcation, got a {point.kind!r}")
    s = arclength_settings(solver, ROD_CONTINUATION, shorthand, "switch_branch")
    scales = default_scales(rod)
    u0 = jnp.asarray(point.u, jnp.float64)
    blocks = _blocks_for(boundary, rod_residual_blocks, rod_residual_coupled_blocks)
    mode = _null_mode(u0, jnp.asarray(point.lam, jnp.float64), load_residual_args(rod, boundary, scales), blocks)
    lam_scale = abs(float(lam_stop) - point.lam) if lam_scale is None else float(lam_scale)
    t0 = jnp.concatenate([float(np.sign(side) or 1.0) * mode, jnp.zeros(1)])
    path = pseudo_arclength(rod_residual, u0, point.lam, load_residual_args(rod, boundary, scales), lam_stop=lam_stop,
                            solver=s, lam_scale=lam_scale or 1.0, tangent0=t0, stop_at_first_fold=stop_at_first_fold,
                            tangent_blocks=blocks,
                            accept=_feasibility(rod, boundary, scales, lam_scale or 1.0))
    return _load_path(rod, boundary, scales, path, None, blocks is rod_residual_coupled_blocks)


def _null_mode(u, lam, args, blocks_fn):
    """The eigenvector of the symmetric tangent with the eigenvalue nearest zero, (m,):
    dense ``eigh`` or, given the corrector's `blocks_fn` (`_blocks_for`), from the lowest
    eigenpairs of its blocks (and coupling), O(N)."""
    if blocks_fn is None:
        J = jax.jacfwd(rod_residual)(u, lam, args)
        w, V = jnp.linalg.eigh(0.5 * (J + J.T))
        return V[:, int(jnp.argmin(jnp.abs(w)))]
    spec = _lowest_of_blocks(blocks_fn, u, lam, args)
    free = np.asarray(spec[2]).reshape(-1)
    vectors = np.asarray(spec[1]).reshape(spec[1].shape[0], -1)[:, free]
    return jnp.asarray(vectors[int(np.argmin(np.abs(np.asarray(spec[0]))))])


@exported_jit
def _lowest_of_blocks(blocks_fn, u, lam, args):
    blocks, free, *coupling = blocks_fn(u, lam, args)
    spec = lowest_eigenpairs(blocks, free, 4, coupling=coupling[0] if coupling else None)
    return spec.values, spec.vectors, free


@exported_jit
def _path_states(rod, boundary, scales, u, lam):
    """States, ``kappa(0)`` and hour-glass indicator along a path (one compiled program)."""
    X = jax.vmap(lambda v, l: to_state(boundary, scales, v, l))(u, lam)
    return X, jax.vmap(lambda x: clamp_curvature(rod, x))(X), jax.vmap(hourglass_indicator)(X)


@exported_jit
def _move_is_feasible(rod, boundary, scales, u0, lam0, u1, lam1):
    x0, x1 = (to_state(boundary, scales, u, lam)[:, 0] for u, lam in ((u0, lam0), (u1, lam1)))
    return feasible_fraction(rod, boundary.contact, x0, x1) >= 1.0


def _feasibility(rod, boundary, scales, lam_scale, state_lam=None):
    """`pseudo_arclength`'s ``accept`` for a rod in contact (None without contact): the
    straight move between two path points ``(u, lam / lam_scale)`` is certified collision
    free; the states at the points' load factors (or at `state_lam`)."""
    if boundary.contact is None:
        return None
    m = boundary.n_free

    def accept(y0, y1):
        lam0, lam1 = (state_lam if state_lam is not None else y[m] * lam_scale for y in (y0, y1))
        return bool(_move_is_feasible(rod, boundary, scales, jnp.asarray(y0[:m]), jnp.asarray(lam0, jnp.float64),
                                      jnp.asarray(y1[:m]), jnp.asarray(lam1, jnp.float64)))
    return accept


@exported_jit
def _path_contact(rod, contact, X):
    return jax.vmap(lambda x: contact_report(rod, contact, x))(X)


def _load_path(rod, boundary, scales, path, state_lam, coupled: bool = False):
    """`LoadPath` of a `Path`; states at load factor ``state_lam`` (None: the path's own);
    `coupled`: its corrector's tangent coupled the nearest element pairs only (a warning
    where more were inside ``d_hat``)."""
    lam = np.asarray(path.lam, float) if state_lam is None else np.full(path.lam.shape, float(state_lam))
    # padded to a power-of-two bucket: paths of different lengths share a few programs
    m = lam.shape[0]
    size = power_of_two_bucket(m)
    X, k0, hg = (np.asarray(a)[:m] for a in _path_states(rod, boundary, scales, jnp.asarray(pad_rows(path.u, size)),
                                                          jnp.asarray(pad_rows(lam, size))))
    contact = None
    if boundary.contact is not None:
        reports = _path_contact(rod, boundary.contact, jnp.asarray(pad_rows(X, size)))
        contact = jax.tree_util.tree_map(lambda a: np.asarray(a)[:m], reports)
        most = int(np.max(contact.active_pairs, initial=0))
        if coupled and most > boundary.contact.coupled_pairs:
            # the bordered corrector's tangent couples only the nearest pairs: its eigenvalues
            # (stability, folds) miss the others' stiffness (`coupling_overflow`)
            warnings.warn(f"the path has up to {most} element pairs inside d_hat, more than Contact.coupled_pairs="
                          f"{boundary.contact.coupled_pairs} the corrector's tangent couples: its eigenvalues (stable, "
                          "folds) miss the others' stiffness; raise Contact.coupled_pairs", stacklevel=3)
    return LoadPath(path=path, X=X, lam=path.lam, tip=X[:, -1, 0], kappa0=k0, hourglass=hg,
                    eigenvalues=path.eigenvalues, stable=path.eigenvalues[:, 0] > 0,
                    boundary=boundary, scales=scales, contact=contact)


def _blend(b0: Boundary, b1: Boundary, s) -> Boundary:
    """``b0`` with its loads, moments and body force moved a fraction ``s`` towards ``b1``'s
    (its held loads are ``b0``'s)."""
    return eqx.tree_at(
        lambda b: (b.loads, b.moments, b.body_force), b0,
        (b0.loads + s * (b1.loads - b0.loads), b0.moments + s * (b1.moments - b0.moments),
         b0.body_force + s * (b1.body_force - b0.body_force)))


def continue_between(rod: Rod, start: Boundary, end: Boundary, *, X0, s_stop=1.0,
                     solver: PseudoArclength | None = None, direction=1.0, stop_at_first_fold=False,
                     **shorthand) -> LoadPath:
    """Pseudo-arclength continuation from the loads of `start` to those of `end`.

    The loads, end moments and body force move along the straight segment
    ``(1 - s) start + s end``, ``s`` from 0 to `s_stop`; the prescribed components are
    those of `start` at load factor 1 (the two boundaries must prescribe the same
    components).  This is how a state on another branch is reached: load with a temporary
    moment, then take the moment away (`paper.curled_by_moment`).

    Arguments:
        X0: an equilibrium under `start`'s loads at load factor 1.
        solver, direction, stop_at_first_fold, **shorthand: as in `continue_load`.

    Returns:
        a `LoadPath` whose ``lam`` is ``s`` and whose states carry `start`'s prescribed values.
    """
    if start.mask != end.mask or start.n_nodes != end.n_nodes:
        raise ValueError("continue_between: start and end must prescribe the same components")
    s = arclength_settings(solver, ROD_CONTINUATION, shorthand, "continue_between")
    scales = default_scales(rod)
    X0 = jnp.asarray(X0, jnp.float64)
    u0 = scaled_unknowns(start, scales, X0, 1.0)
    args = (rod, start, end, jnp.asarray(1.0), jnp.asarray(0.0), scales)
    path = pseudo_arclength(rod_residual, u0, 0.0, args, lam_stop=s_stop, solver=s, lam_scale=1.0,
                            direction=direction, stop_at_first_fold=stop_at_first_fold,
                            tangent_blocks=(blocks := _blocks_for(start, rod_residual_blocks,
                                                                  rod_residual_coupled_blocks)),
                            accept=_feasibility(rod, start, scales, 1.0, state_lam=1.0))
    return _load_path(rod, start, scales, path, 1.0, blocks is rod_residual_coupled_blocks)


def _parameter_residual(u, p, args):
    make_rod, boundary, lam, scales = args
    return residual(u, (make_rod(p), boundary, lam, scales))


def _parameter_residual_blocks(u, p, args):
    make_rod, boundary, lam, scales = args
    return residual_blocks(u, (make_rod(p), boundary, lam, scales))


def continue_parameter(make_rod: Callable, boundary: Boundary, *, p0, p_stop, X0, lam=1.0,
                       solver: PseudoArclength | None = None, p_scale=None, direction=None,
                       stop_at_first_fold=False, **shorthand) -> LoadPath:
    """Pseudo-arclength continuation in a parameter of the rod (``k``, a material constant,
    the section...) at a fixed load factor ``lam``.

    Arguments:
        make_rod: ``p -> Rod``, traceable in ``p`` (e.g. ``lambda k: paper_rod(32, k=k)``);
            pass one function object for repeated calls -- it keys the compilation.
        p0, p_stop: the parameter's start and stop values; `X0` an equilibrium at ``p0``.
        p_scale: scale of ``p`` in the arclength (default ``|p_stop - p0|``).
        direction: initial sign of ``dp/ds`` (default towards `p_stop`).
        solver, stop_at_first_fold, **shorthand: as in `continue_load`.

    Returns:
        a `LoadPath` whose ``lam`` is the parameter; ``kappa0`` uses the rod at `p0`.
    """
    s = arclength_settings(solver, ROD_CONTINUATION, shorthand, "continue_parameter")
    scales = default_scales(make_rod(p0))
    u0 = scaled_unknowns(boundary, scales, jnp.asarray(X0, jnp.float64), lam)
    scale = abs(float(p_stop) - float(p0)) if p_scale is None else float(p_scale)
    direction = float(np.sign(float(p_stop) - float(p0)) or 1.0) if direction is None else direction
    path = pseudo_arclength(_parameter_residual, u0, float(p0), (make_rod, boundary, jnp.asarray(lam, jnp.float64), scales),
                            lam_stop=p_stop, solver=s, lam_scale=scale or 1.0, direction=direction,
                            stop_at_first_fold=stop_at_first_fold,
                            tangent_blocks=_blocks_for(boundary, _parameter_residual_blocks))
    return _load_path(make_rod(p0), boundary, scales, path, lam)


def _homotopy_residual(u, t, args):
    rod, boundary, lam, scales, r0 = args
    return residual(u, (rod, boundary, lam, scales)) - (1.0 - t) * r0


def _homotopy_residual_blocks(u, t, args):
    rod, boundary, lam, scales, _ = args  # (the homotopy's shift is constant in u)
    return residual_blocks(u, (rod, boundary, lam, scales))


# the step control of the Newton homotopy: longer steps (its parameter runs over [0, 1])
HOMOTOPY_CONTINUATION = PseudoArclength(ds=0.05, ds_max=0.5)


def continue_homotopy(rod: Rod, boundary: Boundary, X0, *, lam=1.0, solver: PseudoArclength | None = None,
                      **shorthand) -> LoadPath:
    """Newton homotopy from a guess that is not an equilibrium: follow
    ``R(u) - (1 - t) R(u0) = 0`` from ``t = 0`` (where the guess ``u0`` solves it) to
    ``t = 1`` (an equilibrium) by pseudo-arclength, through folds in ``t`` where plain Newton
    from the guess would diverge.  The equilibrium reached is the one the homotopy path
    leads to, not necessarily the nearest: from a guess far from any equilibrium (an N = 32
    curled state restricted to N = 8) it found a different one, so check what it returns.

    Arguments:
        X0: the guess (N+1, 3, 3) at load factor `lam`.
        solver: the step control (default `HOMOTOPY_CONTINUATION`); **shorthand its fields.

    Returns:
        a `LoadPath` whose ``lam`` is ``t``; its last state is the equilibrium when
        ``completed``.
    """
    s = arclength_settings(solver, HOMOTOPY_CONTINUATION, shorthand, "continue_homotopy")
    scales = default_scales(rod)
    lam = jnp.asarray(lam, jnp.float64)
    u0 = scaled_unknowns(boundary, scales, jnp.asarray(X0, jnp.float64), lam)
    r0 = residual(u0, (rod, boundary, lam, scales))
    if not bool(jnp.all(jnp.isfinite(r0))):
        raise ValueError("continue_homotopy: the guess X0 has an element with J <= 0")
    path = pseudo_arclength(_homotopy_residual, u0, 0.0, (rod, boundary, lam, scales, r0), lam_stop=1.0,
                            solver=s, lam_scale=1.0, tangent_blocks=_blocks_for(boundary, _homotopy_residual_blocks))
    return _load_path(rod, boundary, scales, path, lam)
