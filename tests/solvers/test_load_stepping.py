"""Issue 27 item 5: error-controlled load stepping (`LoadStepping()`, ``steps=None``) takes
the whole path where it is nearly linear, and never steps past a change of stability."""

import numpy as np
import pytest

import cosserat_jax as cj
from cosserat_jax import paper as problems


@pytest.mark.parametrize("n", [4, 12])  # dense Newton; BlockNewton (112 free unknowns)
def test_a_nearly_linear_path_is_one_increment_and_the_same_state(n):
    rod = problems.paper_rod(n)
    b = problems.cantilever_boundary(rod.reference, problems.load_unit(rod, 1e-4), 90.0)
    fixed = cj.solve_equilibrium(rod, b, load=1.0, stepping=cj.LoadStepping(steps=10))
    controlled = cj.solve_equilibrium(rod, b, load=1.0)
    assert int(controlled.load_steps) == 1 and int(fixed.load_steps) >= 10
    assert int(controlled.iterations) < int(fixed.iterations) / 3
    # both converged to the Newton tolerance 1e-10 of the scaled unknowns (L0 = 1 m)
    np.testing.assert_allclose(controlled.X, fixed.X, rtol=0, atol=1e-10)


def test_the_path_from_zero_stops_at_the_fold_instead_of_jumping_past_it():
    # N = 4 at the paper's k: branch I loses stability at a fold near P/(mu* A) = 0.0013
    # (the hour-glass limit point); a target of 0.05 lies beyond it
    n, target = 4, 0.05
    _, limit = problems.branch_one(n, loads=(0.001, target), rtol=1e-7)
    rod = problems.paper_rod(n)
    b = problems.cantilever_boundary(rod.reference, problems.load_unit(rod, target), 90.0)
    snapped = cj.solve_equilibrium(rod, b, load=1.0, stepping=cj.LoadStepping(steps=10), throw=False)
    stopped = cj.solve_equilibrium(rod, b, load=1.0, throw=False)
    assert not bool(stopped.converged) and stopped.result == cj.RESULTS.load_step_failed
    reached = float(stopped.load_factor) * target
    # stopped short of the fold, near it, on the stable branch
    assert 0.9 * limit < reached <= limit * (1 + 1e-6)
    assert int(stopped.negative_eigenvalues) == 0
    # the fixed-increment rule (kept for `steps=n`) goes on past it to another state
    assert float(snapped.load_factor) > float(stopped.load_factor)
