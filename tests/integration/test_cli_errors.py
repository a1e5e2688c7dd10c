"""Issue 27 item 8: no traceback for a user.  Every command given a bad or infeasible
request exits with its documented status (docs/cli.md: 0 success, 1 not converged, 2 bad
arguments, 3 a limit point below the requested load) with one line on stderr, and with
``--json`` prints valid JSON (no NaN literals) carrying ``converged: false`` and a
``reason`` when it prints any.  The catalogue runs in-process (the handlers are the ones the
console script calls; one subprocess checks the script itself)."""

import json
import subprocess
import sys

import pytest

from cosserat_jax import _static
from cosserat_jax.cli import main
from helpers import REPO


def _strict_json(text):
    def reject(name):
        raise AssertionError(f"non-JSON literal {name} in the output")

    return json.loads(text, parse_constant=reject)


def _run(argv, capsys):
    code = main(argv)
    cap = capsys.readouterr()
    assert "Traceback" not in cap.err and "Traceback" not in cap.out
    err = [line for line in cap.err.splitlines() if line.strip()]
    return code, cap.out, err


BAD = [  # (argv, the field the message must name)
    (["cantilever", "--elements", "0", "--load", "0.01"], "--elements"),
    (["cantilever", "--elements", "4", "--load", "nan"], "--load"),
    (["cantilever", "--elements", "4", "--load", "0.01", "--branch", "IV"], "--branch"),
    (["cantilever", "--elements", "4", "--load", "0.01", "--k", "-1"], "--k"),
    (["buckling", "--elements", "4", "--load-ratio", "-1"], "--load-ratio"),
    (["sweep", "--loads", "0:x:3", "--elements", "4"], "--loads"),
    (["sweep", "--loads", "0:0.05:3", "--elements", "4"], "--loads"),
    (["sweep", "--loads", "0.001:0.01:2", "--elements", "4", "--distributed", "--num-processes", "0"],
     "--num-processes"),
    (["sweep", "--loads", "0.001:0.01:2", "--elements", "4", "--distributed", "--num-processes", "2",
      "--process-id", "2"], "--process-id"),
    (["sweep", "--loads", "0.001:0.01:2", "--elements", "4", "--distributed", "--coordinator", "nohost"],
     "--coordinator"),
    (["sweep", "--loads", "0.001:0.01:2", "--elements", "4", "--distributed", "--init-timeout", "0"],
     "--init-timeout"),
    (["vibrate", "--elements", "4", "--slenderness", "-1"], "--slenderness"),
    (["vibrate", "--elements", "4", "--modes", "0"], "--modes"),
    (["release", "--elements", "4", "--load", "0.001", "--periods", "0"], "--periods"),
    (["release", "--elements", "4", "--load", "0.001", "--rtol", "-1"], "rtol"),
    (["release", "--elements", "4", "--load", "0.001", "--samples-per-period", "0"], "samples_per_period"),
    (["ring", "--elements", "4", "--slenderness", "0"], "--slenderness"),
    (["torsion", "--elements", "4", "--slenderness", "0"], "--slenderness"),
    (["sensitivity", "--elements", "4", "--load", "0.01", "--wrt", "foo"], "--wrt"),
    (["solve", "/nonexistent/problem.json"], "problem file"),
    (["figures", "--out", "/tmp/unused", "--only", "nope"], "--only"),
    (["nope"], "command"),
]


@pytest.mark.parametrize("argv,field", BAD, ids=[" ".join(a[:1] + [f]) for a, f in BAD])
def test_a_bad_argument_exits_2_with_one_line_naming_it(argv, field, capsys):
    code, out, err = _run(argv + ["--json"] if argv[0] not in ("nope", "figures") else argv, capsys)
    assert code == 2
    assert out == ""
    assert len(err) == 1 and err[0].startswith("cosserat-jax") and field in err[0]


def test_infeasible_requests_say_why_in_valid_json(capsys, tmp_path):
    # a force past the rod's limit point: status 3, the state at the limit, its load
    code, out, err = _run(["cantilever", "--elements", "4", "--load", "0.05", "--json"], capsys)
    res = _strict_json(out)
    assert code == 3 and res["converged"] is False and res["limit_load"] < 0.05 and res["reason"]
    assert len(err) == 1

    # a problem file whose load cannot be reached by the load stepping (one step, a force
    # far beyond what a single Newton solve from the reference can take): status 1
    spec = json.loads((REPO / "docs" / "examples" / "quarter_arc.json").read_text())
    spec["loads"]["end_force"] = [0.0, 0.0, 1.0e9]
    spec["load_steps"] = 1
    path = tmp_path / "hard.json"
    path.write_text(json.dumps(spec))
    code, out, err = _run(["solve", str(path), "--json"], capsys)
    res = _strict_json(out)
    assert code == 1 and res["converged"] is False and res["reason"]
    assert len(err) == 1


def test_a_distributed_sweep_without_its_coordinator_exits_1_with_one_line(capsys):
    # nothing listens on port 1: the process gives up after --init-timeout, before JAX's
    # own client would abort the whole process
    code, out, err = _run(["sweep", "--loads", "0.001:0.01:2", "--elements", "4", "--distributed",
                           "--coordinator", "127.0.0.1:1", "--num-processes", "2", "--process-id", "1",
                           "--init-timeout", "1", "--json"], capsys)
    assert code == 1 and out == ""
    assert len(err) == 1 and "coordinator" in err[0]


def test_a_failure_inside_a_handler_is_one_line_and_json(capsys, monkeypatch):
    # whatever a handler raises reaches the user as a reason, not a traceback
    import cosserat_jax.cli as cli

    def boom(args):
        raise MemoryError("RESOURCE_EXHAUSTED: Out of memory allocating 68898119384 bytes\n  more")

    parser = cli.build_parser

    def patched():
        p = parser()
        p._subparsers._group_actions[0].choices["ring"].set_defaults(func=boom)
        return p

    monkeypatch.setattr(cli, "build_parser", patched)
    code, out, err = _run(["ring", "--elements", "4", "--slenderness", "10", "--json"], capsys)
    res = _strict_json(out)
    assert code == 1 and res == {"converged": False, "reason": "MemoryError: RESOURCE_EXHAUSTED: Out of memory "
                                 "allocating 68898119384 bytes"}
    assert len(err) == 1 and "RESOURCE_EXHAUSTED" in err[0]


def test_the_structured_check_above_the_dense_threshold_gives_the_dense_answer(capsys, monkeypatch):
    # The case of the issue: above EIGEN_THRESHOLD the check used to be off, `stable` NaN
    # and the stability bisection endless.  With the threshold at 0 every solve takes the
    # O(N) check; the answer (through the limit-point search of `--start zero`) must be the
    # dense path's.  Tolerances: the states are the same solves (round-off); the lowest
    # eigenvalue agrees to the shift-invert tolerance, 1e-11 of the largest eigenvalue's
    # magnitude (`Spectrum.scale`: 16.6 for this tangent).
    argv = ["cantilever", "--elements", "4", "--load", "0.01", "--json"]
    code, out, _ = _run(argv, capsys)
    dense = _strict_json(out)
    monkeypatch.setattr(_static.solve, "EIGEN_THRESHOLD", 0)
    code_s, out, _ = _run(argv, capsys)
    structured = _strict_json(out)
    assert code_s == code
    assert structured["stable"] == dense["stable"] and structured["negative_eigenvalues"] == 0
    assert abs(structured["min_eigenvalue"] - dense["min_eigenvalue"]) <= 1e-11 * 20.0
    for key in ("tip_angle", "kappa0"):
        assert abs(structured[key] - dense[key]) <= 1e-12 * abs(dense[key])


def test_the_console_script_prints_no_traceback():
    proc = subprocess.run([sys.executable, "-m", "cosserat_jax.cli", "buckling", "--elements", "4",
                           "--load-ratio", "0", "--json"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.strip().count("\n") == 0 and "--load-ratio" in proc.stderr
