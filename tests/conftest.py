import os
import tempfile

# Keep test runs reproducible on the 2-core CI machines.
os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false")
# The suite is compile-bound, and the same programs (the N = 2..32 solves, their adjoints) are
# compiled by both xdist workers, again after each module's `jax.clear_caches()`, and by the
# notebook kernels and subprocesses (which inherit these variables): JAX's persistent
# compilation cache lets all of them share one XLA compilation per program.  Results do not
# depend on it (the key is the program and the JAX/XLA version).
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", os.path.join(tempfile.gettempdir(), "cosserat-jax-test-xla-cache"))
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")
# The traced-program cache (`cosserat_jax._misc.exported`) is off in the suite: a process
# that exports a program traces it no faster than one that does not, and then lowers the
# exported module too (the suite's processes are new to most of their programs: measured
# +10 % on a cold run of the solver tests).  tests/unit/test_exported.py and test_config.py
# turn it on to test it.
os.environ.setdefault("COSSERAT_JAX_NO_PROGRAM_CACHE", "1")
os.environ.setdefault("COSSERAT_JAX_PROGRAM_DIR", os.path.join(tempfile.gettempdir(), "cosserat-jax-test-programs"))

import cosserat_jax  # noqa: E402,F401  (enables float64)
import jax  # noqa: E402

assert jax.config.jax_enable_x64, "cosserat_jax must enable float64 on import"


import pytest  # noqa: E402


@pytest.fixture(autouse=True, scope="module")
def _release_compiled_programs():
    """Drop JAX's compiled programs after each test module: every CPU executable holds memory
    mappings, and a whole suite's worth of them can exhaust the process's mapping limit."""
    yield
    jax.clear_caches()
