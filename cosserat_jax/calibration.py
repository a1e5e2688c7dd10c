"""The worked fitting cases: `cosserat_jax.paper` under its earlier module name (kept for one
release)."""

from .paper._calibration import *  # noqa: F401,F403
from ._model.paper_values import BEAM_FREE_FREE_K as BEAM_FREE_FREE_K  # noqa: F401
