"""Issue 4: batched solves, pseudo-arclength continuation through folds, stability split,
self-contact."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import cosserat_jax as cj
from cosserat_jax import (
    continue_load,
    paper as problems,
    planar_stability,
    pseudo_arclength,
    result_messages,
    self_contact,
    solve_batch,
)
from cosserat_jax.cli import main
from helpers import run_notebook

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
    path = pseudo_arclength(truss_residual, jnp.zeros(1), 0.0, lam_stop=2 * P_STAR, lam_scale=P_STAR,
                            solver=cj.PseudoArclength(ds=0.05))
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


def test_arclength_refuses_the_steps_accept_refuses():
    # the truss path, with every point beyond w = 0.3 refused (a wall, say): the path stops
    # there with its reason, and no accepted point passes it
    wall = 0.3
    path = pseudo_arclength(truss_residual, jnp.zeros(1), 0.0, lam_stop=2 * P_STAR, lam_scale=P_STAR,
                            solver=cj.PseudoArclength(ds=0.05), accept=lambda y0, y1: float(y1[0]) <= wall)
    assert not path.completed and path.result == cj.CONTINUATION_RESULTS.infeasible_step
    assert np.max(path.u[:, 0]) <= wall and np.max(path.u[:, 0]) > wall - 0.05
    assert "feasible set" in path.reason


def _cantilever(n):
    rod = problems.paper_rod(n)
    unit = problems.load_unit(rod)  # P for P/(mu* A) = 1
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
    # generalized eigenvalues with the mass operator: M > 0, so (Sylvester) each state has
    # as many negative w^2 as negative tangent eigenvalues (6 of each kept per point)
    w2 = cj.path_frequencies(rod, lp, n_modes=6)
    assert w2.shape == (len(lp.lam), 6)
    np.testing.assert_array_equal(np.sum(w2 < 0, axis=1), np.sum(lp.eigenvalues < 0, axis=1))
    assert np.all(w2[: i + 1, 0] > 0) and w2[i + 1, 0] < 0


@pytest.mark.parametrize("steps", [dict(ds=0.1, ds_max=0.5), dict(ds=0.2, ds_max=1.0)], ids=["0.1", "0.2"])
def test_long_steps_do_not_go_over_branch_one_s_fold(steps):
    # N = 8, k = 0.001: steps of these lengths once went over the fold onto a branch beyond
    # it with one negative eigenvalue (ds = 0.1 there: reported as a bifurcation at 0.0031025
    # and continued to lam_stop; the same at N = 16 with 0.2 and N = 32 with 0.1).  A zero
    # eigenvalue located where dlam/ds runs back now means the step jumped: it is retried
    # shorter.  The fold against `branch_one`'s bisection (rtol 1e-8): measured 1e-7 apart,
    # bound 1e-5 (the fold's location, lam bracket 1e-8, and a flat lam there)
    rod, b = _cantilever(8)
    lp = continue_load(rod, b, lam_stop=0.05, lam_scale=0.05, stop_at_first_fold=True,
                       solver=cj.PseudoArclength(max_points=400, **steps))
    assert lp.path.result == cj.CONTINUATION_RESULTS.stopped_at_fold and not lp.path.bifurcations
    _, limit = problems.branch_one(8, loads=(0.001, 0.05), rtol=1e-8)
    assert lp.limit_points[0] == pytest.approx(limit, rel=1e-5)
    assert np.max(lp.lam) <= limit * (1 + 1e-6)


def test_batched_solves_equal_single_solves_and_isolate_failures():
    rod, b = _cantilever(4)
    loads = jnp.array([0.0005, 0.001, 1e3])  # the last, P/(mu* A) = 1000, cannot be reached
    kw = {"stepping": cj.LoadStepping(steps=2)}  # the sweep command's settings: one compilation for both tests
    batch = solve_batch(rod, b, loads, **kw)
    conv = np.asarray(batch.converged)
    assert conv.tolist() == [True, True, False]
    msgs = result_messages(batch.result)
    assert msgs[:2] == ["", ""] and msgs[2] != ""  # the failure says why
    for i in (0, 1):
        single = cj.solve_equilibrium(rod, b, load=loads[i], **kw)
        # both converge to the same Newton tolerance (1e-10 on the scaled residual)
        np.testing.assert_allclose(batch.X[i], single.X, rtol=0, atol=1e-9)
    # a small concrete batch runs case by case through the single solve's program (the
    # default); batch_size=1 forces the mapped solve, which gradients and vmap take
    mapped = solve_batch(rod, b, loads, batch_size=1, **kw)
    assert np.asarray(mapped.converged).tolist() == conv.tolist() and result_messages(mapped.result) == msgs
    np.testing.assert_allclose(mapped.X[:2], batch.X[:2], rtol=0, atol=1e-9)
    assert batch.min_eigenvalues.shape == mapped.min_eigenvalues.shape == (3, 6)
    # any scalar parameter: a batch of rods with different hour-glass constants k
    ks = jnp.array([1e-3, 1e-2, 1e-1])
    rods = jax.vmap(lambda k: problems.paper_rod(4, k=k))(ks)
    by_k = solve_batch(rods, b, jnp.full(3, 0.001), batched_rod=True, **kw)
    assert np.all(np.asarray(by_k.converged))
    ref = cj.solve_equilibrium(problems.paper_rod(4, k=1e-2), b, load=0.001, **kw)
    np.testing.assert_allclose(by_k.X[1], ref.X, atol=1e-9)
    # a batch of boundaries: the end force at 90 deg (the first two cases) and at 45 deg
    unit = problems.load_unit(rod)
    b45 = problems.cantilever_boundary(rod.reference, unit, 45.0)
    stacked = jax.tree_util.tree_map(lambda *a: jnp.stack(a), b, b, b45)
    by_b = solve_batch(rod, stacked, jnp.array([0.0005, 0.001, 0.001]), batched_boundary=True, batch_size=1, **kw)
    np.testing.assert_allclose(by_b.X[:2], batch.X[:2], rtol=0, atol=1e-9)
    single = cj.solve_equilibrium(rod, b45, load=0.001, **kw)
    assert bool(by_b.converged[2]) and float(jnp.max(jnp.abs(single.X - batch.X[1]))) > 1e-3  # a different state
    np.testing.assert_allclose(by_b.X[2], single.X, rtol=0, atol=1e-9)
    with pytest.raises(ValueError, match="batched_boundary=True needs every array"):
        solve_batch(rod, b, loads, batched_boundary=True, **kw)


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


# ----------------------------------------------------------------------------- branches II, III

KC = cj.HOURGLASS_CONTROL_K


@pytest.fixture(scope="module")
def curled8():
    """The curled curve at N = 8 with hour-glass control, from the paper's end-moment
    protocol (cached by `cosserat_curled_branch`, shared with the CLI tests below)."""
    lp, _ = problems.cosserat_curled_branch(8, 0.05, k=KC)
    assert lp is not None and lp.path.completed
    return lp


# slow: outside the default run (15-minute CI budget); `pytest -m slow` runs it
@pytest.mark.slow
def test_end_moment_protocol_and_elastica_start_trace_one_curve(curled8):
    # Two independent routes to branches II/III: the temporary end moment (curled8) and
    # Newton from a curled elastica root.  They must find the same curve: the same fold
    # (each located to 1e-6 by the arclength monitor) and the same state at the top load.
    lp_el, _ = problems.cosserat_curled_branch(8, 0.05, k=KC, start="elastica")
    assert lp_el is not None
    (f1,), (f2,) = curled8.path.folds, lp_el.path.folds
    assert f1.lam == pytest.approx(f2.lam, rel=2e-6)
    s1, s2 = problems.curled_sides(curled8), problems.curled_sides(lp_el)
    for br in ("II", "III"):
        np.testing.assert_allclose(s1[br][1][-1], s2[br][1][-1], atol=1e-7)  # Newton tolerance 1e-10
    # the paper: "at the nominal load of about 0.022 ... branches II and III nearly coincide"
    assert 0.02 < f1.lam < 0.025


def test_branch_three_is_stable_in_plane_only(curled8):
    sides = problems.curled_sides(curled8)
    rod = problems.paper_rod(8, k=KC)
    b = _cantilever(8)[1]
    lam3, X3 = sides["III"]
    lam2, X2 = sides["II"]
    st3 = planar_stability(rod, b, X3[-1], lam3[-1])
    st2 = planar_stability(rod, b, X2[-1], lam2[-1])
    # branch III: no in-plane negative eigenvalue, one out-of-plane (the loop tilts out of
    # the plane); branch II: unstable in the plane as well
    assert (st3["unstable_in_plane"], st3["unstable_out_of_plane"]) == (0, 1)
    assert st2["unstable_in_plane"] >= 1
    # both sides rise from the fold
    for lam, _ in sides.values():
        assert lam[0] >= curled8.limit_points[0] * (1 - 1e-9) and np.all(np.diff(lam) > 0)


def test_branch_two_continued_beyond_its_first_self_contact(curled8):
    # from 0.05 up to 0.1: without contact the loop closes through itself; with it the loop
    # rests on itself, every point feasible, and the contact force grows with the load
    rod = problems.paper_rod(8, k=KC)
    touching, free = problems.curled_in_contact(8, "II", 0.1)
    assert touching.completed and free.completed
    c = touching.contact
    assert np.all(c.min_gap > 0) and np.all(np.isfinite(c.min_gap))
    free_gap = np.array([float(self_contact(rod, x)[1]) for x in free.X])
    crossed = free.lam[np.argmax(free_gap < 0)]
    assert np.any(free_gap < 0) and 0.05 < crossed < 0.1  # the free branch interpenetrates ...
    # ... and the contact path carries a contact force from about there on, growing
    on = c.active_contacts > 0
    assert on[-1] and not on[0] and np.all(c.rod_contact_force[~on] == 0)
    first = touching.lam[np.argmax(on)]
    assert first < crossed  # the barrier acts before the surfaces would meet (within d_hat)
    assert np.all(np.diff(c.rod_contact_force[on]) > 0)
    # Before the barrier comes on the two problems are one: the barrier adds exact zeros
    # beyond d_hat, so the two continuations take the same steps to the same points
    i = int(np.argmax(on)) - 1
    np.testing.assert_array_equal(touching.lam[:i], free.lam[:i])
    np.testing.assert_allclose(touching.tip[:i], free.tip[:i], atol=1e-12)
    # past it they part: at the top the free loop has passed through itself
    assert np.linalg.norm(touching.tip[-1] - free.tip[-1]) > 1e-2 * float(rod.reference.total_length)

    # Fig. 9's contact-on state at the top, by another route: continued with contact from
    # the free path's last state whose surfaces are apart (above 0.05, where the whole-branch
    # continuation started).  The same equilibrium, to the corrector's tolerance (1e-8 on the
    # scaled unknowns, d0* over L0; measured 7.8e-16: both routes end in a Newton solve at
    # exactly 0.1); the contact force to 1e-3 (the barrier's force varies like 1/gap, the
    # gap 3e-5 m: an error of 1e-8 m in the state moves it by ~1e-8/3e-5 = 3e-4 of itself;
    # measured 4.4e-13)
    b = problems.cantilever_boundary(rod.reference, problems.load_unit(rod), 90.0)
    on = problems.in_contact_state(rod, b, free.lam, free.X, 0.1)
    assert on is not None and crossed > on["from_load"] > 0.05
    assert on["min_gap"] > 0 and on["active_contacts"] > 0
    np.testing.assert_allclose(on["X"], touching.X[-1], atol=1e-8 * float(rod.reference.total_length))
    np.testing.assert_allclose(on["rod_contact_force"], touching.contact.rod_contact_force[-1], rtol=1e-3)
    assert on["stable"] == bool(touching.stable[-1])
    # the figure draws it in place of the state that passes through itself
    import matplotlib
    matplotlib.use("Agg")
    from cosserat_jax.figures import plotting
    row = {"X": [free.X[-1]], "stable": [False], "stable_in_plane": [False], "touching": [True], "contact": [on]}
    empty = {"X": [None], "stable": [None], "stable_in_plane": [None], "touching": [None], "contact": [None]}
    f9 = {"loads": [0.1], "elements": 8, "k": KC, "I": empty, "II": row, "III": empty,
          "elastica": {"I": [None], "II": [None], "III": [None]}}
    fig = plotting.figure9(f9)
    labels = fig.axes[0].get_legend_handles_labels()[1]
    assert any("in contact" in t for t in labels) and any("passes through itself" in t for t in labels)


def test_cli_cantilever_branch_three(curled8, capsys):
    code = main(["cantilever", "--elements", "8", "--load", "0.05", "--k", str(KC), "--branch", "III",
                 "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out["converged"] and out["kappa0"] < 0
    X3 = problems.curled_sides(curled8)["III"][1][-1]
    np.testing.assert_allclose(out["tip"], X3[-1, 0], atol=1e-7)
    # below the fold the branch does not exist: not converged, exit 3 (limit point)
    code = main(["cantilever", "--elements", "8", "--load", "0.01", "--k", str(KC), "--branch", "II",
                 "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 3 and not out["converged"]


# slow: outside the default run (15-minute CI budget); `pytest -m slow` runs it
@pytest.mark.slow
def test_newton_homotopy_moves_a_state_to_another_n():
    # branch I at a small load has one stable equilibrium: the N = 8 state resampled to
    # N = 4 and moved by the homotopy must equal N = 4's continuation-from-zero state
    # (the solves use the settings of tests above: no new compilations for them)
    rod8, b8 = _cantilever(8)
    fine = cj.solve_equilibrium(rod8, b8, load=0.001, stepping=cj.LoadStepping(steps=8), check=None, throw=False)
    rod, b = _cantilever(4)
    coarse = cj.solve_equilibrium(rod, b, load=0.001, stepping=cj.LoadStepping(steps=2))
    assert bool(fine.converged) and bool(coarse.converged) and bool(coarse.stable)
    hp = cj.continue_homotopy(rod, b, problems.resample(fine.X, 4), lam=0.001)
    assert hp.path.completed and hp.lam[-1] == pytest.approx(1.0, rel=1e-12)
    np.testing.assert_allclose(hp.X[-1], coarse.X, atol=1e-8)  # Newton tolerance 1e-10


def test_notebook_branches_and_stability_runs():
    # last in this module: it reuses the programs compiled by the tests above
    run_notebook("branches_and_stability")


def test_notebook_batched_sweeps_runs():
    # last in this module: it reuses the programs compiled by the tests above
    run_notebook("batched_sweeps")
