"""Issue 9: a batched sweep sharded over 4 forced host devices equals the one-device result.

Its own file (collected first) because the subprocess compiles one program per device: the
longest single test, best started early on an xdist worker.
"""

import json
import os
import subprocess
import sys
import textwrap

SHARDED_SCRIPT = textwrap.dedent("""
    import json, jax, jax.numpy as jnp, numpy as np
    import cosserat_jax as cj
    from cosserat_jax import paper, solve_batch
    rod = paper.paper_rod(4)
    b = paper.cantilever_boundary(rod.reference, 1.0e5, 90.0)
    # 6 cases on 4 devices: padded to 8; case 3 (P / mu*A = 1) cannot converge
    loads = jnp.array([0.2, 0.4, 0.6, 1.0e3, 0.8, 1.0])
    kw = dict(stepping=cj.LoadStepping(steps=4, max_increments=40))
    one = solve_batch(rod, b, loads, devices=jax.devices()[:1], **kw)
    many = solve_batch(rod, b, loads, **kw)
    ok = np.asarray(one.converged)
    print(json.dumps({
        "devices": jax.device_count(), "shards": len(many.X.sharding.device_set),
        "shape": list(many.X.shape), "one": ok.tolist(), "many": np.asarray(many.converged).tolist(),
        "max_diff": float(np.max(np.abs(np.asarray(one.X)[ok] - np.asarray(many.X)[ok]))),
    }))
""")


def test_sharded_sweep_equals_single_device():
    env = dict(os.environ)
    env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=4").strip()
    out = subprocess.run([sys.executable, "-c", SHARDED_SCRIPT], env=env, capture_output=True,
                         text=True, timeout=600, check=True)
    r = json.loads(out.stdout.strip().splitlines()[-1])
    assert r["devices"] == 4 and r["shards"] == 4
    assert r["shape"] == [6, 5, 3, 3]  # padded to 8 over 4 devices, trimmed back to 6
    assert r["one"] == [True, True, True, False, True, True]
    assert r["many"] == r["one"]
    # the same program per case, partitioned: identical up to round-off
    assert r["max_diff"] < 1e-12
