import os

# Keep test runs reproducible on the 2-core CI machines.
os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false")

import cosserat_jax  # noqa: E402,F401  (enables float64)
import jax  # noqa: E402

assert jax.config.jax_enable_x64, "cosserat_jax must enable float64 on import"
