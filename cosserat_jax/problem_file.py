"""Problem files: `cosserat_jax.io` under its earlier module name (kept for one release)."""

from .io._problem_file import *  # noqa: F401,F403
