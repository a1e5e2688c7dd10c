"""Static equilibrium: the scaled residual of a rod under its boundary, and the solve."""

from .scaling import (
    Scales as Scales,
    default_scales as default_scales,
    masked_residual as masked_residual,
    residual as residual,
    tangent as tangent,
    to_state as to_state,
    to_unknowns as to_unknowns,
)
from .hessian import requires_dense_tangent as requires_dense_tangent, residual_blocks as residual_blocks
from .hessian import residual_blocks_coupled as residual_blocks_coupled
from .spectrum import tangent_blocks_at as tangent_blocks_at, tangent_spectrum as tangent_spectrum
from .solve import (
    EIGEN_THRESHOLD as EIGEN_THRESHOLD,
    N_EIGEN as N_EIGEN,
    STRUCTURED_THRESHOLD as STRUCTURED_THRESHOLD,
    attach_equilibrium as attach_equilibrium,
    choose_solver as choose_solver,
    default_solver as default_solver,
    frictional_path as frictional_path,
    solve_equilibrium as solve_equilibrium,
    solve_load_history as solve_load_history,
)
