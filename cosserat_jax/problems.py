"""The paper's problems: `cosserat_jax.paper` under its earlier module name (kept for one release)."""

from ._solution import RESULTS  # noqa: F401,E402
from .paper import *  # noqa: F401,F403
from .paper import mean_element_jacobian as rod_kinematics_J  # noqa: F401  (its earlier name)
