"""The 3-D checks (Greenhill, the helical spring): `cosserat_jax.paper` under its earlier
module name (kept for one release)."""

from .paper._spatial import *  # noqa: F401,F403
from ._model.paper_values import HOURGLASS_CONTROL_K as HOURGLASS_CONTROL_K  # noqa: F401
