"""Float64 by default: importing the package enables x64; opting out raises, never float32."""

import subprocess
import sys


def _run(code, env_extra=None):
    import os

    env = dict(os.environ)
    env.update(env_extra or {})
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)


def test_import_enables_float64_results():
    r = _run(
        "import cosserat_jax as cj, jax.numpy as jnp\n"
        "rod = cj.make_rod(cj.straight_rod(2))\n"
        "X = rod.reference.nodes\n"
        "print(cj.strain_energy(rod, X).dtype, cj.internal_forces(rod, X).dtype, jnp.zeros(1).dtype)"
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["float64", "float64", "float64"]


def test_opt_out_raises_instead_of_float32():
    r = _run("import cosserat_jax as cj\ncj.straight_rod(2)", {"COSSERAT_JAX_NO_X64": "1"})
    assert r.returncode != 0
    assert "float64" in r.stderr and "jax_enable_x64" in r.stderr
