"""Issue 26 (item 5): dynamic problem files and `cosserat-jax simulate FILE`.

A small steel cantilever (N = 4) released from its static deflection under an end force:
the load history drops the force to zero over the first step.  Oracles: the static solve of
the same file (the first saved state), the contract's keys and units, the exported files
against the reported history, and the catalogue of malformed files (exit 2, key path named).
"""

import copy
import json

import numpy as np
import pytest
from helpers import steel_cantilever_spec

from cosserat_jax.cli import main
from cosserat_jax.io import ProblemFileError, parse_problem

SPEC = steel_cantilever_spec()


def _write(tmp_path, spec):
    path = tmp_path / "problem.json"
    path.write_text(json.dumps(spec))
    return path


def test_simulate_releases_the_static_deflection(tmp_path, capsys):
    path = _write(tmp_path, SPEC)
    assert main(["solve", str(path), "--json"]) == 0  # solve ignores the dynamics block
    static = json.loads(capsys.readouterr().out)
    code = main(["simulate", str(path), "--json", "--npz", str(tmp_path / "run.npz"),
                 "--pvd", str(tmp_path / "run.pvd")])
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out["completed"] is True and out["reason"] == ""
    assert set(out) >= {"completed", "t_reached", "reason", "steps", "newton_iterations", "method", "dt",
                        "wall_s", "tip_history", "energy"}
    assert out["method"] == "generalized-alpha" and out["dt"] == 5e-4 and out["steps"] == 40
    assert out["t_reached"] == pytest.approx(0.02, rel=1e-12) and out["newton_iterations"] >= out["steps"]
    tip = np.asarray(out["tip_history"])
    assert tip.shape == (11, 4)  # save_dt 2 ms over 20 ms, both ends included
    np.testing.assert_allclose(tip[:, 0], np.linspace(0.0, 0.02, 11), rtol=0, atol=1e-12)
    # the run starts from the static equilibrium of the same file (load factor 1)
    np.testing.assert_allclose(tip[0, 1:], static["tip"], rtol=1e-12, atol=1e-12)
    # released, the tip swings back through the straight position (first period ~ 0.03 s)
    assert tip[:, 1].min() < 0.2 * tip[0, 1]
    e = out["energy"]
    assert set(e) == {"t", "kinetic", "strain", "load_potential", "dissipated", "total"}
    total = np.asarray(e["kinetic"]) + np.asarray(e["strain"]) + np.asarray(e["load_potential"]) + np.asarray(
        e["dissipated"])
    np.testing.assert_allclose(total, e["total"], rtol=1e-12)
    # after the release the force is gone and the energy stays (generalized-alpha conserves
    # no nonlinear energy exactly: at ~60 steps per period its energy error is O((w h)^2 /
    # 12) ~ 1e-3 at most; rho_inf = 0.9 removes only the section modes' small share)
    after = np.asarray(e["total"])[1:]
    np.testing.assert_allclose(after, after[0], rtol=1e-3)
    run = np.load(tmp_path / "run.npz")
    np.testing.assert_allclose(run["centroids"][:, -1], tip[:, 1:], rtol=0, atol=0)
    np.testing.assert_allclose(run["t"], tip[:, 0], rtol=0, atol=0)
    pvd = (tmp_path / "run.pvd").read_text()
    assert pvd.count("<DataSet") == 11 and (tmp_path / "run_00010.vtp").read_text().startswith("<?xml")


def test_initial_velocity_as_a_rigid_rotation_and_as_a_file(tmp_path):
    # A rigid rotation about the first node and the same centroid velocities from a file
    # give the same nodal director rates (the file's derived section rates are those of the
    # rotation normal to the straight centre line; this rotation has no twist part).
    spec = copy.deepcopy(SPEC)
    w = [0.0, 3.0, 0.0]
    spec["dynamics"]["initial_velocity"] = {"translation": [0.0, 0.0, 0.0], "rotation": w}
    rigid = parse_problem(spec).dynamics["velocity"]
    np.savetxt(tmp_path / "v0.csv", rigid[:, 0])
    spec["dynamics"]["initial_velocity"] = {"file": "v0.csv"}
    from_file = parse_problem(spec, str(tmp_path)).dynamics["velocity"]
    np.testing.assert_allclose(from_file, rigid, rtol=0, atol=1e-12)


@pytest.mark.parametrize(
    ("change", "path"),
    [
        ({"dt": -1.0}, "dynamics.dt"),
        ({"method": "rk4"}, "dynamics.method"),
        ({"rho_inf": 1.5}, "dynamics.rho_inf"),
        ({"save_times": [0.0, 0.01, 0.005]}, "dynamics.save_times"),
        ({"load_history": [[0.0, 1.0], [0.0, 0.5]]}, "dynamics.load_history"),
        ({"start": "rest"}, "dynamics.start"),
        ({"damping": {"eta1": -1.0}}, "dynamics.damping.eta1"),
        ({"initial_velocity": {"file": "missing.csv"}}, "dynamics.initial_velocity.file"),
        ({"t_end": 1.0}, "dynamics"),
    ],
)
def test_malformed_dynamics_blocks_exit_2_naming_the_key(change, path, tmp_path, capsys):
    spec = copy.deepcopy(SPEC)
    if "save_times" in change:
        del spec["dynamics"]["save_dt"]
    spec["dynamics"].update(change)
    with pytest.raises(ProblemFileError, match=path.replace(".", r"\.")):
        parse_problem(spec, str(tmp_path))
    assert main(["simulate", str(_write(tmp_path, spec)), "--json"]) == 2
    assert path in capsys.readouterr().err


def test_a_run_that_blows_up_exits_1_with_its_reason(tmp_path, capsys):
    # symplectic Euler far above its stability limit 2 / w_max: the state blows up and the
    # run stops early with the reason and the time reached, exit 1; a file without a
    # dynamics block is a bad file for simulate (exit 2)
    spec = copy.deepcopy(SPEC)
    spec["dynamics"] = {"t1": 0.02, "dt": 5e-4, "method": "symplectic-euler", "start": "equilibrium"}
    assert main(["simulate", str(_write(tmp_path, spec)), "--json"]) == 1
    out = json.loads(capsys.readouterr().out)
    assert out["completed"] is False and out["reason"] and out["t_reached"] < 0.02
    assert all(row[0] <= out["t_reached"] for row in out["tip_history"])
    del spec["dynamics"]
    assert main(["simulate", str(_write(tmp_path, spec)), "--json"]) == 2


def test_an_infeasible_start_exits_1_with_json_and_no_traceback(tmp_path, capsys):
    # the starting equilibrium under an end force of 1e12 N (far past what the rod carries)
    # does not converge: exit 1, one line on stderr, JSON with completed false and the reason
    spec = copy.deepcopy(SPEC)
    spec["loads"]["end_force"] = [1e12, 0.0, 0.0]
    assert main(["simulate", str(_write(tmp_path, spec)), "--json"]) == 1
    captured = capsys.readouterr()
    out = json.loads(captured.out)
    assert out["completed"] is False and "did not converge" in out["reason"]
    assert "Traceback" not in captured.err and len(captured.err.strip().splitlines()) == 1


def test_notebook_problem_files_and_cli_runs():
    from helpers import run_notebook

    ns = run_notebook("problem_files_and_cli", N=4, T1=0.02)
    assert ns["out"]["completed"] is True and ns["static"]["converged"] is True


def test_energy_conserving_with_an_end_moment_is_a_bad_file(tmp_path, capsys):
    # its discrete gradient covers the strain energy only; an end moment's work is not a
    # function of the element metric, so the file is refused (exit 2, the key named)
    spec = copy.deepcopy(SPEC)
    spec["loads"] = {"end_moment": [0.0, 50.0, 0.0]}
    spec["dynamics"]["method"] = "energy-conserving"
    del spec["dynamics"]["rho_inf"]
    with pytest.raises(ProblemFileError, match=r"dynamics\.method.*end_moment"):
        parse_problem(spec, str(tmp_path))
    assert main(["simulate", str(_write(tmp_path, spec)), "--json"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "dynamics.method" in err[0]
