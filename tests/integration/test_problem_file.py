"""Issue 7 (part): JSON problem files, the `solve` command, curved stress-free references,
and a curved cantilever against Castigliano."""

import copy
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import cosserat_jax as cj
from cosserat_jax import paper as calibration
from cosserat_jax.cli import main
from cosserat_jax.io import ProblemFileError, parse_problem, solve_problem
from helpers import REPO

EXAMPLE = REPO / "docs" / "examples" / "quarter_arc.json"
SPEC = json.loads(EXAMPLE.read_text())


def test_solve_command_runs_the_issue_example(capsys, tmp_path):
    code = main(["solve", str(EXAMPLE), "--json", "--npz", str(tmp_path / "s.npz"),
                 "--vtp", str(tmp_path / "s.vtp")])
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out["converged"] is True
    # the exported shape is the reported one
    np.testing.assert_allclose(np.load(tmp_path / "s.npz")["centroids"], out["centerline"], rtol=1e-15)
    assert (tmp_path / "s.vtp").read_text().startswith("<?xml")
    assert set(out) >= {"tip", "tip_directors", "converged", "iterations", "energy", "centerline"}
    assert len(out["centerline"]) == 17 and out["centerline"][-1] == out["tip"]
    assert np.asarray(out["tip_directors"]).shape == (2, 3)
    # the clamped start is held: node 1 at the origin, its directors those of the arc
    np.testing.assert_array_equal(out["centerline"][0], [0.0, 0.0, 0.0])
    # the out-of-plane force (1e5 N, ~8 times E*I*/R^2) lifts the tip far out of the plane
    assert out["tip"][2] > 1.0 and out["energy"] > 0
    # issue 27: the clamp's reaction balances the end force and its moment about the clamp
    # (statics of the free body; 1e-10 relative: Newton's residual and round-off)
    F = np.asarray(SPEC["loads"]["end_force"])
    (clamp,) = out["reactions"]
    assert clamp["node"] == 0
    np.testing.assert_allclose(clamp["force"], -F, rtol=0, atol=1e-10 * np.linalg.norm(F))
    arm = np.asarray(out["tip"]) - np.asarray(out["centerline"][0])
    np.testing.assert_allclose(clamp["moment"], -np.cross(arm, F), rtol=0,
                               atol=1e-10 * np.linalg.norm(F) * np.linalg.norm(arm))
    np.testing.assert_allclose(out["section_forces"]["force"][-1], F, rtol=0, atol=1e-10 * np.linalg.norm(F))
    assert out["negative_eigenvalues"] == 0 and out["stable"] is True


def test_problem_file_builds_the_same_problem_as_the_api():
    p = parse_problem(SPEC)
    ref = cj.arc_rod(16, 2.0, np.pi / 2, 0.1, 0.1, plane="xy")
    np.testing.assert_allclose(p.rod.reference.nodes, ref.nodes, atol=1e-15)
    # centre at (R, 0, 0): every node at distance R from it, tangent +y at the start
    np.testing.assert_allclose(np.linalg.norm(np.asarray(ref.nodes[:, 0]) - [2.0, 0, 0], axis=1), 2.0,
                               rtol=1e-14)
    assert p.boundary.fixed[0].all() and not p.boundary.fixed[1:].any()
    np.testing.assert_array_equal(p.boundary.loads[-1, 0], [0.0, 0.0, 1.0e5])


def test_quarter_arc_small_load_matches_castigliano():
    """Out-of-plane tip force F on a quarter circle clamped at one end (R/H = 20):
    delta = F R^3 [pi/(4 E I) + (3 pi/4 - 2)/(mu J)] + F R pi/(2 mu A) (bending, Saint-Venant
    torsion, shear with coefficient 1), linear regime (delta/R ~ 2.5e-4)."""
    F, R, H, mu, nu = 10.0, 2.0, 0.1, 1e10, 0.25
    E, I, A = 2 * mu * (1 + nu), H**4 / 12, H * H
    J = calibration.saint_venant_torsion_constant(H, H)
    exact = F * R**3 * np.pi / (4 * E * I) + F * R**3 * (3 * np.pi / 4 - 2) / (mu * J) + F * R * np.pi / (2 * mu * A)
    errs = []
    for n in (8, 16):
        spec = copy.deepcopy(SPEC)
        spec.update(elements=n, load_steps=1, loads={"end_force": [0.0, 0.0, F]})
        _, rep = solve_problem(parse_problem(spec))
        assert rep["converged"]
        errs.append(rep["tip"][2] / exact - 1)
    # discretisation error of the chorded arc, second order: measured -1.25 %, -0.32 %
    # (and -0.089 % at N = 32)
    assert abs(errs[1]) < 4e-3 and abs(errs[0] / errs[1]) > 3.0


@pytest.mark.parametrize("change, path", [
    ({"geometry": {"kind": "arc", "radius": 2.0, "angle_deg": 90.0, "radiu": 1.0}}, "geometry"),
    ({"geometry": {"kind": "arc", "radius": -2.0, "angle_deg": 90.0}}, "geometry.radius"),
    ({"geometry": {"kind": "spiral"}}, "geometry.kind"),
    ({"elements": 0}, "elements"),
    ({"ends": {"start": "welded", "end": "free"}}, "ends.start"),
    ({"loads": {"end_force": [0.0, 1.0]}}, "loads.end_force"),
    ({"material": {"mu": 1e10, "nu": 0.5}}, "material.nu"),
    ({"colour": "red"}, "(top level)"),
])
def test_malformed_problem_files_name_the_key(change, path, tmp_path, capsys):
    spec = copy.deepcopy(SPEC)
    spec.update(change)
    with pytest.raises(ProblemFileError, match=rf"problem file: {path.replace('(', '[(]').replace(')', '[)]')}:"):
        parse_problem(spec)
    f = tmp_path / "bad.json"
    f.write_text(json.dumps(spec))
    code = main(["solve", str(f), "--json"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and path in err[0]


@pytest.mark.parametrize("reference", [
    cj.arc_rod(6, 2.0, np.pi / 2, 0.1, 0.1),
    cj.helix_rod(8, radius=0.1, pitch=0.05, turns=1.5, height=0.01, width=0.01),
])
def test_curved_references_are_stress_free_and_stay_so_under_rigid_motion(reference):
    rod = cj.make_rod(reference)
    X = reference.nodes
    R = np.asarray(cj.rotation_matrix(jnp.array([0.4, -1.1, 0.7])))
    moved = jnp.asarray(np.einsum("ab,njb->nja", R, np.asarray(X))).at[:, 0].add(jnp.array([1.0, -2.0, 0.5]))
    scale = float(rod.material.young) * float(jnp.sum(reference.elements.volume))
    for Y in (X, moved):
        E = float(jnp.sum(cj.element_energies(rod, Y)))
        g = jax.grad(lambda Z: jnp.sum(cj.element_energies(rod, Z)))(Y)
        # round-off of the energy and of its gradient relative to E* V (float64)
        assert abs(E) < 1e-13 * scale
        assert float(jnp.max(jnp.abs(g))) < 1e-11 * scale


def test_rotating_the_whole_problem_rotates_the_solution():
    """The quarter arc in the x-y plane with a z force, and the same problem turned by the
    proper rotation x -> y -> z -> x (the arc in the y-z plane with an x force): the
    solutions are the same rotation of each other, in the nonlinear regime, to the solver
    tolerance."""
    base = copy.deepcopy(SPEC)
    base.update(elements=8, load_steps=4, loads={"end_force": [0.0, 0.0, 2.0e4]})
    turned = copy.deepcopy(base)
    turned["geometry"]["plane"] = "yz"
    turned["loads"] = {"end_force": [2.0e4, 0.0, 0.0]}
    _, a = solve_problem(parse_problem(base))
    _, b = solve_problem(parse_problem(turned))
    assert a["converged"] and b["converged"]
    perm = np.array([2, 0, 1])  # (x, y, z) of the turned problem = (z, x, y) of the base
    assert abs(a["tip"][2]) > 0.1  # a large deflection
    np.testing.assert_allclose(np.asarray(b["tip"]), np.asarray(a["tip"])[perm], atol=1e-9)
    np.testing.assert_allclose(np.asarray(b["tip_directors"]), np.asarray(a["tip_directors"])[:, perm],
                               atol=1e-9)


def test_sampled_points_rebuild_the_arc_and_are_stress_free(tmp_path):
    ref = cj.arc_rod(8, 2.0, np.pi / 2, 0.1, 0.1)
    X = np.asarray(ref.nodes)
    # d1 given with a tangential part and a wrong length: only its normal direction counts
    t = np.gradient(X[:, 0], axis=0)
    samples = np.concatenate([X[:, 0], 3.0 * X[:, 1] + 0.2 * t], axis=1)
    np.savetxt(tmp_path / "arc.csv", samples, delimiter=",", header="x,y,z,d1x,d1y,d1z")
    spec = copy.deepcopy(SPEC)
    spec.update(geometry={"kind": "points", "file": "arc.csv"}, elements=8)
    (tmp_path / "p.json").write_text(json.dumps(spec))
    from cosserat_jax.io import load_problem

    p = load_problem(tmp_path / "p.json")
    # central differences of a uniformly sampled circle are along the exact tangent
    # (interior nodes); at the two ends one-sided differences tilt d1 by O(h^2)
    np.testing.assert_allclose(p.rod.reference.nodes[1:-1], X[1:-1], atol=1e-12)
    E = float(jnp.sum(cj.element_energies(p.rod, p.rod.reference.nodes)))
    assert abs(E) < 1e-13 * float(p.rod.material.young) * float(jnp.sum(p.rod.reference.elements.volume))
    spec["elements"] = 5
    with pytest.raises(ProblemFileError, match="elements"):
        parse_problem(spec, str(tmp_path))
