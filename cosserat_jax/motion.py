"""Vibration, the released cantilever and the thrown rod: `cosserat_jax.paper` under its
earlier module name (kept for one release)."""

from .paper._motion import *  # noqa: F401,F403
