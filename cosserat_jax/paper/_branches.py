"""Branches II and III of Figs. 9 and 10: the curled equilibria of the vertical force, by the
paper's end-moment protocol and pseudo-arclength continuation through their fold, the
elastica's branches in closed form, and the states of Fig. 9 on each branch.
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np

from .._batch import SMALL_BATCH, solve_batch
from .._contact import Contact
from .._continuation import continue_between, continue_load
from .._elastica import (
    branch_curves,
    centreline,
    curve_position,
    elastica_directors,
    elastica_exact,
    elastica_roots,
    end_moment_residual,
    mode_solutions,
)
from .._misc.arrays import pad_rows
from .._model.paper_values import HOURGLASS_CONTROL_K, PAPER_K, PAPER_SLENDERNESS
from .._postprocess import bending_stiffness, self_contact
from .._solver.arclength import PseudoArclength, pseudo_arclength
from .._solver.load_stepping import DirectSolve, LoadStepping
from .._stability import planar_stability
from .._static import solve_equilibrium
from ._rod import cantilever_boundary, load_unit, paper_rod


def branch_segment(n_elements=32, branch="I", top=0.05, *, angle_deg=90.0, slenderness=PAPER_SLENDERNESS, k=PAPER_K):
    """States along one branch of the cantilever, in increasing load up to `top`.

    Branch I: pseudo-arclength continuation from zero load to `top` or its first fold.
    Branches II, III (vertical force): the curled curve of `cosserat_curled_branch`
    (the paper's end-moment protocol at ``max(top, 0.05)``) split at its fold; II is the side
    whose clamp curvature has the sense of branch I (``kappa0 > 0``), III the other.

    Returns:
        ``(lam (n,), X (n, N+1, 3, 3), limit_points)``, ``lam`` in ``P/(mu* A)`` and
        increasing; empty arrays when the branch could not be traced.
    """
    if branch not in ("I", "II", "III"):
        raise ValueError(f"branch must be 'I', 'II' or 'III', got {branch!r}")
    rod = paper_rod(n_elements, slenderness, k=k)
    unit = load_unit(rod)
    b = cantilever_boundary(rod.reference, unit, angle_deg)
    if branch == "I":
        return _up_to_first_fold(continue_load(rod, b, lam_stop=top, lam_scale=top, stop_at_first_fold=True))
    lp, _ = cosserat_curled_branch(n_elements, max(top, 0.05), slenderness=slenderness, k=k)
    sides = curled_sides(lp)
    if sides is None:
        return np.zeros(0), np.zeros((0,) + rod.reference.nodes.shape), []
    return sides[branch] + (lp.limit_points[:1],)


def _up_to_first_fold(lp):
    """``(lam, X, limit_points)`` of a branch-I `LoadPath` up to its first fold (all of it
    without one)."""
    end = lp.path.folds[0].index + 1 if lp.limit_points else len(lp.lam)
    return lp.lam[:end], lp.X[:end], lp.limit_points


def curled_sides(lp):
    """Split a `cosserat_curled_branch` path at its fold: ``{"II": (lam, X), "III": (lam,
    X)}``, each in increasing load from the fold; II is the side whose clamp curvature has
    the sense of branch I (``kappa0 > 0``), III the other.  None without a fold."""
    if lp is None or not lp.path.folds:
        return None
    i = lp.path.folds[0].index + 1
    sides = [(lp.lam[:i][::-1], lp.X[:i][::-1], lp.kappa0[0]), (lp.lam[i:], lp.X[i:], lp.kappa0[-1])]
    out = {}
    for lam, X, k0 in sides:
        out["II" if k0 > 0 else "III"] = (lam, X)
    return out if len(out) == 2 else None


def solve_on_segment(rod, b, loads, lam_seg, X_seg, load_steps=2):
    """Solve the loads that lie on a traced path stretch (``lam_seg`` increasing, states
    ``X_seg``), each from the nearest path state below it, in one batched call.

    Returns:
        ``(on, solutions)``: the mask of `loads` on the stretch and the batched
        `StaticSolution` of those (None when no load is on it).
    """
    loads = np.asarray(loads, float)
    if lam_seg.size == 0:
        return np.zeros(loads.shape, bool), None
    on = (loads >= lam_seg[0] * (1 - 1e-12)) & (loads <= lam_seg[-1] * (1 + 1e-12))
    if not on.any():
        return on, None
    start = np.clip(np.searchsorted(lam_seg, loads[on], side="right") - 1, 0, lam_seg.size - 1)
    # a sweep of more than SMALL_BATCH loads is one mapped program: padded to all the loads
    # (copies of the last case), every stretch of it runs the same one, however many of the
    # loads lie on it (smaller batches run case by case through the shared single solve,
    # where padding would only add solves)
    m = start.size
    start = pad_rows(start, loads.size if loads.size > SMALL_BATCH else m)
    sols = solve_batch(rod, b, pad_rows(loads[on], start.size), X0=np.asarray(X_seg)[start],
                       load_start=np.asarray(lam_seg)[start], stepping=LoadStepping(steps=load_steps))
    return on, (sols if start.size == m else jax.tree_util.tree_map(lambda a: a[:m], sols))


def elastica_branches(q_top, alpha_deg=90.0, *, k_max=40.0, max_points=400):
    """The elastica's equilibrium curves in ``(kappa0 L0, q = P L0^2/E*I*)`` up to `q_top`:
    branch I by continuation from zero load, and every other branch through a root of the
    shooting residual at `q_top`, continued downwards (through its fold, if it has one) and
    back up to `q_top`.  Returns ``{"I": Path, "curled": [Path, ...]}`` (`Path` of
    `pseudo_arclength`, ``u = [kappa0 L0]``, ``lam = q``)."""
    alpha = jnp.deg2rad(jnp.asarray(alpha_deg, jnp.float64))
    scale = float(q_top)
    solver = PseudoArclength(ds=0.05, ds_max=0.1, max_points=max_points)
    one = pseudo_arclength(end_moment_residual, jnp.zeros(1), 0.0, alpha, lam_stop=q_top, lam_scale=scale,
                           solver=solver)
    k_one = float(one.u[-1, 0]) if one.completed else None
    curled = []
    for k0 in elastica_roots(q_top, alpha_deg, k_max=k_max):
        if k_one is not None and abs(k0 - k_one) < 1e-6 * max(1.0, abs(k0)):
            continue
        if any(np.min(np.abs(p.u[:, 0] - k0)) < 1e-6 * max(1.0, abs(k0)) for p in curled):
            continue  # already on a traced curve
        curled.append(pseudo_arclength(end_moment_residual, jnp.array([k0]), q_top, alpha,
                                       lam_stop=q_top * (1 + 1e-9), direction=-1.0, lam_scale=scale, solver=solver))
    return {"I": one, "curled": curled}


def curled_by_moment(n_elements=32, top=0.05, moment=-6.5, *, angle_deg=90.0, slenderness=PAPER_SLENDERNESS,
                     k=PAPER_K):
    """The paper's protocol for branches II and III (Section 10): "the temporary application
    of a bending moment until the equilibrium position is assumed with only a vertical force".

    Three stages: (1) at zero force, an end moment ``M = moment * E* I* / L0`` about ``e2``
    (pure bending, ``kappa = M / E* I*``; fold-free, so `solve_equilibrium` with load
    stepping); (2) the force ``P/(mu* A) = top`` added with the moment held and (3) the moment
    removed at the full force, both by pseudo-arclength continuation (`continue_between`), so
    folds on the way are passed.  The default ``moment = -6.5`` (the rod curled back by about
    one turn) ends on branch III.  With the paper's ``k = 0.001`` the thick rod's curled
    states are polluted by hour-glass modes (N = 32: hour-glass indicator 0.96); with
    `HOURGLASS_CONTROL_K` they are clean (1.5e-4) -- docs/hourglass.md.

    Returns:
        ``(X, paths)``: the equilibrium under the force alone (None when a stage did not
        complete) and the `LoadPath`s of stages 2 and 3.
    """
    rod = paper_rod(n_elements, slenderness, k=k)
    unit = load_unit(rod)
    L = float(rod.reference.total_length)
    M = jnp.array([0.0, float(moment) * float(bending_stiffness(rod)) / L, 0.0])
    force_only = cantilever_boundary(rod.reference, top * unit, angle_deg)
    moment_only = cantilever_boundary(rod.reference, 0.0, angle_deg).moment(-1, M)
    both = force_only.moment(-1, M)
    bend = solve_equilibrium(rod, moment_only, load=1.0, stepping=LoadStepping(steps=8), check=None, throw=False)
    if not bool(bend.converged):
        return None, []
    paths = [continue_between(rod, moment_only, both, X0=bend.X)]
    if paths[0].path.completed:
        paths.append(continue_between(rod, both, force_only, X0=paths[0].X[-1]))
    done = len(paths) == 2 and paths[-1].path.completed
    return (paths[-1].X[-1] if done else None), paths


@functools.lru_cache(maxsize=8)
def cosserat_curled_branch(n_elements=32, top=0.05, kappa0_l=None, *, start="moment", moment=-6.5,
                           angle_deg=90.0, slenderness=PAPER_SLENDERNESS, k=PAPER_K, max_points=300):
    """Branches II and III of Figs. 9-10: a curled equilibrium at ``P/(mu* A) = top``, then
    pseudo-arclength continuation downwards through the fold and back up to `top`.

    The curled start is reached by ``start="moment"`` -- the paper's protocol,
    `curled_by_moment` with `moment` -- or ``start="elastica"``: Newton from a curled
    elastica solution (clamp curvature `kappa0_l` ``= kappa0 L0``, default the curled root of
    smallest magnitude), which converges at N = 8 but not at N = 32 (the thick Cosserat rod
    is too far from the elastica there).

    Returns:
        ``(LoadPath, start_X)``; the path's fold separates the two branches.  ``(None,
        start)`` when the start could not be reached (`start` is then the failed solution
        or None).  Results are cached per argument set (the protocol takes minutes at
        N = 32); treat them as read-only.
    """
    if start not in ("moment", "elastica"):
        raise ValueError(f"start must be 'moment' or 'elastica', got {start!r}")
    rod = paper_rod(n_elements, slenderness, k=k)
    unit = load_unit(rod)
    b = cantilever_boundary(rod.reference, unit, angle_deg)
    if start == "moment":
        X0, _ = curled_by_moment(n_elements, top, moment, angle_deg=angle_deg, slenderness=slenderness,
                                 k=k)
        if X0 is None:
            return None, None
    else:
        EI = float(bending_stiffness(rod))
        L = float(rod.reference.total_length)
        q = top * unit * L**2 / EI
        if kappa0_l is None:
            # the curled roots: every mode but branch I's (mode 0) and the straight state
            roots = [k0 for j, _, k0 in mode_solutions(q, angle_deg) if j > 0]
            if not roots:
                raise ValueError(f"no curled elastica solution at P/(mu* A) = {top}")
            kappa0_l = min(roots, key=abs)
        el = elastica_exact(top * unit, EI, L, angle_deg, n_points=n_elements + 1, kappa0_guess=kappa0_l / L)
        sol = solve_equilibrium(rod, b, load=top, X0=elastica_directors(el), stepping=DirectSolve(), throw=False)
        if not bool(sol.converged):
            return None, sol
        X0 = sol.X
    path = continue_load(rod, b, X0=X0, lam0=top, lam_stop=top * (1 + 1e-9), direction=-1.0, lam_scale=top,
                         solver=PseudoArclength(ds=0.02, ds_max=0.2, max_points=max_points))
    return path, X0


def curled_in_contact(n_elements=8, branch="II", top=0.1, *, start=0.05, contact: Contact | None = None,
                      k=HOURGLASS_CONTROL_K, slenderness=PAPER_SLENDERNESS, solver: PseudoArclength | None = None):
    """Branch II or III of Figs. 9-10 continued in the load beyond the rod's first
    self-contact, with the contact (issue 28), and without it for comparison.

    Branch II's loop closes as the load rises: without contact its centre line passes
    through itself (at ``P/(mu* A) ~ 0.052`` for N = 16, ``0.068`` for N = 8), and past
    that the contact-free branch is not a physical state.  Both paths start from the
    branch's state at `start` (`cosserat_curled_branch`, the paper's protocol) and go up to
    `top` by pseudo-arclength continuation; the contact path carries self-contact
    (`Contact(self_contact=True)` by default) and reports the contact state of every point
    (`LoadPath.contact`: the smallest gap, the pairs in contact and the sum of their normal
    forces [N]).  Every accepted point of it is feasible, and so is the straight move
    between consecutive points (conservative advancement).

    Returns:
        ``(in_contact, free)``: the two `LoadPath`s (in `start`'s units, ``P/(mu* A)``).
    """
    if branch not in ("II", "III"):
        raise ValueError(f"branch must be 'II' or 'III', got {branch!r}")
    if not top > start:
        raise ValueError(f"top must exceed start = {start}, got {top!r}")
    lp, _ = cosserat_curled_branch(n_elements, start, k=k, slenderness=slenderness)
    sides = curled_sides(lp)
    if sides is None:
        raise RuntimeError(f"the curled branches at N = {n_elements} could not be traced from P/(mu* A) = {start}")
    lam, X = sides[branch]
    rod = paper_rod(n_elements, slenderness, k=k)
    b = cantilever_boundary(rod.reference, load_unit(rod), 90.0)
    contact = Contact(self_contact=True) if contact is None else contact
    solver = PseudoArclength(ds=0.02, ds_max=0.1) if solver is None else solver
    paths = [continue_load(rod, bc, X0=X[-1], lam0=lam[-1], lam_stop=top, lam_scale=top, solver=solver)
             for bc in (b.with_contact(contact), b)]
    return tuple(paths)


FIG9_LOADS = (0.02, 0.025, 0.03, 0.04, 0.05)
"""The loads ``P / (mu* A)`` of Fig. 9."""


def fig9_states(n_elements=32, loads=FIG9_LOADS, *, k=HOURGLASS_CONTROL_K, slenderness=PAPER_SLENDERNESS):
    """Fig. 9: the equilibria of branches I, II and III at each vertical load, with the
    elastica's.

    Branch I by continuation from zero load, II and III by the end-moment protocol and the
    fold (`cosserat_curled_branch`), each load then solved from the nearest path state.  The
    default `k` is `HOURGLASS_CONTROL_K`: with the paper's k the thick rod's curled states at
    N = 32 are hour-glass modes (docs/hourglass.md).

    Returns:
        ``{"loads", "k", "elements", "I"/"II"/"III": {"X": [X or None per load], "stable",
        "stable_in_plane", "touching", "gap", "limit_points", "contact": [`in_contact_state`'s
        dict where the state touches itself, else None, per load]}, "elastica": {"I"/"II"/"III":
        [(x3 (n,), x1 (n,)) or None per load]}, "fold": load, "paths": {"I": LoadPath,
        "curled": LoadPath}}`` (the paths: branch I up to its first fold or the top load, and
        the curled curve through its fold).
    """
    rod = paper_rod(n_elements, slenderness, k=k)
    unit = load_unit(rod)
    b = cantilever_boundary(rod.reference, unit, 90.0)
    loads = np.asarray(sorted(loads), float)
    top = float(loads[-1])
    # (closed form: no compilation)
    elastica_shapes = _elastica_branch_shapes(loads, unit, float(bending_stiffness(rod)),
                                              float(rod.reference.total_length))
    one = continue_load(rod, b, lam_stop=top, lam_scale=top, solver=PseudoArclength(ds=0.05, ds_max=0.2),
                        stop_at_first_fold=True)
    segs = {"I": _up_to_first_fold(one)}
    lp, _ = cosserat_curled_branch(n_elements, top, slenderness=slenderness, k=k)
    sides = curled_sides(lp)
    fold = float(lp.limit_points[0]) if sides is not None else None
    for br in ("II", "III"):
        segs[br] = sides[br] + (lp.limit_points[:1],) if sides is not None else (np.zeros(0), None, [])
    out = {"loads": loads.tolist(), "k": float(k), "elements": int(n_elements), "fold": fold,
           "paths": {"I": one, "curled": lp}}
    for br, (lam_seg, X_seg, limits) in segs.items():
        on, sols = solve_on_segment(rod, b, loads, lam_seg, X_seg)
        row = {"X": [None] * loads.size, "stable": [None] * loads.size,
               "stable_in_plane": [None] * loads.size, "touching": [None] * loads.size,
               "gap": [None] * loads.size, "limit_points": [float(v) for v in limits]}
        for j, i in enumerate(np.flatnonzero(on)):
            if not bool(sols.converged[j]):
                continue
            X = np.asarray(sols.X[j])
            st = planar_stability(rod, b, X, loads[i])
            touch, gap = self_contact(rod, X)
            row["X"][i] = X
            row["stable"][i] = bool(sols.min_eigenvalues[j, 0] > 0)
            row["stable_in_plane"][i] = st["unstable_in_plane"] == 0
            row["touching"][i], row["gap"][i] = bool(touch), float(gap)
        # where the contact-free state passes through itself it is no physical state: the
        # equilibrium with self-contact takes its place in the figure
        row["contact"] = [in_contact_state(rod, b, lam_seg, X_seg, loads[i]) if row["touching"][i] else None
                          for i in range(loads.size)]
        out[br] = row
    out["elastica"] = elastica_shapes
    return out


def in_contact_state(rod, boundary, lam, X, load, *, contact: Contact | None = None):
    """The equilibrium at `load` with self-contact on a branch traced without it (issue 28).

    The branch's last state below `load` whose surfaces are apart (`self_contact`'s gap
    positive) is continued in the load with `contact` (default ``Contact(self_contact=True)``)
    up to `load`, every point and every move between points feasible, as
    `curled_in_contact` continues a whole branch.

    Arguments:
        rod, boundary: the problem without contact (its load factor ``P/(mu* A)``).
        lam, X: the branch's load factors (n,) and states (n, N+1, 3, 3).
        load: the load factor to reach.

    Returns:
        None where no state below `load` is free of contact or the continuation stops
        short; else ``{"X", "stable", "min_gap" [m], "active_contacts", "rod_contact_force"
        [N], "from_load"}`` (`from_load`: the load factor the continuation started at).
    """
    lam = np.asarray(lam, float)
    apart = [j for j in np.argsort(lam) if lam[j] < load and float(self_contact(rod, X[j])[1]) > 0]
    if not apart:
        return None
    j = apart[-1]
    contact = Contact(self_contact=True) if contact is None else contact
    lp = continue_load(rod, boundary.with_contact(contact), X0=X[j], lam0=float(lam[j]), lam_stop=float(load),
                       lam_scale=float(load), solver=PseudoArclength(ds=0.02, ds_max=0.1))
    if not lp.completed:
        return None
    c = lp.contact
    return {"X": np.asarray(lp.X[-1]), "stable": bool(lp.stable[-1]), "min_gap": float(c.min_gap[-1]),
            "active_contacts": int(c.active_contacts[-1]), "rod_contact_force": float(c.rod_contact_force[-1]),
            "from_load": float(lam[j])}


def _elastica_branch_shapes(loads, unit, EI, L):
    """Elastica centrelines ``(x3, x1)`` [m] on branches I, II, III at each ``P/(mu* A)``
    (None where the branch does not exist), in closed form (`elastica_exact`'s): branch I is mode
    0; the first curled curve (modes 1 and 2) is split at its fold like `curled_sides`, the
    side that ends at ``kappa0 > 0`` at the top load being branch II."""
    q = np.asarray(loads) * unit * L**2 / EI
    curves = branch_curves(float(q[-1]) * (1 + 1e-12), 90.0)
    curled = next((c for c in curves["curled"] if c["folds"]), None)
    out = {b: [] for b in ("I", "II", "III")}
    s = np.linspace(0.0, 1.0, 101)
    shape = lambda qi, j, k: tuple(v * L for v in centreline(qi, 90.0, j, k, s)[1::-1])
    for qi in q:
        sols = mode_solutions(qi, 90.0, max_mode=2)
        out["I"].append(next((shape(qi, j, k) for j, k, _ in sols if j == 0), None))
        if curled is None:
            out["II"].append(None)
            out["III"].append(None)
            continue
        tau_fold = curled["folds"][0]["tau"]
        # the side of the fold holding the curve's end on mode 2 (tau > tau_fold) ends at kappa0 > 0
        side = {}
        for j, k, _ in sols:
            if j in (1, 2):
                side["II" if curve_position(j, k, 90.0) > tau_fold else "III"] = shape(qi, j, k)
        out["II"].append(side.get("II"))
        out["III"].append(side.get("III"))
    return out


def curled_elastica_guess(q, branch: str):
    """``kappa0 L0`` of the elastica on branch II or III at ``q = P L0^2 / E*I*`` (vertical
    force), split at the fold of the first curled curve as `curled_sides` splits the
    Cosserat path (II: the side that ends at ``kappa0 > 0`` at the top); None where the
    branch does not exist at `q` (below its fold)."""
    curves = branch_curves(float(q) * (1 + 1e-12), 90.0)
    curled = next((c for c in curves["curled"] if c["folds"]), None)
    if curled is None:
        return None
    tau_fold = curled["folds"][0]["tau"]
    for j, k, k0 in mode_solutions(q, 90.0, max_mode=2):
        if j in (1, 2) and ("II" if curve_position(j, k, 90.0) > tau_fold else "III") == branch:
            return k0
    return None


def resample(X, n_elements):
    """Nodal directors interpolated (linearly in the reference arclength) to another N."""
    X = np.asarray(X)
    s_old = np.linspace(0.0, 1.0, X.shape[0])
    s_new = np.linspace(0.0, 1.0, n_elements + 1)
    flat = X.reshape(X.shape[0], -1)
    return np.stack([np.interp(s_new, s_old, flat[:, c]) for c in range(flat.shape[1])], -1).reshape(
        n_elements + 1, 3, 3)


