"""Contact in problem files and on the CLI (issue 28): ``obstacles``, ``contact`` and
``rods`` keys, the contact keys of ``solve --json``, several rods as one system, and the
bad inputs that must exit 2 with one line naming the key."""

import json

import numpy as np
import pytest

import cosserat_jax as cj
from cosserat_jax.cli import main
from cosserat_jax.io import ProblemFileError, parse_problem

ROD = {"geometry": {"kind": "straight", "length": 1.0}, "section": {"height": 0.01, "width": 0.01},
       "material": {"mu": 1e10, "nu": 0.25}, "constants": {"k": 0.1}, "elements": 8,
       "ends": {"start": "clamped", "end": "free"}}
# heavy enough to sag 0.05 m onto the plane below (74.2 m/s^2 x 7800 kg/m^3 x 1e-4 m^2 = 58 N/m)
PLANE = dict(ROD, loads={"gravity": [-74.2, 0, 0]}, contact={"d_hat": 1e-4},
             obstacles=[{"kind": "plane", "point": [-0.055, 0, 0], "normal": [1, 0, 0]}])


def _solve(spec, tmp_path, capsys):
    path = tmp_path / "problem.json"
    path.write_text(json.dumps(spec))
    code = main(["solve", str(path), "--json"])
    out = capsys.readouterr().out
    return code, json.loads(out)


def test_solve_reports_the_contact_state_and_balances_the_weight(tmp_path, capsys):
    code, out = _solve(PLANE, tmp_path, capsys)
    assert code == 0 and out["converged"]
    assert 0 < out["min_gap"] < 1e-4 and out["active_contacts"] >= 1 and out["rod_contact_force"] == 0.0
    weight = 74.2 * 7800.0 * 1e-4 * 1.0
    clamp = out["reactions"][0]["force"][0]
    # clamp + floor carry the weight: exact up to the 1e-10 residual of the solve
    assert clamp + out["contact_force"][0] == pytest.approx(weight, rel=1e-9)
    assert out["contact_force"][0] > 0.1 * weight
    # no contact keys without contact
    code, plain = _solve(dict(ROD, loads={"end_force": [-1.0, 0, 0]}), tmp_path, capsys)
    assert code == 0 and "min_gap" not in plain


# the plane's file with a finite cylinder in its place: axis along x, its end face where
# the plane was, wide enough (radius 0.6 about z = 0.5) for the whole rod to lie over it
FACE = dict(PLANE, obstacles=[{"kind": "cylinder", "point": [-0.105, 0, 0.5], "axis": [1, 0, 0],
                               "radius": 0.6, "length": 0.1}])


def test_a_rod_sagging_onto_a_finite_cylinder_s_end_face_rests_as_on_the_plane(tmp_path, capsys):
    code, out = _solve(FACE, tmp_path, capsys)
    assert code == 0 and out["converged"]
    assert 0 < out["min_gap"] < 1e-4 and out["active_contacts"] >= 1
    weight = 74.2 * 7800.0 * 1e-4 * 1.0
    # clamp + end face carry the weight: exact up to the 1e-10 residual of the solve
    assert out["reactions"][0]["force"][0] + out["contact_force"][0] == pytest.approx(weight, rel=1e-9)
    code, flat = _solve(PLANE, tmp_path, capsys)
    # the face is the plane wherever the rod is: the two barrier states differ from hard
    # contact by less than d_hat = 1e-4 m in every gap (the plane's per node, the face's
    # per element), so the centre lines and the support's force agree to about that
    x, x_flat = np.array(out["centerline"]), np.array(flat["centerline"])
    assert np.max(np.abs(x - x_flat)) < 1e-4
    assert out["contact_force"][0] == pytest.approx(flat["contact_force"][0], rel=1e-3)
    assert np.min(x[:, 0]) < -0.045  # it did come down onto the face (0.05 below the clamp, less r)


def test_friction_on_the_floor_enters_the_reported_contact_force(tmp_path, capsys):
    # the sagging cantilever slides along the floor as it touches down: friction resists
    floor = [dict(PLANE["obstacles"][0], friction=0.3)]
    code, out = _solve(dict(PLANE, obstacles=floor), tmp_path, capsys)
    assert code == 0 and out["converged"] and out["min_gap"] > 0
    weight = 74.2 * 7800.0 * 1e-4 * 1.0
    clamp = out["reactions"][0]["force"]
    # the floor's force now has a tangential (friction) part, which the clamp balances:
    # exact up to the 1e-10 residual of the last increment's solve
    assert abs(out["contact_force"][2]) > 1e-3 * weight
    assert clamp[2] + out["contact_force"][2] == pytest.approx(0.0, abs=1e-9 * weight)
    assert clamp[0] + out["contact_force"][0] == pytest.approx(weight, rel=1e-9)
    # and |friction| <= mu x the normal force (Coulomb's bound, smoothed from below)
    assert abs(out["contact_force"][2]) <= 0.3 * out["contact_force"][0] * (1 + 1e-9)


def test_several_rods_in_a_file_are_one_system(tmp_path, capsys):
    # two legs 2 cm apart, clamped at the top, tips pushed towards each other (in plane)
    def leg(x, f):
        return {"geometry": {"kind": "points", "points": [[x, 0.0, 0.3 - 0.3 * i / 6] for i in range(7)],
                             "d1": [[0.0, 1.0, 0.0]] * 7},
                "section": {"height": 0.01, "width": 0.01}, "material": {"mu": 1e10, "nu": 0.25},
                "constants": {"k": 0.1}, "elements": 6, "ends": {"start": "clamped", "end": "free"},
                "loads": {"end_force": [f, 0.0, 0.0]}}
    F = 40.0  # each leg alone would swing 3.8 cm (F L^3 / 3 EI): they press on each other
    spec = {"rods": [leg(0.0, F), leg(0.02, -F)], "contact": {"d_hat": 1e-4}}
    code, out = _solve(spec, tmp_path, capsys)
    assert code == 0 and out["converged"] and len(out["rods"]) == 2
    a, b = (np.array(r["tip"]) for r in out["rods"])
    assert a[0] == pytest.approx(0.02 - b[0], abs=1e-9)  # mirror images (d0* y is free: stays 0 by symmetry)
    assert 0 < out["min_gap"] < 1e-4 and out["rod_contact_force"] > 0
    assert b[0] - a[0] == pytest.approx(0.01 + out["min_gap"], abs=1e-12)
    # the same system built in Python
    problem = parse_problem(spec)
    sol = cj.solve_equilibrium(problem.rod, problem.boundary, stepping=cj.LoadStepping(steps=10))
    np.testing.assert_allclose(np.asarray(sol.X[:7, 0]), np.array(out["rods"][0]["centerline"]), atol=1e-12)


def test_welded_rods_in_a_file_are_one_rod(tmp_path, capsys):
    # a cantilever of 8 elements, and the same as two rods of 4 welded end to start
    load = {"end_force": [-2.0, 0.0, 0.0]}
    one = dict(ROD, loads=load)
    top = {"kind": "points", "points": [[0.0, 0.0, 0.5 + 0.125 * i] for i in range(5)],
           "d1": [[1.0, 0.0, 0.0]] * 5}
    halves = {"rods": [dict(ROD, geometry={"kind": "straight", "length": 0.5}, elements=4,
                            ends={"start": "clamped", "end": "free"}),
                       dict(ROD, geometry=top, elements=4, ends={"start": "free", "end": "free"}, loads=load)],
              "joints": [{"kind": "welded", "a": [0, "end"], "b": [1, "start"]}]}
    code, ref = _solve(one, tmp_path, capsys)
    code2, out = _solve(halves, tmp_path, capsys)
    assert code == 0 and code2 == 0 and ref["converged"] and out["converged"]
    # one set of unknowns and energy, summed in another order: round-off
    np.testing.assert_allclose(out["rods"][1]["tip"], ref["tip"], atol=1e-12)
    line = out["rods"][0]["centerline"] + out["rods"][1]["centerline"][1:]
    np.testing.assert_allclose(np.array(line), np.array(ref["centerline"]), atol=1e-12)


def test_the_rods_of_a_file_keep_their_own_section_and_material(tmp_path, capsys):
    # the welded halves again, the outer one thinner, stiffer and lighter: the file's
    # system is the one `join_rods` builds from the two rods
    load = {"end_force": [-2.0, 0.0, 0.0]}
    top = {"kind": "points", "points": [[0.0, 0.0, 0.5 + 0.125 * i] for i in range(5)],
           "d1": [[1.0, 0.0, 0.0]] * 5}
    outer = dict(ROD, geometry=top, elements=4, ends={"start": "free", "end": "free"}, loads=load,
                 section={"height": 0.008, "width": 0.008}, material={"mu": 3e10, "nu": 0.3, "density": 1200.0})
    spec = {"rods": [dict(ROD, geometry={"kind": "straight", "length": 0.5}, elements=4), outer],
            "joints": [{"kind": "welded", "a": [0, "end"], "b": [1, "start"]}]}
    code, out = _solve(spec, tmp_path, capsys)
    assert code == 0 and out["converged"]
    inner = cj.make_rod(cj.straight_rod(4, 0.5, 0.01, 0.01), cj.MooneyRivlin(mu=1e10, nu=0.25), k=0.1)
    pts = np.array(top["points"])
    rod = cj.make_rod(cj.sampled_rod(pts, np.tile([1.0, 0.0, 0.0], (5, 1)), 0.008, 0.008),
                      cj.MooneyRivlin(mu=3e10, nu=0.3), k=0.1, density=1200.0)
    system = cj.join_rods([inner, rod], [cj.Boundary.free(inner.reference).clamp(0),
                                         cj.Boundary.free(rod.reference).load(-1, "d0", load["end_force"])],
                          joints=[cj.Joint("welded", (0, "end"), (1, "start"))])
    sol = cj.solve_equilibrium(system.rod, system.boundary, stepping=cj.LoadStepping(steps=10))
    # the same system and solver: round-off
    np.testing.assert_allclose(out["rods"][1]["tip"], np.asarray(sol.X[-1, 0]), atol=1e-12)
    np.testing.assert_allclose(np.asarray(system.rod.density)[[0, -1]], [7800.0, 1200.0])


def test_simulate_runs_several_rods_each_with_its_own_velocity(tmp_path, capsys):
    # two free rods 5 cm apart fall under gravity, the second thrown sideways with its own
    # initial velocity: a rigid motion under a uniform field strains nothing, so each
    # rod's tip follows x0 + v t + g t^2 / 2, which Tsit5 (fourth order) integrates exactly.
    # Rubber (mu = 0.1 MPa): the explicit step is not bound by stiff section modes
    g, v = np.array([0.0, 0.0, -9.81]), np.array([0.0, 0.3, 0.0])

    def rod(x):
        return {"geometry": {"kind": "points", "points": [[x, 0.0, 0.1 * i] for i in range(4)],
                             "d1": [[0.0, 1.0, 0.0]] * 4},
                "section": {"height": 0.01, "width": 0.01}, "material": {"mu": 1e5, "nu": 0.25},
                "constants": {"k": 0.1}, "elements": 3, "ends": {"start": "free", "end": "free"},
                "loads": {"gravity": g.tolist()}}

    spec = {"rods": [rod(0.0), dict(rod(0.05), initial_velocity={"translation": v.tolist()})],
            "dynamics": {"t1": 0.05, "dt": 1e-3, "method": "tsit5", "save_dt": 0.01}}
    path = tmp_path / "fall.json"
    path.write_text(json.dumps(spec))
    assert main(["simulate", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["completed"] and len(out["rods"]) == 2
    for r, (x0, v0) in enumerate(((np.array([0.0, 0.0, 0.3]), np.zeros(3)), (np.array([0.05, 0.0, 0.3]), v))):
        hist = np.asarray(out["rods"][r]["tip_history"])
        t = hist[:, 0]
        # round-off of a few thousand steps' sums on the 0.3 m scale
        np.testing.assert_allclose(hist[:, 1:], x0 + np.outer(t, v0) + 0.5 * np.outer(t**2, g), atol=1e-12)
        assert out["rods"][r]["tip"] == hist[-1, 1:].tolist()
    assert out["tip_history"] == out["rods"][1]["tip_history"]  # the system's tip is the last rod's
    assert out["min_gap"] > 0
    # streamed to a record in chunks: the same rods' histories (a piece restarts Tsit5 from
    # the chunk's last state: its steps differ, the exact quadratic does not)
    assert main(["simulate", str(path), "--json", "--npz", str(tmp_path / "fall.npz")]) == 0
    streamed = json.loads(capsys.readouterr().out)
    for r in range(2):
        np.testing.assert_allclose(streamed["rods"][r]["tip_history"], out["rods"][r]["tip_history"], atol=1e-12)
    # a free-free rod has no equilibrium: solve refuses the file, naming the rod's ends
    assert main(["solve", str(path), "--json"]) == 2
    err = capsys.readouterr().err
    assert "rods[0].ends" in err and "Traceback" not in err


BAD = [  # (change to the plane file, the key path the one-line message must name)
    ({"contact": {"d_hat": 0.0}}, "contact.d_hat"),
    ({"contact": {"self": "yes"}}, "contact.self"),
    ({"contact": {"friction": -0.1}}, "contact.friction"),
    ({"contact": {"eps_d": 0.0}}, "contact.eps_d"),
    ({"contact": {"broad_phase": "grid"}}, "contact.broad_phase"),
    ({"contact": {"neighbours": 0}}, "contact.neighbours"),
    ({"obstacles": [{"kind": "plane", "point": [-0.055, 0, 0], "normal": [1, 0, 0], "friction": -1}]},
     "obstacles[0].friction"),
    ({"obstacles": [{"kind": "cone"}]}, "obstacles[0].kind"),
    ({"obstacles": [{"kind": "sphere", "center": [0, 0, 0.5], "radius": -1}]}, "obstacles[0].radius"),
    ({"obstacles": [{"kind": "plane", "point": [0, 0, 0], "normal": [0, 0, 0]}]}, "obstacles[0]"),
    ({"obstacles": [dict(FACE["obstacles"][0], length=-0.1)]}, "obstacles[0].length"),
    ({"obstacles": [dict(PLANE["obstacles"][0], length=0.1)]}, "obstacles[0]"),  # a plane has none
    # the plane cuts the rod where the file puts it
    ({"obstacles": [{"kind": "plane", "point": [0.001, 0, 0], "normal": [1, 0, 0]}]}, "obstacles"),
    ({"joints": []}, "(top level)"),
    # friction dissipates: the undamped symplectic integrator refuses it
    ({"obstacles": [{"kind": "plane", "point": [-0.055, 0, 0], "normal": [1, 0, 0], "friction": 0.3}],
      "dynamics": {"t1": 0.1, "dt": 1e-3, "method": "symplectic-euler"}}, "dynamics.method"),
]


@pytest.mark.parametrize("change, key", BAD)
def test_bad_contact_input_exits_2_naming_the_key(change, key, tmp_path, capsys):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(dict(PLANE, **change)))
    assert main(["solve", str(path), "--json"]) == 2
    cap = capsys.readouterr()
    lines = [line for line in cap.err.splitlines() if line.strip()]
    assert len(lines) == 1 and key in lines[0] and "Traceback" not in cap.err
    assert cap.out == ""


def test_bad_several_rod_files_name_the_key():
    rod = dict(ROD, loads={"end_force": [-1.0, 0, 0]})
    beside = dict(rod, geometry={"kind": "points", "points": [[0.05, 0.0, 0.125 * i] for i in range(9)],
                                 "d1": [[1.0, 0.0, 0.0]] * 9})
    dyn = {"t1": 0.01, "dt": 1e-3, "method": "tsit5"}
    moving = dict(beside, ends={"start": {"kind": "clamped", "motion": [[0, 0, 0, 0, 0, 0, 0], [1, 0.1, 0, 0, 0, 0, 0]]},
                                "end": "free"})
    for spec, key in (({"rods": [rod, dict(rod, elements=0)]}, "rods[1].elements"),
                      ({"rods": [rod, dict(beside, initial_velocity={"translation": [0, 0, 0]})]},
                       "rods[1].initial_velocity: applies to dynamics"),
                      ({"rods": [rod, dict(beside, initial_velocity={"translation": [0, 0]})], "dynamics": dyn},
                       "rods[1].initial_velocity.translation"),
                      ({"rods": [rod, beside], "dynamics": dict(dyn, initial_velocity={"translation": [0, 0, 0]})},
                       "dynamics.initial_velocity: with several rods"),
                      ({"rods": [rod, moving]}, "rods[1].ends.start.motion"),
                      ({"rods": [rod, dict(beside, ends={"start": "free", "end": "free"})],
                        "dynamics": dict(dyn, start="equilibrium")}, "dynamics.start"),
                      ({"rods": [rod, beside], "dynamics": dyn,
                        "joints": [{"kind": "pinned", "a": [0, "end"], "b": [1, "end"]}]}, "joints: dynamics with joints"),
                      ({"rods": [rod, rod], "joints": [{"kind": "glued", "a": [0, "end"], "b": [1, "start"]}]},
                       "joints[0].kind"),
                      ({"rods": [rod, rod], "joints": [{"kind": "welded", "a": [0, "end"], "b": [2, "start"]}]},
                       "joints[0].b"),
                      ({"rods": [rod, rod], "joints": [{"kind": "welded", "a": [0, "end"], "b": [0, "end"]}]},
                       "joints[0]: a and b are the same end"),
                      # both rods clamped at their starts, and the joint ties those starts
                      ({"rods": [rod, rod], "joints": [{"kind": "pinned", "a": [0, "start"], "b": [1, "start"]}]},
                       "joints: a joint ties rod 0 start, rod 1 start"),
                      ({"rods": [rod, rod]}, "contact: elements"),  # the same place: interpenetrating
                      # a sweep window of one cannot hold the start (checked before the gaps)
                      ({"rods": [rod, rod], "contact": {"broad_phase": "sweep", "neighbours": 1}},
                       "contact.neighbours: contact neighbours=1 is too few"),
                      ({"rods": []}, "rods")):
        with pytest.raises(ProblemFileError, match=key.replace("[", r"\[").replace("]", r"\]")):
            parse_problem(spec)


def test_simulate_reports_the_contact_state(tmp_path, capsys):
    # a pinned rod swings down onto a plane (generalized-alpha, a soft barrier): the run
    # completes, every saved state keeps a positive gap, and the tip stays off the plane
    spec = {"geometry": {"kind": "straight", "length": 0.2}, "section": {"height": 0.02, "width": 0.02},
            "material": {"mu": 1e10, "nu": 0.25}, "constants": {"k": 0.1}, "elements": 4,
            "ends": {"start": "pinned", "end": "free"}, "loads": {"gravity": [-9.81, 0, 0]},
            "obstacles": [{"kind": "plane", "point": [-0.05, 0, 0.1], "normal": [1, 0, 0]}],
            "contact": {"d_hat": 1e-3, "stiffness": 1e5},
            "dynamics": {"t1": 0.3, "dt": 1e-3, "method": "generalized-alpha", "save_dt": 0.01}}
    path = tmp_path / "drop.json"
    path.write_text(json.dumps(spec))
    assert main(["simulate", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["completed"] and out["min_gap"] > 0
    tips = np.array(out["tip_history"])[:, 1]
    assert tips.min() > -0.05 + 0.01  # the tube's surface (radius 1 cm) above the plane
    assert tips.min() < -0.05 + 0.01 + 1e-3  # and it did reach the barrier
    assert {"active_contacts", "contact_force", "rod_contact_force"} <= set(out)
