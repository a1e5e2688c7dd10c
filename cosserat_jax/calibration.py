"""The worked fitting cases: `cosserat_jax.paper` under its earlier
module name (kept for one release)."""

from .paper._calibration import (
    COARSE_LOADS as COARSE_LOADS,
    FitReport as FitReport,
    TRUE_CONSTANTS as TRUE_CONSTANTS,
    calibrate_coarse as calibrate_coarse,
    coarse_tip_error as coarse_tip_error,
    constants_observable as constants_observable,
    fit_torsion_k3 as fit_torsion_k3,
    fit_y44 as fit_y44,
    gauss_newton as gauss_newton,
    recover_constants as recover_constants,
    saint_venant_torsion_constant as saint_venant_torsion_constant,
    torsional_stiffness as torsional_stiffness,
)
from ._model.paper_values import BEAM_FREE_FREE_K as BEAM_FREE_FREE_K  # noqa: E402
