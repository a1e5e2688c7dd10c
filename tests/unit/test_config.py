"""The XLA:CPU compile-time flag added on import: when it is added, and that it changes no result."""

import json
import os
import subprocess
import sys

import jaxlib
import pytest

from cosserat_jax._config import FAST_COMPILE_FLAGS, MEASURED_JAXLIB, OPT_OUT, _series, fast_compile_flags

FLAG = FAST_COMPILE_FLAGS[0]
NAME = FLAG.split("=")[0]
MEASURED = _series(jaxlib.__version__) in MEASURED_JAXLIB


def test_flag_is_added_only_for_measured_jaxlib_and_never_over_the_users():
    assert fast_compile_flags({}, "0.10.2") == FAST_COMPILE_FLAGS
    assert fast_compile_flags({"XLA_FLAGS": "--xla_cpu_multi_thread_eigen=false"}, "0.10.0") == FAST_COMPILE_FLAGS
    # XLA aborts the process on a flag it does not know: other series keep the defaults
    for version in ("0.4.35", "0.9.1", "0.11.0", "1.0.0", "dev"):
        assert fast_compile_flags({}, version) == (), version
    assert fast_compile_flags({"XLA_FLAGS": f"{NAME}=true"}, "0.10.2") == ()
    assert fast_compile_flags({OPT_OUT: "1"}, "0.10.2") == ()


_PROBE = """
import json, os
import cosserat_jax as cj, jax, jax.numpy as jnp
rod = cj.make_rod(cj.straight_rod(2))
X = rod.reference.nodes + 0.01 * jnp.sin(jnp.arange(27.0)).reshape(3, 3, 3)
K = jax.jacfwd(cj.internal_forces, argnums=1)(rod, X)
print(json.dumps({"flags": os.environ.get("XLA_FLAGS", ""), "f": cj.internal_forces(rod, X).ravel().tolist(),
                  "K": K.ravel().tolist()}))
"""


def _probe(env_extra):
    # (the test cache directory is inherited; XLA_FLAGS is part of JAX's cache key)
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", OPT_OUT)}
    env.update(env_extra)
    r = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


@pytest.mark.skipif(not MEASURED, reason=f"the flag is applied on jaxlib {MEASURED_JAXLIB} only")
def test_import_adds_the_flag_and_results_equal_xla_defaults():
    import numpy as np

    fast = _probe({})
    default = _probe({OPT_OUT: "1"})
    assert FLAG in fast["flags"].split()
    assert NAME not in default["flags"]
    # Forces and exact tangent of a deformed 2-element rod: a different code generator may
    # reorder floating-point operations, nothing more, so they agree to a few ulps of the
    # largest entry (1e-12 relative leaves a factor of ~5000 over float64 round-off).
    for key in ("f", "K"):
        a, b = np.asarray(fast[key]), np.asarray(default[key])
        assert np.max(np.abs(a - b)) <= 1e-12 * np.max(np.abs(b)), key
        assert np.max(np.abs(b)) > 0


_CACHE_PROBE = """
import json
import jax, jax.numpy as jnp
import cosserat_jax as cj
rod = cj.make_rod(cj.straight_rod(2))
e = jax.jit(cj.strain_energy)(rod, rod.reference.nodes * 1.01)
print(json.dumps({"dir": jax.config.jax_compilation_cache_dir, "e": float(e)}))
"""


def _cache_probe(tmp_path, extra):
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_") and k != "COSSERAT_JAX_NO_CACHE"}
    env.update({"XDG_CACHE_HOME": str(tmp_path), **extra})
    r = subprocess.run([sys.executable, "-c", _CACHE_PROBE], capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_library_import_turns_the_compile_cache_on_in_its_documented_place(tmp_path):
    # issue 27 item 6: a script (not only the CLI) keeps its compiled programs between
    # processes, in $XDG_CACHE_HOME/cosserat-jax/xla; COSSERAT_JAX_NO_CACHE=1 turns it off
    # and a directory the user chose wins.
    from cosserat_jax._config import CACHE_OPT_OUT

    where = tmp_path / "cosserat-jax" / "xla"
    on = _cache_probe(tmp_path, {})
    assert on["dir"] == str(where) and any(where.iterdir())
    again = _cache_probe(tmp_path, {})
    assert again["e"] == on["e"]
    off_home = tmp_path / "off"
    off = _cache_probe(off_home, {CACHE_OPT_OUT: "1"})
    assert off["dir"] in (None, "") and not (off_home / "cosserat-jax").exists()
    mine = tmp_path / "mine"
    user = _cache_probe(tmp_path / "user", {"JAX_COMPILATION_CACHE_DIR": str(mine),
                                                 "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0"})
    assert user["dir"] == str(mine) and any(mine.iterdir())


_PROGRAM_PROBE = """
import json, logging
import jax
import cosserat_jax as cj
from cosserat_jax import problems
traced = []
class Grab(logging.Handler):
    def emit(self, record):
        # the solve's program, traced by itself or for export (`exported_call`'s "flat")
        if record.getMessage().startswith(("Finished tracing _solve ", "Finished tracing flat ")):
            traced.append(1)
logging.getLogger("jax").addHandler(Grab())
rod = cj.make_rod(cj.straight_rod(4))
b = problems.cantilever_boundary(rod.reference, 0.001 * problems.load_unit(rod), 90.0)
with jax.log_compiles(True):
    sol = cj.solve_equilibrium(rod, b, load=1.0)
print(json.dumps({"traced": len(traced), "X": sol.X.tolist(), "stable": bool(sol.stable),
                  "iterations": int(sol.iterations)}))
"""


def test_a_new_process_loads_the_traced_solve_instead_of_tracing_it(tmp_path):
    # issue 27 item 6: the first solve of a new process is set by loading programs, not by
    # tracing them (`_misc/exported.py`): the second process traces no `_solve` and gets
    # the first's answer to the bit; without the program cache it traces, same answer.
    from cosserat_jax._misc.exported import PROGRAM_DIR_ENV, PROGRAM_OPT_OUT, _serializable

    # flatbuffers (jax.export's serialization) is a dependency (pyproject.toml): no skip
    assert _serializable()

    def probe(extra):
        env = {k: v for k, v in os.environ.items() if k not in (PROGRAM_DIR_ENV, PROGRAM_OPT_OUT)}
        env.update({PROGRAM_DIR_ENV: str(tmp_path / "programs"), **extra})
        r = subprocess.run([sys.executable, "-c", _PROGRAM_PROBE], capture_output=True, text=True, env=env,
                           timeout=600)
        assert r.returncode == 0, r.stderr[-2000:]
        return json.loads(r.stdout.strip().splitlines()[-1])

    first = probe({})
    assert first["traced"] >= 1 and first["stable"] and len(list((tmp_path / "programs").iterdir())) == 1
    second = probe({})
    assert second["traced"] == 0
    assert second["X"] == first["X"] and second["iterations"] == first["iterations"]
    plain = probe({PROGRAM_OPT_OUT: "1"})
    assert plain["traced"] >= 1
    # the same program, traced again: the same floating-point operations
    assert plain["X"] == first["X"]
