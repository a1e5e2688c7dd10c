import os

# Keep test runs reproducible on the 2-core CI machines.
os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false")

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
