"""Issue 3, Fig. 11 on small N: both procedures, stability, branch-I limit point.

(`problems.fig8_table` is run by `cosserat-jax figures`; its parts -- both procedures agree
at small load, the limit point reported instead of a state -- are tested here and in
test_static.py without a table of their own, to keep the suite's compile time down.)"""

import numpy as np
import pytest

from cosserat_jax import bending_stiffness, elastica, paper as problems, solve_equilibrium
from helpers import figure_summary


def test_branch_one_limit_is_located_to_1e6():
    states, limit = problems.branch_one(4, loads=(0.001, 0.05), rtol=1e-7)
    rod = problems.paper_rod(4)
    b = problems.cantilever_boundary(rod.reference, float(rod.material.mu) * 0.01, 90.0)
    X = states[0.001].solution.X
    below = solve_equilibrium(rod, b, load=limit * (1 - 1e-6), X0=X, load_start=0.001, throw=False)
    above = solve_equilibrium(rod, b, load=limit * (1 + 1e-6), X0=X, load_start=0.001, throw=False)
    assert bool(below.converged) and float(below.min_eigenvalues[0]) > 0
    assert not (bool(above.converged) and float(above.min_eigenvalues[0]) > 0)


def test_fold_estimate_is_exact_for_a_square_root_eigenvalue():
    # Near a fold the lowest eigenvalue vanishes like c sqrt(P_c - P): the secant of its
    # square through two states is exact for that law (float64 round-off), and no estimate
    # is made from a single state, states closer than the spacing, or a rising eigenvalue.
    lam = lambda p: 3e-4 * np.sqrt(0.0031 - p)
    stable = [(p, lam(p)) for p in (0.001, 0.002, 0.0029, 0.00295)]
    assert problems.fold_estimate(stable, 1e-4) == pytest.approx(0.0031, rel=1e-12)
    assert problems.fold_estimate(stable[:1], 1e-4) is None
    assert problems.fold_estimate(stable, 1.0) is None
    assert problems.fold_estimate([(0.001, 1e-5), (0.002, 2e-5)], 1e-4) is None


def test_fig11_rows_small():
    rows = problems.fig11_table((2, 4, 8), loads=(0.001,), rtol=1e-3)
    r2, r4, r8 = rows
    # N = 2 is too coarse: branch I meets an hour-glass limit point below 0.001 (the clamp
    # section contracts by ~20 %), and Newton from the elastica fails -- both reported
    assert r2["limit_load"] is not None and r2["limit_load"] < 0.001
    assert not r2["states"]["0.001"]["converged"]
    # the failed solve returns its start, the elastica centreline at the nodes, unchanged
    # (no step of the final check is taken from a state that is not an equilibrium)
    rod2 = problems.paper_rod(2)
    el = elastica(0.001 * float(rod2.material.mu * rod2.reference.area), float(bending_stiffness(rod2)),
                  1.0, 90.0, n_points=3)
    np.testing.assert_allclose(r2["states"]["0.001"]["tip"], el.tip, rtol=0, atol=1e-12)  # round-off
    for r in (r4, r8):
        s = r["states"]["0.001"]
        assert s["converged"] and s["stable"] and s["procedure"] == "zero"
    # "four elements are sufficient for a nominal load of 0.001" (Fig. 11a, a graphical
    # statement): the N = 4 and N = 8 tip deflections differ by 1.0 % (measured); the bound
    # 1.5 % keeps this within plotting accuracy and fails if the element degrades
    t4, t8 = (r["states"]["0.001"]["tip"][0] for r in (r4, r8))
    # the figures' summary (Fig. 11, same N, same procedures) holds these tips
    summary = {r["elements"]: r for r in figure_summary()["fig11"]}
    for r in (r4, r8):
        np.testing.assert_allclose(r["states"]["0.001"]["tip"], summary[r["elements"]]["states"]["0.001"]["tip"],
                                   atol=1e-9)  # Newton's tolerance
    assert abs(t4 - t8) < 0.015 * t8
    # the branch-I limit load grows with N (NOTES.md)
    assert r2["limit_load"] < r4["limit_load"] < r8["limit_load"]
