"""Issue 10: cosserat-jax as a cosseratbench solver (the adapter and the suite's own checks)."""

import dataclasses
import json

import numpy as np
import pytest

cb = pytest.importorskip("cosseratbench")  # the dev extra installs it; the package does not need it
from cosseratbench import registry
from cosseratbench.experiment import UNSUPPORTED, run, score
from cosseratbench.solver import Diverged, Solver
from cosseratbench.trajectory import Trajectory

from cosserat_jax.contrib.cosseratbench import _adapter as adapter


@pytest.fixture(scope="module")
def solver():
    return registry.load_solver("cosserat-jax")


def test_adapter_is_a_solver_found_through_the_entry_point(solver):
    assert isinstance(solver, adapter.CosseratJaxSolver) and isinstance(solver, Solver)
    assert solver.name == "cosserat-jax"
    assert {c.value for c in solver.capabilities} == {"stretch", "shear", "rod_contact", "plane_contact",
                                                      "cylinder_contact", "rod_friction"}
    assert "cosserat-jax" in solver.backend_version and "jax" in solver.backend_version
    scenario = registry.load_experiment("cantilever").scenario
    json.dumps(solver.settings(scenario, n_elements=20, n_frames=11))
    with pytest.raises(ValueError, match="time_step_scale"):
        adapter.CosseratJaxSolver(time_step_scale=0.0)


def test_initial_directors_are_the_suites():
    # at t = 0 the output directors are the scenario's (Rod.directors), for a bent rod too
    spec = registry.load_experiment("catenary").scenario.rods[0]
    X0 = adapter.nodal_frames(spec.nodes(12), spec.directors(12))
    np.testing.assert_allclose(adapter.element_d1(X0), spec.directors(12), atol=1e-12)
    # nodal frames are orthonormal and right-handed about the nodal tangent
    np.testing.assert_allclose(np.einsum("nai,nbi->nab", X0[:, 1:], X0[:, 1:]),
                               np.broadcast_to(np.eye(2), (13, 2, 2)), atol=1e-14)


@pytest.fixture(scope="module")
def cantilever(solver):
    # the adapter run directly (the suite's `run` would solve it twice: a warm-up first),
    # scored by the suite's own metric functions
    exp = registry.load_experiment("cantilever")
    tr = solver.run(exp.scenario, n_elements=exp.n_elements, n_frames=exp.n_frames)
    return exp, score(exp, exp.scenario, tr), tr


def test_cantilever_at_the_suites_resolution(cantilever):
    # The suite's reference is Euler-Bernoulli F L^3/(3 E I).  Our full clamp holds the
    # section, not a rigid element: the discretisation error is -1/(4 N^2) of the bending
    # (-6.3e-4 at N = 20), shear adds 3 E I/(G A L^2) = +9e-4 and the penalty bulk modulus
    # of G = E/3 +3.3e-4: measured 2.0e-4, far inside the 0.5 %.
    _, (metrics, observations), _ = cantilever
    assert metrics["tip_deflection_error"] < 5e-3
    assert metrics["settling_residual"] < 1e-12  # the last frames are the equilibrium
    assert observations["max_rod_overlap"] == 0


def test_trajectories_pass_the_suites_shape_checks(cantilever):
    exp, _, tr = cantilever
    Trajectory(tr.times, tr.positions, tr.directors)  # __post_init__ validates the shapes
    assert tr.positions[0].shape == (exp.n_frames, exp.n_elements + 1, 3)
    d, x = tr.directors[0], tr.positions[0]
    np.testing.assert_allclose(np.linalg.norm(d, axis=-1), 1.0, atol=1e-12)
    t = np.diff(x, axis=1)
    assert np.max(np.abs(np.einsum("fni,fni->fn", d, t))) < 1e-12  # perpendicular to the elements
    assert tr.times[0] == 0.0 and tr.times[-1] == pytest.approx(exp.scenario.duration)


@pytest.mark.parametrize("overhang, holds", [(0.98, True), (1.02, False)])
def test_capstan_holds_below_and_slides_above_the_heavy_rope_capstan_law(solver, overhang, holds):
    # A rope over the top half-turn of a cylinder with friction 0.3, its heavy side
    # `overhang` times the longest that holds, h2* = e^(mu pi) h1 + R (2 mu/(1 + mu^2))
    # (e^(mu pi) + 1) (the rope's weight on the cylinder counted), from the suite's
    # pre-stretched drape.  Within 2 % of h2*, our static friction holds below and finds no
    # equilibrium above.  Discretisation: at 60 elements per metre (N ~ 45) the rope already
    # slid at 0.98; at 120 per metre (N = 90, 19 elements on the wrap) it holds at 0.98 and
    # slides at 1.0 (measured).  Bending (r = 1 mm, sqrt(EI/T)/R = 0.14) moves the limit by
    # less than the 2 %.
    from cosseratbench.experiments import capstan
    scenario = capstan.build(overhang, 0.3)
    if holds:
        tr = solver.run(scenario, n_elements=90, n_frames=3)
        # held: the light end rises by the settling of the lifted drape and then creeps
        # by less than eps_d = r/10 = 1e-4 m per increment
        rise = np.asarray(tr.positions[0][:, 0, 2]) - tr.positions[0][0, 0, 2]
        assert capstan.slide(scenario, tr) < 1e-3
        assert abs(rise[2] - rise[1]) < 1e-4
    else:
        with pytest.raises(Diverged, match="friction cannot hold the rod"):
            solver.run(scenario, n_elements=90, n_frames=3)


def test_friction_in_self_contact_is_reported_unsupported_not_run(solver):
    exp = registry.load_experiment("pile")  # a rope fed onto a floor: self-contact with friction
    r = run(exp, solver, n_elements=10, n_frames=3)
    assert r.outcome == UNSUPPORTED and r.trajectory is None


def test_a_rope_lowered_onto_a_frictionless_floor_in_dynamics(solver):
    # the pile's rope and feed without friction, its first 0.3 s: dynamics in contact
    # (the floor and self-contact) by generalized-alpha with the pairs' coupling.  The
    # rope's end reaches the floor about 0.05 s in and is held off it: no node's centroid
    # comes within the radius of the floor (a gap <= 0), and the fed rope lies on it
    from cosseratbench.experiments import pile

    scenario = dataclasses.replace(pile.build(speed=0.4, friction=0.0, youngs_modulus=1e6), duration=0.3)
    tr = solver.run(scenario, n_elements=10, n_frames=4)
    z = np.asarray(tr.positions[0])[..., 2]  # (frames, nodes)
    assert np.all(z > pile.RADIUS)
    # by 0.3 s the clamp has fed 0.12 m onto the floor: the lowest node lies on it,
    # within the barrier's reach d_hat = 0.1 r plus the element's sag between nodes
    assert z[-1].min() < 2.0 * pile.RADIUS


def test_catenary_and_a_short_swing(solver):
    # Catenary (pins, gravity, a bent start that is not stress-free): the elastic-catenary
    # reference ignores bending stiffness; at N = 20 the shape is within 2e-3 rod lengths
    # (measured 4.6e-4 at the suite's N = 50; the chord of an element sits up to
    # L^2/(8 R N^2) ~ 1e-3 inside the curve the metric measures to).
    exp = registry.load_experiment("catenary")
    r = run(exp, solver, n_elements=20, n_frames=5)
    assert r.outcome == "completed", r.failure
    assert r.metrics["shape_error"] < 2e-3 and r.metrics["sag_error"] < 5e-3
    # dynamics: the pendulum for 5 ms at N = 4 runs, keeps the pin and starts at rest
    pend = registry.load_experiment("pendulum").scenario
    short = dataclasses.replace(pend, duration=5e-3)
    tr = solver.run(short, n_elements=4, n_frames=3)
    np.testing.assert_allclose(tr.positions[0][:, 0], 0.0, atol=1e-12)
    np.testing.assert_allclose(tr.positions[0][0], pend.rods[0].nodes(4), atol=1e-12)
    assert np.max(np.abs(tr.positions[0][-1] - tr.positions[0][0])) < 1e-3


def test_relaxed_sections_contract_as_uniaxial_stress():
    # The pendulum hangs stretched by eps(s) = rho g (L - s) / E (the suite's equilibrium
    # centre line).  Relaxed at those centroids, each section contracts laterally by the
    # Poisson ratio of uniaxial stress, stretch 1 - nu eps, with nu = (3 K - 2 G)/(2 (3 K + G))
    # of the penalty bulk modulus K = 1000 G (0.49950).  The centroids stay the suite's.
    from cosseratbench.experiments.pendulum import static_strain

    scenario = registry.load_experiment("pendulum").scenario
    spec = scenario.rods[0]
    p = adapter._RodProblem(spec, 4, scenario.gravity, 0.1)
    X = p.relaxed_sections()
    np.testing.assert_array_equal(X[:, 0], p.X0[:, 0])
    s = np.linspace(0.0, spec.length, 5)
    eps = static_strain(s, spec.length, spec.material, 9.81)
    nu = (3 * 1000 - 2) / (2 * (3 * 1000 + 1))
    # d1 is normal to the plane of the swing, where the state is uniaxial stress: the
    # linearisation 1 - nu eps leaves a relative O(eps) <= 1e-3 (measured 3e-3 with the
    # element's average of the linearly varying strain); 1e-2 bounds it.  d2 lies in the
    # plane the first-mode shape bends in, whose curvature and shear add in-plane section
    # strain of a few per cent of the largest contraction at N = 4 (measured 1.8e-2).
    contraction = nu * eps
    for j, rtol, atol in ((1, 1e-2, 2e-3 * contraction.max()), (2, 0.0, 4e-2 * contraction.max())):
        stretch = np.linalg.norm(X[:, j], axis=1)
        np.testing.assert_allclose(1 - stretch, contraction, rtol=rtol, atol=atol)
    # a driven end is relaxed where its motion starts: the twist rod's turning clamp keeps
    # its initial section (solved at the static load factor 1, which would otherwise be the
    # full turn)
    from cosseratbench.experiments import twist

    exp = registry.load_experiment("twist")
    turned = adapter._RodProblem(twist.build(exp.values()["tension"]).rods[0], 4, np.zeros(3), 0.1)
    Xt = turned.relaxed_sections()
    np.testing.assert_allclose(Xt[-1, 1:], turned.X0[-1, 1:], atol=1e-12)
    np.testing.assert_allclose(Xt[:, 0], turned.X0[:, 0], atol=1e-12)  # the sliding end's too
    # unrelaxed, the sections keep their rest size: the option is what changes them
    assert np.abs(np.linalg.norm(p.X0[:, 1], axis=1) - 1).max() < 1e-12
    assert adapter.CosseratJaxSolver().relax_sections
    with pytest.raises(ValueError, match="relax_sections"):
        adapter.CosseratJaxSolver(relax_sections=1.0)
    with pytest.raises(ValueError, match="integrator"):
        adapter.CosseratJaxSolver(integrator="rk4")


def test_quasi_static_driven_end_turns_the_section():
    # A straight rod, clamped, its far clamp turned about the axis by 0.5 rad (below the
    # critical twist) while free to slide: with the per-frame statics every frame is the
    # equilibrium at that turn, so the rod stays straight and the end section's d1 has
    # turned by the prescribed angle.
    from cosseratbench.scenario import EndCondition, Material, Motion, Rod, Scenario

    solver = adapter.CosseratJaxSolver(driven_quasi_static="static")
    turn = Motion(times=(0.0, 1.0), displacement=((0.0, 0.0, 0.0),) * 2, rotation=((0.0, 0.0, 0.0), (0.5, 0.0, 0.0)),
                  slides_along=(1.0, 0.0, 0.0))
    rod = Rod(((0.0, 0.0, 0.0), (1.0, 0.0, 0.0)), 0.01, Material(1e6, 1e6 / 3, 1000.0), normal=(0.0, 0.0, 1.0),
              start=EndCondition.CLAMPED, end=EndCondition.CLAMPED, end_motion=turn)
    tr = solver.run(Scenario(rods=(rod,), duration=1.0, quasi_static=True, self_contact=False),
                    n_elements=4, n_frames=3)
    x, d = tr.positions[0], tr.directors[0]
    np.testing.assert_allclose(x[:, :, 1:], 0.0, atol=1e-10)  # straight
    # element directors: the mean of the nodal d1*, so the last element has turned by
    # (0.5 + 0.375) / 2 at the end of a uniform twist (0.125 rad per element).  The twist
    # is uniform to second order: near the clamps, which hold the sections' size, the
    # twisted sections' own deformation (O(twist^2), measured 3.7e-4) shifts it slightly.
    angle = np.arctan2(d[:, -1, 1], d[:, -1, 2])
    assert angle[0] == 0.0
    np.testing.assert_allclose(angle[1:], [-0.4375 / 2, -0.4375], rtol=1e-3)


def test_quasi_static_driven_end_by_damped_dynamics_settles_on_the_equilibrium(solver):
    # The default for a driven quasi-static scenario (the twist experiment's route): damped
    # dynamics by generalized-alpha.  The clamp turned by 0.5 rad over 1 s, then held 2 s:
    # mass-proportional damping 2 w_slow (the suite's slowest_frequency, 7.0 1/s here)
    # decays every mode at least like exp(-3.5 t), so 2 s after the turn the state is the
    # static one to ~1e-3 of the turn: the element directors' angles within 1e-3 rad of the
    # per-frame statics', the rod straight.
    from cosseratbench.scenario import EndCondition, Material, Motion, Rod, Scenario

    t = np.linspace(0.0, 1.0, 11)
    turn = Motion(times=tuple(t), displacement=((0.0, 0.0, 0.0),) * len(t),
                  rotation=tuple((0.5 * (0.5 - 0.5 * np.cos(np.pi * s)), 0.0, 0.0) for s in t),
                  slides_along=(1.0, 0.0, 0.0))
    rod = Rod(((0.0, 0.0, 0.0), (1.0, 0.0, 0.0)), 0.01, Material(1e6, 1e6 / 3, 1000.0), normal=(0.0, 0.0, 1.0),
              start=EndCondition.CLAMPED, end=EndCondition.CLAMPED, end_motion=turn)
    scenario = Scenario(rods=(rod,), duration=3.0, quasi_static=True, self_contact=False)
    assert solver.settings(scenario, n_elements=4, n_frames=4)["method"].startswith("generalized-alpha")
    dyn = solver.run(scenario, n_elements=4, n_frames=4)
    static = adapter.CosseratJaxSolver(driven_quasi_static="static").run(scenario, n_elements=4, n_frames=4)
    angle = lambda tr: np.arctan2(tr.directors[0][-1, :, 1], tr.directors[0][-1, :, 2])
    assert abs(angle(static)[-1]) > 0.4
    np.testing.assert_allclose(angle(dyn), angle(static), rtol=0, atol=1e-3)
    np.testing.assert_allclose(dyn.positions[0][-1, :, 1:], 0.0, atol=1e-6)
    with pytest.raises(ValueError, match="driven_quasi_static"):
        adapter.CosseratJaxSolver(driven_quasi_static="yes")


# slow: outside the default run (15-minute CI budget); `pytest -m slow` runs it
@pytest.mark.slow
def test_twist_critical_drive_against_greenhill_with_tension(solver):
    # The twist experiment's rod held at 1.00 of the reference's critical twist (Greenhill's
    # clamped rod under the tension T L^2/B = 10, a sliding end): the straight rod must
    # lose stability at a drive fraction of 1.  Measured 0.99876 (N = 16) and 0.99788
    # (N = 100, converged to 7e-5 from N = 50): the converged model sits 2.1e-3 below the
    # linear reference (a finite twist, surface shear strain 0.16; and E 3.3e-4 low from
    # the penalty bulk modulus), inside the 0.5 % the suite gives as its own uncertainty.
    # Without the tension the critical moment is 14 % lower (8.99 vs 10.43 B/L), so a
    # lost load fails this.
    from cosseratbench.experiments import twist

    rod = twist.build(10.0).rods[2]
    assert twist.LEVELS[2] == 1.0
    r = adapter.critical_drive(rod, 16, tol=1e-3)  # a 1e-3 bracket: within the 5e-3 checked
    assert r["converged"]
    assert abs(r["fraction"] - 1.0) < 5e-3
    # the dynamics path takes the trapezoidal rule for fixed ends by default (the triple
    # jump or symplectic Euler on request), generalized-alpha for driven ones
    pend = registry.load_experiment("pendulum").scenario
    assert solver.settings(pend, n_elements=4, n_frames=3)["method"].startswith("trapezoidal rule")
    for integrator, method in (("triple-jump", "triple-jump"), ("symplectic", "symplectic Euler")):
        other = adapter.CosseratJaxSolver(integrator=integrator)
        assert other.settings(pend, n_elements=4, n_frames=3)["method"].startswith(method)
    with pytest.raises(ValueError, match="integrator"):
        adapter.CosseratJaxSolver(integrator="rk4")


def test_crossing_ropes_rest_on_each_other_against_the_elastica(solver):
    # Two ropes through the adapter's contact path (joined rods, the barrier, statics from
    # stacked straight references).  At N = 21 the shape error is discretisation: 6.0e-3 rod
    # lengths measured here, 1.1e-3 at the suite's N = 51 (the ratio 5.3 ~ (51/21)^2); the
    # barrier's d_hat (5e-4 m) moves it by 2e-5.  The lift (the contact force in disguise) is
    # within 2.7 % here and 0.48 % at N = 51.
    exp = registry.load_experiment("crossing")
    tr = solver.run(exp.scenario, n_elements=21, n_frames=5)
    m = {name: f(exp.scenario, tr) for name, f in exp.metrics.items()}
    assert m["shape_error"] < 1e-2 and m["lift_error"] < 5e-2 and m["settling_residual"] == 0.0
    lower, upper = (p[-1] for p in tr.positions)
    gaps = [np.min(np.linalg.norm(lower[:, None] - upper[None], axis=-1))]
    assert gaps[0] > 2 * 0.005  # the nodes stay a diameter apart (the segments' gap is > 0)
