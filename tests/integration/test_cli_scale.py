"""Issue 27 acceptance at scale: the CLI's cantilever at N = 1024 and its vibration at
N = 2048 take the O(N) paths (element-Hessian Newton, the structured eigen-check, the
shift-invert lowest modes) and report through the JSON contract.  (N = 16384 and the
sweep at N = 1024: benchmarks/bench_latency.py --big and benchmarks/README.md.)"""

import json

import numpy as np

from cosserat_jax import bending_stiffness, elastica, paper
from cosserat_jax._static import EIGEN_THRESHOLD
from cosserat_jax.cli import main


def _json(argv, capsys):
    code = main(argv + ["--json"])
    out = capsys.readouterr().out
    return code, json.loads(out, parse_constant=lambda name: (_ for _ in ()).throw(AssertionError(name)))


def test_cantilever_at_1024_elements_is_solved_and_checked_in_o_n(capsys):
    n = 1024
    assert 9 * (n + 1) - 5 > EIGEN_THRESHOLD  # the structured check, not the dense one
    code, res = _json(["cantilever", "--elements", str(n), "--load", "0.01", "--angle", "90"], capsys)
    assert code == 0 and res["converged"] is True and res["reason"] == ""
    assert res["stable"] is True and res["negative_eigenvalues"] == 0 and res["limit_load"] is None
    assert res["min_eigenvalue"] is not None and res["min_eigenvalue"] > 0
    # the oracle: the inextensible elastica of the same bending stiffness; the rod's own
    # extension and shear (P/(E A) = 0.004, P/(mu A) = 0.01 at slenderness 10) move the
    # tip by up to ~1e-2 of the length
    rod = paper.paper_rod(8)
    ref = elastica(paper.load_unit(rod, 0.01), float(bending_stiffness(rod)), 1.0, 90.0)
    tip = np.asarray(res["tip"])
    assert bool(ref.converged)
    np.testing.assert_allclose(tip, np.asarray(ref.tip), atol=1.5e-2)


def test_vibrate_at_2048_elements_gives_the_beam_frequencies(capsys):
    code, res = _json(["vibrate", "--elements", "2048", "--modes", "6"], capsys)
    assert code == 0 and len(res["frequencies_hz"]) == 6
    # the two lowest are the square section's degenerate first bending pair, and within
    # the shear/rotary-inertia correction (slenderness 10: a few per cent) of
    # Bernoulli-Euler's 1.8751^2 / (2 pi L^2) sqrt(E I / (rho A))
    f = np.asarray(res["frequencies_hz"])
    assert abs(f[1] - f[0]) <= 1e-8 * f[0]
    ratio = np.asarray([r for r in res["ratio_to_bernoulli_euler"] if r is not None])
    assert np.all((ratio > 0.9) & (ratio < 1.0))
    assert sorted(res["mode_kinds"][:2]) == ["bending-1", "bending-2"]
