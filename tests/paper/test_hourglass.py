"""Issue 4, item 5: the hour-glass control option (``k = HOURGLASS_CONTROL_K``) removes the
spurious branch-I limit point and leaves the physical responses unchanged.

The issue's acceptance threshold for the responses is 1e-3 relative;
benchmarks/hourglass_study.py measured at most 1.7e-7 (docs/hourglass.md)."""

import numpy as np
import pytest

import cosserat_jax as cj
from cosserat_jax import continue_load, paper as problems

KC = cj.HOURGLASS_CONTROL_K
RESPONSE_RTOL = 1e-3  # the requirement


# N = 8 and 64 too in benchmarks/hourglass_study.py (no limit up to 0.05); left out here for time
@pytest.mark.parametrize("n", [16, 32])
def test_hourglass_control_has_no_limit_point_on_branch_one(n):
    rod = problems.paper_rod(n, k=KC)
    unit = problems.load_unit(rod)
    b = problems.cantilever_boundary(rod.reference, unit, 90.0)
    lp = continue_load(rod, b, lam_stop=0.05, lam_scale=0.05, solver=cj.PseudoArclength(ds=0.1, ds_max=0.5))
    assert lp.path.completed and lp.lam[-1] == pytest.approx(0.05, rel=1e-12)
    # no eigenvalue sign change on the way (no fold, no bifurcation), every state stable,
    # and the load rises monotonically along the path
    assert not lp.path.special
    assert np.all(lp.stable)
    assert np.all(np.diff(lp.lam) > 0)


def _responses(k):
    ring = problems.ring_element(4, 10.0, k=k)
    tor = problems.torsion_element(4, 10.0, k=k)
    _, _, uni = problems.uniaxial(16, 0.3, k=k)
    # N = 16 cantilevers (one compilation): Timoshenko regime, a finite load below the
    # paper-k limit of N = 16 (0.0079), and the thin rod (elastica regime)
    small = problems.cantilever(16, 1e-6, 90.0, k=k, load_steps=1)
    finite = problems.cantilever(16, 0.005, 90.0, k=k, load_steps=5)
    rod = problems.paper_rod(16, 100.0, k=k)
    load = 2.0 * float(cj.bending_stiffness(rod)) / problems.load_unit(rod)
    thin = problems.cantilever(16, load, 90.0, slenderness=100.0, k=k, load_steps=5)
    for s in (ring.solution, tor.solution, uni, small.solution, finite.solution, thin.solution):
        assert bool(s.converged)
    return {"ring": ring.normalized, "torsion": tor.normalized, "uniaxial": float(uni.X[-1, 0, 2]),
            "small": small.tip, "finite": finite.tip, "thin": thin.tip}


def test_hourglass_control_keeps_the_physical_responses():
    paper, control = _responses(0.001), _responses(KC)
    for name in paper:
        a, b = np.atleast_1d(paper[name]), np.atleast_1d(control[name])
        assert np.max(np.abs(b - a)) <= RESPONSE_RTOL * np.max(np.abs(a)), name


def test_curled_branch_at_the_papers_k_falls_back_to_the_papers_procedure():
    # Issue 27 item 8: at the paper's k = 0.001 the end-moment protocol does not trace the
    # curled branches; `--branch III` then solves from the curled elastica (the paper's
    # procedure) and reports the state with its stability and hour-glass indicator.
    import jax
    from cosserat_jax._potential import total_potential
    from cosserat_jax.paper._cantilever import _branch_from_elastica

    rod = problems.paper_rod(16)
    b = problems.cantilever_boundary(rod.reference, problems.load_unit(rod), 90.0)
    res = _branch_from_elastica(rod, b, 0.03, "III")
    out = res.to_json()
    assert out["converged"] and out["residual"] < 1e-10 and "curled elastica" in out["procedure"]
    assert out["kappa0"] < 0  # III curls back (README)
    # the inertia of the reported state against an independent count: the unscaled
    # Hessian of the potential on the free components (congruent to the solver's scaled
    # tangent, so the same number of negative eigenvalues by Sylvester's law)
    H = jax.hessian(lambda X: total_potential(rod, b, X, 1.0))(res.solution.X).reshape(17 * 9, -1)
    free = np.flatnonzero(~b.fixed.reshape(-1))
    ev = np.linalg.eigvalsh(np.asarray(H)[np.ix_(free, free)])
    assert out["negative_eigenvalues"] == int(np.sum(ev < 0)) > 0 and out["stable"] is False
    # the paper's k leaves an hour-glass mode in this state, which k = 0.1 suppresses
    # (alternating section stretches of a few per mille, against 1e-7 on branch I)
    assert out["hourglass"] > 1e-3


def test_notebook_hourglass_control_runs():
    from helpers import run_notebook

    ns = run_notebook("hourglass_control", N=16)
    # the paper's k meets its spurious limit point below 0.05 (N = 16: 0.0079); control has none
    assert len(ns["with_paper_k"].limit_points) == 1 and not ns["with_control"].path.special
