"""The 3-d checks (greenhill, the helical spring): `cosserat_jax.paper` under its earlier
module name (kept for one release)."""

from .paper._spatial import (
    GREENHILL_CLAMPED as GREENHILL_CLAMPED,
    HelicalSpring as HelicalSpring,
    TwistedRod as TwistedRod,
    critical_twist as critical_twist,
    helical_spring as helical_spring,
    helical_spring_compliance as helical_spring_compliance,
    lateral_deflection as lateral_deflection,
    section_stiffnesses as section_stiffnesses,
    spring_response as spring_response,
    spring_stiffness_ratio as spring_stiffness_ratio,
    twisted_postbuckling as twisted_postbuckling,
    twisted_rod as twisted_rod,
)
from ._model.paper_values import HOURGLASS_CONTROL_K as HOURGLASS_CONTROL_K  # noqa: E402
