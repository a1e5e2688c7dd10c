"""The cosseratbench adapter: `cosserat_jax.contrib.cosseratbench` under its earlier module
name (kept for one release)."""

from .contrib.cosseratbench._adapter import *  # noqa: F401,F403
