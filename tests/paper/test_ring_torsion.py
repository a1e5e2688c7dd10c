"""Issue 3, Figs. 4 and 5: element-wise constructions against (103)/(104), (118)-(120);
connected chains under pure end moments/torques close into a ring / twist uniformly."""

import json

import numpy as np
import pytest
from scipy.optimize import brentq

import cosserat_jax as cj
from cosserat_jax import paper as problems
from cosserat_jax.cli import main
from helpers import figure_summary, run_notebook

MAT = cj.MooneyRivlin()
K, MU, E = float(MAT.bulk), float(MAT.mu), float(MAT.young)
G1 = float(cj.torsion_function(1.0))


def ring_closed_form(N, S):
    """(103), (104): lambda_3 from (104b) with lambdabar_1 from (104a)."""
    H = 1.0 / S
    t2 = np.tan(np.pi / N) ** 2
    a = E * H**2 / (9 * K) * N**2 * t2

    def lb2(l3):
        return l3**2 / (l3**3 - a)

    def f(l3):
        J = lb2(l3) * l3
        return J - 1 - J ** (-2 / 3) * MU / (3 * K) * (l3**2 - lb2(l3))

    l3 = brentq(f, a ** (1 / 3) * 1.0000001 + 1e-12, 3.0, xtol=1e-15, rtol=1e-15)
    lb = np.sqrt(lb2(l3))
    Mbar = N * lb**2 * np.tan(np.pi / N) / (np.pi * l3**2)
    return Mbar, lb / np.cos(np.pi / N) - 1, lb - 1, l3 - 1, lb**2 * l3 - 1


def torsion_closed_form(N, S):
    """(118)-(120): J from (119a), lambda_3 from the cubic (120), lambdabar from (119b)."""
    H = 1.0 / S
    t2 = np.tan(np.pi / N) ** 2
    J = 1 + 4 * MU * H**2 * G1 / (9 * K) * N**2 * t2
    b = 2 * J ** (2 / 3) * H**2 * G1 / 3 * N**2 * t2
    l3 = brentq(lambda x: x**3 + b * x - J, 0.0, 2.0, xtol=1e-15, rtol=1e-15)
    lb = np.sqrt(l3**2 + b)
    return N / np.pi * np.tan(np.pi / N), lb / np.cos(np.pi / N) - 1, l3 - 1, J - 1


CASES = [(N, S) for N in (4, 8, 16, 32, 64) for S in (5, 10, 100)]


@pytest.mark.parametrize("N, S", CASES)
def test_ring_element_wise_matches_eq_103_104(N, S):
    r = problems.ring_element(N, S)
    assert r.converged
    Mbar, e1, e2, e3, ev = ring_closed_form(N, S)
    # Newton 1e-10 on the scaled residual and a 1e-13 secant on beta: 1e-8 as required
    for got, want in ((r.normalized, Mbar), (r.eps1, e1), (r.eps2, e2), (r.eps3, e3), (r.epsv, ev)):
        assert abs(got - want) < 1e-8 * max(1.0, abs(want))
    assert r.closure_gap < 1e-12
    if S == 10:  # the figures' summary holds this row (Fig. 4, L0/H = 10)
        row = dict(figure_summary()["fig4"]["element-wise, L0/H=10"])[N]
        assert r.normalized == pytest.approx(row["normalized"], rel=1e-9)
        assert r.eps1 == pytest.approx(row["eps1"], rel=1e-9)


@pytest.mark.parametrize("N, S", CASES)
def test_torsion_element_wise_matches_eq_118_120(N, S):
    r = problems.torsion_element(N, S)
    assert r.converged
    Tbar, e1, e3, ev = torsion_closed_form(N, S)
    for got, want in ((r.normalized, Tbar), (r.eps1, e1), (r.eps2, e1), (r.eps3, e3), (r.epsv, ev)):
        assert abs(got - want) < 1e-8 * max(1.0, abs(want))


@pytest.mark.parametrize("N", [4, 8])
def test_ring_chain_closes_uniformly(N):
    r = problems.ring_chain(N, 10.0)
    assert r.converged
    assert r.closure_gap < 1e-12  # round-off of O(N) additions of O(1) coordinates
    X = np.asarray(r.solution.X)
    lam1 = np.linalg.norm(X[:, 1], axis=1)
    assert np.ptp(lam1) < 1e-9  # uniform deformation
    # the chain's moment differs from the element-wise construction (see NOTES.md)
    assert abs(r.normalized - problems.ring_element(N, 10.0).normalized) > 1e-3


def test_torsion_chain_twists_uniformly():
    r = problems.torsion_chain(8, 10.0)
    assert r.converged
    X = np.asarray(r.solution.X)
    assert np.ptp(np.linalg.norm(X[:, 1], axis=1)) < 1e-9
    assert np.ptp(np.diff(X[:, 0, 2])) < 1e-12


def test_cli_ring_and_torsion_json(capsys):
    assert main(["ring", "--elements", "8", "--slenderness", "10", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) >= {"moment_normalized", "eps1", "eps2", "eps3", "epsv", "closure_gap"}
    assert abs(out["moment_normalized"] - ring_closed_form(8, 10)[0]) < 1e-8
    assert main(["torsion", "--elements", "8", "--slenderness", "10", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) >= {"torque_normalized", "eps1", "eps3", "epsv"}
    assert abs(out["torque_normalized"] - 8 / np.pi * np.tan(np.pi / 8)) < 1e-8


def test_notebook_ring_and_torsion_runs():
    # last in this module: it reuses the programs compiled by the tests above
    run_notebook("ring_and_torsion")
