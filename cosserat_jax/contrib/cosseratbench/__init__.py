"""cosserat-jax as a solver of the cosseratbench suite (optional extra ``cosserat-jax[bench]``);
see `_adapter` for how the suite's scenarios map onto the model."""

from ._adapter import (
    PATH_POINTS as PATH_POINTS,
    STABILITY_FRACTION as STABILITY_FRACTION,
    CosseratJaxSolver as CosseratJaxSolver,
    critical_drive as critical_drive,
    element_d1 as element_d1,
    highest_frequency as highest_frequency,
    nodal_frames as nodal_frames,
)
