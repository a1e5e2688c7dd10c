"""The elastica cantilever of Appendix E: by shooting (diffrax + optimistix, differentiable)
and in closed form (elliptic integrals in NumPy, the oracle and the figures' curves)."""

from .closed_form import (
    BeyondRange as BeyondRange,
    branch_curves as branch_curves,
    centreline as centreline,
    curve_position as curve_position,
    elastica_exact as elastica_exact,
    mode_solutions as mode_solutions,
)
from .shooting import (
    ElasticaSolution as ElasticaSolution,
    elastica as elastica,
    elastica_directors as elastica_directors,
    elastica_roots as elastica_roots,
    end_moment_residual as end_moment_residual,
)
