"""Issue 26 (item 5): a clamped end's prescribed motion (`ClampedMotion`, problem files'
``ends.*.motion``) and the streamed, resumable record of `simulate FILE --npz`.

Oracles: a rigid translation of the whole rod (exact: no strain, so every node follows the
end), the same turning clamp expressed through `Boundary.rotate` and the motion factor (an
independent path of the tested boundary code), and the unchunked run for the chunked and
resumed records (the trapezoidal rule's acceleration satisfies the equations of motion at
every step end, so a restart from a saved state is the same run to the Newton tolerance).
"""

import copy
import json

import jax.numpy as jnp
import numpy as np
import pytest
from helpers import steel_cantilever_spec

import cosserat_jax as cj
from cosserat_jax.cli import main
from cosserat_jax.io import _problem_file, parse_problem, simulate_problem
from cosserat_jax.io._record import RecordError

SPEC = steel_cantilever_spec(rho_inf=1.0)  # the trapezoidal rule: restarts are exact


def _rod(n=4):
    ref = cj.straight_rod(n, 1.0, section=cj.Section.rectangle(0.05, 0.05))
    return cj.make_rod(ref, cj.MooneyRivlin.from_moduli(2e11, 8e10), k=0.1, density=7800.0)


def test_a_rigid_translation_of_the_clamp_carries_the_whole_rod():
    # Started with the clamp's velocity everywhere, the rod translates rigidly: no strain,
    # so every node is at X_ref + V t to the Newton tolerance (1e-8 of the length).
    rod = _rod()
    b = cj.Boundary.free(rod.reference).clamp(0)
    vel = np.array([0.3, -0.2, 0.1])
    ts = jnp.asarray([0.0, 0.05])
    motion = cj.ClampedMotion(node=0, ts=ts, translation=ts[:, None] * vel, rotation=jnp.zeros((2, 3)))
    V0 = jnp.zeros_like(rod.reference.nodes).at[:, 0].set(vel)
    tr = cj.simulate(rod, b, t1=0.04, V0=V0, ts=jnp.linspace(0, 0.04, 5), dt0=2e-3, end_motion=motion,
                     solver=cj.GeneralizedAlpha(rho_inf=1.0))
    expected = np.asarray(rod.reference.nodes)[None] + np.zeros((5, 1, 1, 1))
    expected[:, :, 0] += np.linspace(0, 0.04, 5)[:, None, None] * vel
    np.testing.assert_allclose(np.asarray(tr.X)[:5], expected, rtol=0, atol=1e-8)
    # the strain energy is zero to its round-off: terms of size E V (5e8 J here) cancel
    assert float(np.max(np.abs(tr.strain[:5]))) < 1e-15 * 2e11 * 0.05**2 * 1.0


def test_a_turning_clamp_equals_the_boundarys_rotating_frames():
    # The end clamp turned about the rod axis and lifted, along one profile f(t): as a
    # ClampedMotion table, and as Boundary.rotate / fix values with the motion factor f.
    # The two build the same X(t) by different code, so the runs agree to the Newton
    # tolerance (1e-8 relative) -- differences of the step's round-off only.
    rod = _rod()
    omega, lift = np.array([0.0, 0.0, 0.4]), np.array([0.01, 0.0, 0.0])
    t_tab = np.linspace(0.0, 0.02, 21)
    f = np.sin(0.5 * np.pi * t_tab / 0.02) ** 2
    held = cj.Boundary.free(rod.reference).clamp(0).clamp(-1)
    table = cj.ClampedMotion(node=-1, ts=jnp.asarray(t_tab), translation=jnp.asarray(f[:, None] * lift),
                             rotation=jnp.asarray(f[:, None] * omega))
    D0 = np.asarray(rod.reference.nodes[-1, 0])
    framed = held.fix(-1, "d0", value=D0 + lift).rotate(-1, omega)
    factor = cj.PiecewiseLinear(ts=jnp.asarray(t_tab), values=jnp.asarray(f))
    kw = dict(t1=0.02, ts=jnp.linspace(0, 0.02, 6), dt0=1e-3, solver=cj.GeneralizedAlpha(rho_inf=0.8))
    a = cj.simulate(rod, held, end_motion=table, **kw)
    b = cj.simulate(rod, framed, motion=factor, **kw)
    assert float(np.max(np.abs(np.asarray(a.X)[-1, -1, 1] - np.asarray(rod.reference.nodes[-1, 1])))) > 0.1
    np.testing.assert_allclose(np.asarray(a.X), np.asarray(b.X), rtol=0, atol=1e-8)


def test_clamped_motion_bad_input():
    rod = _rod()
    free_end = cj.Boundary.free(rod.reference).clamp(0)
    ts = jnp.asarray([0.0, 1.0])
    ok = dict(translation=jnp.zeros((2, 3)), rotation=jnp.zeros((2, 3)))
    with pytest.raises(ValueError, match="must be clamped"):
        cj.simulate(rod, free_end, t1=0.01, dt0=1e-3, end_motion=cj.ClampedMotion(node=-1, ts=ts, **ok))
    with pytest.raises(ValueError, match="strictly increasing"):
        cj.ClampedMotion(node=0, ts=jnp.asarray([0.0, 0.0]), **ok)
    with pytest.raises(ValueError, match="rotation must have shape"):
        cj.ClampedMotion(node=0, ts=ts, translation=jnp.zeros((2, 3)), rotation=jnp.zeros((3, 3)))
    with pytest.raises(ValueError, match="fixed constraints"):
        cj.simulate(rod, free_end, t1=0.01, dt0=1e-3, solver="energy-conserving",
                    end_motion=cj.ClampedMotion(node=0, ts=ts, **ok))


def _write(tmp_path, spec, name="problem.json"):
    path = tmp_path / name
    path.write_text(json.dumps(spec))
    return path


def test_a_problem_files_moving_clamp_is_the_apis_clamped_motion(tmp_path, capsys):
    spec = copy.deepcopy(SPEC)
    rows = [[0.0, 0, 0, 0, 0, 0, 0], [0.01, 0.002, 0, 0, 0, 0.05, 0], [0.02, 0.002, 0, 0, 0, 0.05, 0]]
    spec["ends"]["start"] = {"kind": "clamped", "motion": rows}
    problem = parse_problem(spec)
    traj, report = simulate_problem(problem)
    r = np.asarray(rows)
    motion = cj.ClampedMotion(node=0, ts=jnp.asarray(r[:, 0]), translation=jnp.asarray(r[:, 1:4]),
                              rotation=jnp.asarray(r[:, 4:7]))
    X0, _, load = _problem_file._start(problem)
    api = cj.simulate(problem.rod, problem.boundary, t1=0.02, X0=X0, ts=jnp.asarray(problem.dynamics["save_times"]),
                      dt0=5e-4, solver=cj.GeneralizedAlpha(rho_inf=1.0), load=load, end_motion=motion)
    np.testing.assert_allclose(np.asarray(report["tip_history"])[:, 1:], np.asarray(api.X)[:11, -1, 0], rtol=0,
                               atol=1e-12)
    # the clamp is where the table puts it: moved by 2 mm and turned by 0.05 rad at 10 ms
    X = np.asarray(traj.X)
    i = int(np.argmin(np.abs(np.asarray(traj.ts) - 0.01)))
    np.testing.assert_allclose(X[i, 0, 0], [0.002, 0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(X[i, 0, 1], cj.rotation_matrix(jnp.asarray([0, 0.05, 0])) @ np.array([1.0, 0, 0]),
                               atol=1e-15)
    assert main(["simulate", str(_write(tmp_path, spec)), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["completed"] is True


@pytest.mark.parametrize("change, path", [
    (lambda s: s["ends"].update(start={"kind": "clamped", "motion": [[0.0, 1, 2]]}), "ends.start.motion"),
    (lambda s: s["ends"].update(start={"kind": "clamped", "motion": [[0.1, *[0] * 6], [0.0, *[0] * 6]]}),
     "ends.start.motion (times)"),
    (lambda s: s["ends"].update(end={"kind": "free", "motion": [[0.0, *[0] * 6]]}), "ends.end.motion"),
    (lambda s: s["ends"].update(start={"kind": "clamped", "motion": [[0.0, 0.001, *[0] * 5]]}), "ends.start.motion"),
    (lambda s: (s["ends"].update(start={"kind": "clamped", "motion": [[0.0, *[0] * 6]]}),
                s["dynamics"].update(method="energy-conserving"), s["dynamics"].pop("rho_inf")), "dynamics.method"),
])
def test_bad_end_motions_exit_2_naming_the_key(change, path, tmp_path, capsys):
    spec = copy.deepcopy(SPEC)
    change(spec)
    assert main(["simulate", str(_write(tmp_path, spec)), "--json"]) == 2
    err = capsys.readouterr().err.strip()
    assert f"problem file: {path}:" in err and "\n" not in err and "Traceback" not in err


def _npz(path):
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


def test_a_chunked_record_is_the_unchunked_run_and_resumes_after_a_kill(tmp_path, capsys, monkeypatch):
    path = _write(tmp_path, SPEC)
    assert main(["simulate", str(path), "--json", "--npz", str(tmp_path / "whole.npz"), "--chunk", "100"]) == 0
    whole = json.loads(capsys.readouterr().out)
    assert main(["simulate", str(path), "--json", "--npz", str(tmp_path / "chunked.npz"), "--chunk", "3",
                 "--pvd", str(tmp_path / "run.pvd")]) == 0
    chunked = json.loads(capsys.readouterr().out)
    a, b = _npz(tmp_path / "whole.npz"), _npz(tmp_path / "chunked.npz")
    assert a["t"].shape == (11,) and b["centroids"].shape == (11, 5, 3)
    assert int(b["steps"]) == whole["steps"] == chunked["steps"] == 40
    # restarts at 6 ms, 12 ms, 18 ms: the same run to the Newton tolerance (1e-8 of L)
    np.testing.assert_allclose(b["t"], a["t"], rtol=0, atol=1e-15)
    np.testing.assert_allclose(b["centroids"], a["centroids"], rtol=0, atol=1e-8)
    np.testing.assert_allclose(b["total"], a["total"], rtol=1e-6)
    np.testing.assert_allclose(np.asarray(chunked["tip_history"]), np.asarray(whole["tip_history"]), atol=1e-8)
    assert (tmp_path / "run.pvd").read_text().count("<DataSet") == 11 and (tmp_path / "run_00010.vtp").exists()

    # killed after two chunks: the parts folder keeps them; --resume finishes the record
    calls = {"n": 0}
    real = _problem_file.simulate

    def dies_on_the_third(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(_problem_file, "simulate", dies_on_the_third)
    killed = tmp_path / "killed.npz"
    with pytest.raises(KeyboardInterrupt):
        main(["simulate", str(path), "--json", "--npz", str(killed), "--chunk", "3"])
    capsys.readouterr()
    assert not killed.exists() and len(list((tmp_path / "killed.npz.parts").glob("chunk_*.npz"))) == 2
    monkeypatch.setattr(_problem_file, "simulate", real)
    assert main(["simulate", str(path), "--json", "--npz", str(killed), "--chunk", "3", "--resume"]) == 0
    resumed = json.loads(capsys.readouterr().out)
    c = _npz(killed)
    assert not (tmp_path / "killed.npz.parts").exists()
    np.testing.assert_allclose(c["centroids"], a["centroids"], rtol=0, atol=1e-8)
    np.testing.assert_allclose(c["dissipated"], a["dissipated"], atol=1e-12)
    assert resumed["steps"] == 40 and resumed["completed"] is True and len(resumed["tip_history"]) == 11
    # a completed record resumes to itself; another problem's record is refused
    assert main(["simulate", str(path), "--json", "--npz", str(killed), "--resume"]) == 0
    again = json.loads(capsys.readouterr().out)
    assert again["steps"] == 40 and again["tip_history"] == resumed["tip_history"]
    other = copy.deepcopy(SPEC)
    other["loads"]["end_force"] = [100.0, 0.0, 0.0]
    assert main(["simulate", str(_write(tmp_path, other, "other.json")), "--npz", str(killed), "--resume"]) == 2
    err = capsys.readouterr().err.strip()
    assert "--resume:" in err and "another problem" in err and "\n" not in err
    assert killed.exists()  # the refused record is left as it was
    assert main(["simulate", str(path), "--resume"]) == 2
    assert "--npz" in capsys.readouterr().err
    with pytest.raises(RecordError, match="not a record this version can resume"):
        from cosserat_jax.io import save_npz
        save_npz(tmp_path / "old.npz", a["centroids"][:, :, None].repeat(3, 2), 0.05, 0.05, t=a["t"])
        _problem_file.StreamingRecord(tmp_path / "old.npz", 0.05, 0.05, "x").resume()
