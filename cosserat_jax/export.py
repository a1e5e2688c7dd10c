"""Shapes to files: `cosserat_jax.io` under its earlier module name (kept for one release)."""

from .io._export import *  # noqa: F401,F403
