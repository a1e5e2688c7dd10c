"""Dynamics: the equations of motion (147)-(148) (`problem`), the implicit integrators
(`implicit`) and `simulate` through diffrax (`simulation`)."""

from .implicit import (
    AbstractMechanicalSolver as AbstractMechanicalSolver,
    EnergyMomentum as EnergyMomentum,
    GeneralizedAlpha as GeneralizedAlpha,
    MechanicalTerm as MechanicalTerm,
    NewtonStepHalving as NewtonStepHalving,
    TripleJump as TripleJump,
    discrete_gradient as discrete_gradient,
)
from .problem import (
    _acceleration as _acceleration,
    _as_history as _as_history,
    _Constant as _Constant,
    _local_mass_factor as _local_mass_factor,
    _mass_structure_is_scalar as _mass_structure_is_scalar,
    _Problem as _Problem,
    ClampedMotion as ClampedMotion,
    PiecewiseLinear as PiecewiseLinear,
    angular_momentum as angular_momentum,
    kinetic_energy as kinetic_energy,
    linear_momentum as linear_momentum,
)
from .simulation import (
    METHODS as METHODS,
    Trajectory as Trajectory,
    default_dynamics_solver as default_dynamics_solver,
    implicit_solver as implicit_solver,
    simulate as simulate,
    solver_named as solver_named,
)
