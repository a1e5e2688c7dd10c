"""Issue 27 item 7: `cosserat-jax sweep --distributed` across two CPU processes on one
machine (coordinator on 127.0.0.1) gives the one-process sweep."""

import json
import os
import socket
import subprocess
import sys

import numpy as np

# k = 0.1: at N = 4 the paper's k = 0.001 folds (hour-glass) below the second load
SWEEP = ["sweep", "--elements", "4", "--k", "0.1", "--loads", "0.001:0.01:4", "--json"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _cli(log_dir, name, *args):
    """Start the CLI with stdout and stderr in files of `log_dir`: a rank whose stderr pipe
    fills while the test waits on the other rank would stall before JAX's shutdown barrier,
    and the barrier then aborts both."""
    # one CPU device per process: the two processes hold one shard each
    env = dict(os.environ, XLA_FLAGS=" ".join(f for f in os.environ.get("XLA_FLAGS", "").split()
                                               if "force_host_platform_device_count" not in f))
    out, err = (open(log_dir / f"{name}.{s}", "w+") for s in ("out", "err"))
    return subprocess.Popen([sys.executable, "-m", "cosserat_jax.cli", *args], stdout=out,
                            stderr=err, text=True, env=env), out, err


def _finish(started):
    proc, out, err = started
    proc.wait(timeout=600)
    out.seek(0), err.seek(0)
    text = out.read(), err.read()
    out.close(), err.close()
    return proc, text


def _rows(out):
    tips = np.array([t if t is not None else [np.nan] * 3 for t in out["tip"]], float)
    return tips, np.array([np.nan if v is None else v for v in out["kappa0"]], float)


def test_two_process_sweep_equals_the_one_process_sweep(tmp_path):
    # The one-process sweep runs first, alone: it fills the persistent compilation cache the
    # subprocesses share (conftest), so the two ranks mostly trace and start level.
    single = _finish(_cli(tmp_path, "single", *SWEEP))
    port = _free_port()
    dist = ["--distributed", "--coordinator", f"127.0.0.1:{port}", "--num-processes", "2"]
    started = [_cli(tmp_path, f"rank{i}", *SWEEP, *dist, "--process-id", str(i)) for i in range(2)]
    runs = [_finish(s) for s in started] + [single]
    for p, (_, err) in runs:
        assert p.returncode == 0, err[-2000:]
    outs = [text for _, text in runs]
    # process 0 prints the JSON, process 1 nothing
    assert outs[1][0].strip() == ""
    two, one = json.loads(outs[0][0]), json.loads(outs[2][0])
    assert two["converged"] == one["converged"] and all(one["converged"])
    assert two["stable"] == one["stable"]
    for a, b in zip(_rows(two), _rows(one)):
        # the same compiled solve on the same inputs, on a shard instead of the whole batch:
        # equal to round-off (1e-12 m on a 1 m rod)
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
