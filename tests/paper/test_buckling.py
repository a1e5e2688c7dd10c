"""Issue 3, Fig. 12: compressive end force; discrete critical load; bent states; stability."""

import json

import numpy as np
import pytest

from cosserat_jax import paper as problems
from cosserat_jax.cli import main
from helpers import figure_summary


def test_discrete_critical_load_is_close_to_euler():
    rc = problems.critical_load_ratio(8, 10.0)
    # close to, not exactly, Pcr (NOTES.md): discretisation (+) and shear (-) at N = 8
    assert 0.98 < rc < 1.03 and abs(rc - 1) > 1e-4
    # the figures' summary holds this ratio (the bisection's tolerance, 1e-7 relative)
    assert rc == pytest.approx(figure_summary()["fig12_critical_ratio_n8"], rel=1e-7)


@pytest.mark.parametrize("ratio", [0.9, 1.05, 1.5])
def test_straight_below_bent_above(ratio):
    res = problems.buckling(8, ratio, k=0.01)
    out = res.to_json()
    assert out["converged"]
    if ratio < 1:
        assert abs(out["tip"][0]) < 1e-12 and out["stable"]
        assert res.procedure == "straight"
    else:
        assert out["tip"][0] > 0.2 and out["stable"]  # bent, in-plane stable with k = 0.01
        assert res.procedure in ("elastica", "imperfection")


def test_paper_hourglass_constant_destabilises_bent_state():
    """With k = 0.001 the bent state at 1.5 Pcr is unstable through an hour-glass mode."""
    res = problems.buckling(8, 1.5, k=0.001)
    assert bool(res.solution.converged) and not bool(res.solution.stable)
    mode = np.asarray(res.solution.null_modes[0])
    d1x = mode[:, 1, 0]
    big = np.abs(d1x) > 0.2 * np.abs(d1x).max()
    assert np.all(np.sign(d1x[big][1:]) != np.sign(d1x[big][:-1]))  # alternating: hour-glass


def test_cli_buckling(capsys):
    assert main(["buckling", "--elements", "8", "--load-ratio", "0.9", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["converged"] and out["stable"] and set(out) >= {"tip", "kappa0", "limit_load"}
    assert main(["buckling", "--elements", "8", "--load-ratio", "-1"]) == 2
