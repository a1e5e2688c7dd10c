"""The paper's figures as tables of plain numbers: Fig. 8 (both procedures and the elastica),
Fig. 11 (a, b) (tips against N, the branch-I limit load per N) and Fig. 11 (c) (branch II
at the highest load against N)."""

import numpy as np

from .._model.paper_values import HOURGLASS_CONTROL_K, PAPER_K, PAPER_LENGTH, PAPER_SLENDERNESS
from .._postprocess import bending_stiffness, hourglass_indicator
from .._solver.load_stepping import DirectSolve
from .._stability import planar_stability
from .._static import solve_equilibrium
from ._branches import cosserat_curled_branch, curled_sides, resample
from ._cantilever import branch_one, cantilever
from ._rod import cantilever_boundary, clamp_curvature_of, elastica_start, load_unit, paper_rod


def fig8_table(n_elements=32, loads=(0.001, 0.005, 0.01, 0.02, 0.05), *, k=PAPER_K, rtol=1e-6):
    """Fig. 8 as a table: for each ``P / (mu* A)`` the branch-I state (continuation from
    zero; a limit point below the load is reported instead of a state), the paper's
    procedure (Newton from the elastica) and the elastica.  Rows of plain numbers."""
    states, limit = branch_one(n_elements, loads, k=k, rtol=rtol)
    rows = []
    for p in loads:
        paper = cantilever(n_elements, p, 90.0, k=k, start="elastica")
        rod = paper.rod
        el = elastica_start(load_unit(rod, p), float(bending_stiffness(rod)), PAPER_LENGTH, 90.0, 101)
        zero = states.get(p)
        rows.append({
            "load": p,
            "zero": zero.to_json() if zero is not None else {"limit_load": limit},
            "elastica_start": paper.to_json(),
            "elastica": {"tip": [float(v) for v in el.tip], "tip_angle": float(el.tip_angle),
                         "kappa0": float(el.kappa0)},
            "centerline_zero": None if zero is None else np.asarray(zero.solution.X[:, 0]).tolist(),
            "centerline_elastica_start": np.asarray(paper.solution.X[:, 0]).tolist(),
        })
    return rows, limit


def fig11_table(n_values=(2, 4, 8, 16, 32, 64), loads=(0.001, 0.01), *, k=PAPER_K, top=0.05,
                rtol=1e-6):
    """Fig. 11(a, b): tip position against N at the given ``P / (mu* A)``, each with the
    procedure that produced it (branch-I continuation when reachable, else Newton from the
    elastica) and its stability; plus the branch-I limit load per N (continuation to `top`)."""
    rows = []
    for n in n_values:
        states, limit = branch_one(n, tuple(loads) + (top,), k=k, rtol=rtol)
        entry = {"elements": n, "limit_load": limit, "states": {}}
        for p in loads:
            res = states.get(p)
            if res is None:
                res = cantilever(n, p, 90.0, k=k, start="elastica")
            j = res.to_json()
            entry["states"][str(p)] = {"tip": j["tip"], "procedure": res.procedure,
                                       "stable": j["stable"], "converged": j["converged"]}
        rows.append(entry)
    return rows


def fig11c_table(n_values=(8, 16, 32, 64), load=0.05, *, branch="II", k=HOURGLASS_CONTROL_K,
                 reference_n=32, slenderness=PAPER_SLENDERNESS):
    """Fig. 11(c): the branch-II state at the highest load against N, each with its
    stability (3-D and in-plane) and hour-glass indicator.

    The state at ``reference_n`` comes from `cosserat_curled_branch`; finer N start from it
    resampled to their nodes (Newton at the load); coarser N run the protocol themselves --
    from the restricted finer state Newton diverges and the Newton homotopy
    (`continue_homotopy`) lands on other equilibria (zero clamp curvature, measured at
    N = 8, 16).

    Returns:
        rows ``{"elements", "tip", "kappa0", "converged", "stable", "unstable_in_plane",
        "unstable_out_of_plane", "hourglass", "procedure"}``.
    """
    lp, _ = cosserat_curled_branch(reference_n, load, slenderness=slenderness, k=k)
    sides = curled_sides(lp)
    if sides is None:
        raise RuntimeError(f"branch {branch} could not be traced at N = {reference_n}")
    X_ref = sides[branch][1][-1]
    rows = []
    for n in n_values:
        rod = paper_rod(n, slenderness, k=k)
        unit = load_unit(rod)
        b = cantilever_boundary(rod.reference, unit, 90.0)
        sol, procedure = None, ""
        if n >= reference_n:
            # prolongation: the finer rod's state is close to the resampled one
            sol = solve_equilibrium(rod, b, load=load, X0=resample(X_ref, n), stepping=DirectSolve(), throw=False)
            procedure = f"Newton from the N = {reference_n} state"
        if sol is None or not bool(sol.converged):
            # coarser rods: their own protocol (Newton, or a homotopy, from the restricted
            # finer state lands on other equilibria -- measured at N = 8, 16)
            sides_n = curled_sides(cosserat_curled_branch(n, load, slenderness=slenderness, k=k)[0])
            if sides_n is not None:
                sol = solve_equilibrium(rod, b, load=load, X0=sides_n[branch][1][-1], stepping=DirectSolve(),
                                        throw=False)
                procedure = "end-moment protocol at this N"
        if sol is None:
            sol = solve_equilibrium(rod, b, load=load, X0=resample(X_ref, n), stepping=DirectSolve(), throw=False)
            procedure = "not reached"
        st = planar_stability(rod, b, sol.X, load)
        rows.append({"elements": n, "tip": [float(v) for v in sol.X[-1, 0]],
                     "kappa0": clamp_curvature_of(rod, sol.X), "converged": bool(sol.converged),
                     "stable": bool(sol.min_eigenvalues[0] > 0),
                     "unstable_in_plane": st["unstable_in_plane"],
                     "unstable_out_of_plane": st["unstable_out_of_plane"],
                     "hourglass": float(hourglass_indicator(sol.X)), "procedure": procedure})
    return rows
