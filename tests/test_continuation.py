"""Issue 4: batched solves, pseudo-arclength continuation through folds, stability split,
self-contact."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import cosserat_jax as cj
from cosserat_jax import problems
from cosserat_jax._continuation import continue_load, planar_stability, pseudo_arclength, solve_batch
from cosserat_jax._postprocess import self_contact
from cosserat_jax._solution import result_messages
from cosserat_jax.cli import main

# von Mises two-bar truss: bars from (+-a, 0) to the apex at height h - w, axial stiffness
# EA; vertical load P.  P(w) = 2 EA y (1/L - 1/L0), y = h - w, L = sqrt(a^2 + y^2).
# dP/dy = 0 at L^3 = a^2 L0: the closed-form folds at P = +-P* (snap-through).
A_, H_, EA_ = 1.0, 0.5, 1.0
L0_ = np.hypot(A_, H_)
L_STAR = (A_ * A_ * L0_) ** (1 / 3)
Y_STAR = np.sqrt(L_STAR**2 - A_ * A_)
P_STAR = 2 * EA_ * Y_STAR * (1 / L_STAR - 1 / L0_)


def truss_residual(u, P, args):
    y = H_ - u[0]
    return jnp.atleast_1d(2 * EA_ * y * (1 / jnp.sqrt(A_**2 + y**2) - 1 / L0_) - P)


def test_arclength_passes_both_folds_of_the_two_bar_truss():
    # Natural stepping in P cannot pass P*; the arclength path goes through both folds,
    # snaps to the inverted configuration and reaches 2 P*.  Fold loads within 1e-6 of
    # the closed form (located by regula falsi to 1e-6 P*; observed ~1e-12).
    path = pseudo_arclength(truss_residual, jnp.zeros(1), 0.0, lam_stop=2 * P_STAR, ds=0.05,
                            lam_scale=P_STAR)
    assert path.completed and path.lam[-1] == pytest.approx(2 * P_STAR, rel=1e-12)
    folds = path.folds
    assert [np.sign(f.lam) for f in folds] == [1.0, -1.0]
    for f in folds:
        assert abs(abs(f.lam) - P_STAR) < 1e-6 * P_STAR
    assert folds[0].u[0] == pytest.approx(H_ - Y_STAR, abs=1e-5)
    # stable (dR/dw > 0) before the first fold, unstable between the folds, stable after
    i0, i1 = folds[0].index, folds[1].index
    assert np.all(path.eigenvalues[: i0 + 1, 0] > 0)
    assert np.all(path.eigenvalues[i0 + 1 : i1 + 1, 0] < 0)
    assert np.all(path.eigenvalues[i1 + 1 :, 0] > 0)
    assert not path.bifurcations


def _cantilever(n):
    rod = problems.paper_rod(n)
    unit = float(rod.material.mu) * float(rod.reference.area)  # P for P/(mu* A) = 1
    return rod, problems.cantilever_boundary(rod.reference, unit, 90.0)


def test_branch_one_fold_by_arclength_equals_bisection():
    # Two independent locations of the hour-glass limit point of branch I (N = 4,
    # k = 0.001): the fold of the arclength path, and `branch_one`'s bisection on the
    # stability of natural-continuation states (rtol 1e-8).  Agree to 1e-6.
    rod, b = _cantilever(4)
    lp = continue_load(rod, b, lam_stop=0.05, lam_scale=0.01, stop_at_first_fold=True)
    assert len(lp.limit_points) == 1
    _, limit = problems.branch_one(4, loads=(0.001, 0.05), rtol=1e-8)
    assert lp.limit_points[0] == pytest.approx(limit, rel=1e-6)
    i = lp.path.folds[0].index
    assert np.all(lp.stable[: i + 1]) and not lp.stable[i + 1]
    assert np.all(np.diff(lp.lam[: i + 1]) > 0)  # the load rises up to the fold
    # the mode lost at the fold is in-plane (the hour-glass mode), out-of-plane stays stable
    st = planar_stability(rod, b, lp.X[i + 1], lp.lam[i + 1])
    assert st["unstable_in_plane"] == 1 and st["unstable_out_of_plane"] == 0
    assert st["coupling_in_plane"] < 1e-12  # the planar state decouples the two blocks
    assert lp.hourglass[i + 1] > lp.hourglass[1]


def test_batched_solves_equal_single_solves_and_isolate_failures():
    rod, b = _cantilever(4)
    loads = jnp.array([0.0005, 0.001, 1e3])  # the last, P/(mu* A) = 1000, cannot be reached
    kw = {"load_steps": 2}  # the sweep command's settings: one compilation for both tests
    batch = solve_batch(rod, b, loads, **kw)
    conv = np.asarray(batch.converged)
    assert conv.tolist() == [True, True, False]
    msgs = result_messages(batch.result)
    assert msgs[:2] == ["", ""] and msgs[2] != ""  # the failure says why
    for i in (0, 1):
        single = cj.solve_equilibrium(rod, b, load=loads[i], **kw)
        # both converge to the same Newton tolerance (1e-10 on the scaled residual)
        np.testing.assert_allclose(batch.X[i], single.X, rtol=0, atol=1e-9)
    # any scalar parameter: a batch of rods with different hour-glass constants k
    ks = jnp.array([1e-3, 1e-2, 1e-1])
    rods = jax.vmap(lambda k: problems.paper_rod(4, k=k))(ks)
    by_k = solve_batch(rods, b, jnp.full(3, 0.001), batched_rod=True, **kw)
    assert np.all(np.asarray(by_k.converged))
    ref = cj.solve_equilibrium(problems.paper_rod(4, k=1e-2), b, load=0.001, **kw)
    np.testing.assert_allclose(by_k.X[1], ref.X, atol=1e-9)


def test_self_contact():
    rod = problems.paper_rod(16)
    touching, gap = self_contact(rod, rod.reference.nodes)
    # straight, N = 16: the nearest checked pair (more than 2H apart along the rod) is
    # 4 element lengths apart: gap = 0.25 - H
    assert not bool(touching) and float(gap) == pytest.approx(0.15, rel=1e-12)
    # a ring of radius R closed to within 2 % of its circumference: the ends overlap
    R = 1.0 / (2 * np.pi * 0.98)
    ring = cj.arc_rod(16, radius=R, angle=2 * np.pi * 0.98, height=0.1, width=0.1)
    rod_r = cj.make_rod(ring)
    touching, gap = self_contact(rod_r, ring.nodes)
    end_gap = 2 * np.pi * R * 0.02  # chord ~ arc for a small angle
    assert bool(touching) and float(gap) == pytest.approx(end_gap - 0.1, abs=2e-3)


def test_cli_sweep_branch_one(capsys):
    code = main(["sweep", "--loads", "0.0004:0.002:5", "--angle", "90", "--elements", "4", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0
    assert set(out) >= {"load", "tip", "kappa0", "converged", "stable", "hourglass", "limit_points"}
    assert len(out["load"]) == 5 and len(out["tip"]) == 5
    # N = 4: branch I ends at its limit point ~0.0013; loads beyond it are not on branch I
    assert len(out["limit_points"]) == 1 and 0.0012 < out["limit_points"][0] < 0.0014
    assert out["converged"] == [True, True, True, False, False]
    assert all(out["stable"][:3])


def test_elastica_curled_branch_has_a_fold():
    # The elastica's curled branch (through the roots of the shooting residual at
    # P/(mu* A) = 0.05 other than branch I's) turns at a fold: there the residual and its
    # derivative in kappa(0) both vanish (checked independently of the regula falsi), at
    # P/(mu* A) ~ 0.0215 (the paper: branches II and III "nearly coincide" at ~0.022).
    from cosserat_jax._elastica import end_moment_residual

    EI = 2.5e10 * 0.1**4 / 12
    q_top = 0.05 * 1e8 / EI  # q = P L^2 / EI for the paper's rod
    br = problems.elastica_branches(q_top, 90.0, max_points=300)
    assert br["I"].completed and not br["I"].folds  # branch I of the elastica has no fold
    (curled,) = br["curled"]
    assert curled.completed
    (fold,) = curled.folds
    alpha = jnp.deg2rad(90.0)
    u = jnp.asarray(fold.u)
    assert abs(float(end_moment_residual(u, fold.lam, alpha)[0])) < 1e-9
    dR = float(jax.jacfwd(end_moment_residual)(u, fold.lam, alpha)[0, 0])
    slope = float(jax.jacfwd(end_moment_residual)(jnp.asarray(curled.u[0]), q_top, alpha)[0, 0])
    assert abs(dR) < 1e-4 * abs(slope)
    assert 0.021 < fold.lam * EI / 1e8 < 0.022
