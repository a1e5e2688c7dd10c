"""cosserat-jax: nonlinear elastic rods as connected Cosserat points (Rubin 2001), in JAX.

Float64: importing this package enables JAX's 64-bit mode (``jax_enable_x64``), because
every result of this library is meant to be float64 and JAX defaults to float32.  This
is a process-wide JAX setting; it is documented in docs/concepts.md and checked by the tests.
Set the environment variable ``COSSERAT_JAX_NO_X64=1`` before import to opt out; the
entry points then raise instead of computing silently in float32.

Compile time: importing also adds an XLA:CPU flag that compiles this library's programs
about a third faster (`_config`; jaxlib 0.10 only; ``COSSERAT_JAX_XLA_DEFAULTS=1`` keeps
XLA's defaults).

The public names below are grouped by layer (docs/design.md); the paper's problems are in
`cosserat_jax.paper`, problem files and export in `cosserat_jax.io`, the figures in
`cosserat_jax.figures`.
"""

import importlib
from typing import TYPE_CHECKING

from . import _config

_config.configure()

# ---------------------------------------------------------------- the model
from ._model.energy import (
    element_couples as element_couples,
    element_energies as element_energies,
    element_energy as element_energy,
    element_stress as element_stress,
    internal_forces as internal_forces,
    strain_energy as strain_energy,
)
from ._model.geometry import (
    ElementReference as ElementReference,
    ReferenceRod as ReferenceRod,
    arc_rod as arc_rod,
    curved_rod as curved_rod,
    helix_rod as helix_rod,
    sampled_rod as sampled_rod,
    straight_rod as straight_rod,
)
from ._model.inertia import INERTIA_PRESETS as INERTIA_PRESETS, director_inertia as director_inertia
from ._model.kinematics import (
    Kinematics as Kinematics,
    director_velocities as director_velocities,
    element_directors as element_directors,
    element_kinematics as element_kinematics,
    rod_kinematics as rod_kinematics,
)
from ._model.material import (
    INCOMPRESSIBLE_BULK_RATIO as INCOMPRESSIBLE_BULK_RATIO,
    AbstractMaterial as AbstractMaterial,
    AbstractShearPoissonMaterial as AbstractShearPoissonMaterial,
    ElementMaterials as ElementMaterials,
    MooneyRivlin as MooneyRivlin,
    NeoHookean as NeoHookean,
    StVenantKirchhoff as StVenantKirchhoff,
)
from ._model.paper_values import (
    BEAM_FREE_FREE_K as BEAM_FREE_FREE_K,
    HOURGLASS_CONTROL_K as HOURGLASS_CONTROL_K,
    PAPER_K as PAPER_K,
)
from ._model.psi import (
    AbstractPsi as AbstractPsi,
    PaperPsi as PaperPsi,
    QuadraticPsi as QuadraticPsi,
    galerkin_constants as galerkin_constants,
    paper_constants as paper_constants,
)
from ._model.rod import Rod as Rod, make_rod as make_rod
from ._model.section import SECTION_SHAPES as SECTION_SHAPES, Section as Section, torsion_function as torsion_function

# ---------------------------------------------------------------- boundary, potential, mass, damping, post-processing
from ._boundary import Boundary as Boundary, moment_work as moment_work, rotation_matrix as rotation_matrix
from ._contact import (
    Contact as Contact,
    ContactReport as ContactReport,
    Cylinder as Cylinder,
    FrictionLag as FrictionLag,
    Plane as Plane,
    Sphere as Sphere,
    contact_energy as contact_energy,
    contact_report as contact_report,
    friction_forces as friction_forces,
    friction_lag as friction_lag,
    coupling_overflow as coupling_overflow,
    neighbour_overflow as neighbour_overflow,
)
from ._model.contact import barrier as barrier, contact_radius as contact_radius, sweep_and_prune as sweep_and_prune
from ._system import Joint as Joint, RodSystem as RodSystem, join_rods as join_rods
from ._damping import (
    Damping as Damping,
    Rayleigh as Rayleigh,
    damping_forces as damping_forces,
    dissipation_rate as dissipation_rate,
    dissipative_couples as dissipative_couples,
    rayleigh_forces as rayleigh_forces,
)
from ._mass import MassOperator as MassOperator, mass_operator as mass_operator
from ._misc.buckets import PAD_MULTIPLE as PAD_MULTIPLE, padded_elements as padded_elements
from ._misc.linalg import block_tridiagonal_solve as block_tridiagonal_solve
from ._postprocess import (
    axial_stretches as axial_stretches,
    bending_stiffness as bending_stiffness,
    clamp_curvature as clamp_curvature,
    hourglass_indicator as hourglass_indicator,
    nodal_stretches as nodal_stretches,
    section_angle as section_angle,
    section_couples as section_couples,
    end_reactions as end_reactions,
    nodal_reactions as nodal_reactions,
    section_forces as section_forces,
    section_moments as section_moments,
    self_contact as self_contact,
    strains as strains,
)
from ._potential import gravity_work as gravity_work, min_jacobian as min_jacobian, total_potential as total_potential
from ._solution import (
    CONTINUATION_RESULTS as CONTINUATION_RESULTS,
    FIT_RESULTS as FIT_RESULTS,
    RESULTS as RESULTS,
    StaticSolution as StaticSolution,
    result_messages as result_messages,
)

# ---------------------------------------------------------------- solvers
from ._solver.arclength import (
    Path as Path,
    PseudoArclength as PseudoArclength,
    SpecialPoint as SpecialPoint,
    pseudo_arclength as pseudo_arclength,
)
from ._solver.block_tridiagonal import (
    BlockTridiagonal as BlockTridiagonal,
    TangentBlocks as TangentBlocks,
    tangent_blocks as tangent_blocks,
)
from ._solver.load_stepping import DirectSolve as DirectSolve, LoadStepping as LoadStepping
from ._solver.newton import BlockNewton as BlockNewton, DenseNewton as DenseNewton
from ._solver.spectrum import Spectrum as Spectrum, lowest_eigenpairs as lowest_eigenpairs
from ._solver.tangent_check import TangentCheck as TangentCheck

# ---------------------------------------------------------------- statics, vibration, elastica (dynamics: at the end)
from ._elastica import (
    ElasticaSolution as ElasticaSolution,
    elastica as elastica,
    elastica_directors as elastica_directors,
    elastica_exact as elastica_exact,
)
from ._static import (
    attach_equilibrium as attach_equilibrium,
    solve_equilibrium as solve_equilibrium,
    solve_load_history as solve_load_history,
    tangent_blocks_at as tangent_blocks_at,
    tangent_spectrum as tangent_spectrum,
)
from ._vibration import Vibration as Vibration, free_matrices as free_matrices, natural_frequencies as natural_frequencies

# ---------------------------------------------------------------- continuation, batches, stability (fitting: at the end)
from ._batch import solve_batch as solve_batch
from ._config import initialize_distributed as initialize_distributed
from ._continuation import (
    LoadPath as LoadPath,
    continue_between as continue_between,
    continue_homotopy as continue_homotopy,
    continue_load as continue_load,
    continue_parameter as continue_parameter,
    switch_branch as switch_branch,
)
from ._stability import (
    path_frequencies as path_frequencies,
    path_planar_stability as path_planar_stability,
    planar_stability as planar_stability,
)

# ---------------------------------------------------------------- imported on first use
# Dynamics (diffrax) and fitting (optax) load their packages, ~0.3 s of a 2.6 s import that
# statics, continuation and the paper's statics never need: these names import their
# module when first read (PEP 562), and are public like the rest.  The imports below are
# for readers of the source (type checkers, the API docs' griffe) only.
if TYPE_CHECKING:
    from ._dynamics import (
        METHODS as METHODS,
        ClampedMotion as ClampedMotion,
        EnergyMomentum as EnergyMomentum,
        GeneralizedAlpha as GeneralizedAlpha,
        MechanicalTerm as MechanicalTerm,
        NewtonStepHalving as NewtonStepHalving,
        PiecewiseLinear as PiecewiseLinear,
        Trajectory as Trajectory,
        TripleJump as TripleJump,
        angular_momentum as angular_momentum,
        discrete_gradient as discrete_gradient,
        implicit_solver as implicit_solver,
        kinetic_energy as kinetic_energy,
        linear_momentum as linear_momentum,
        simulate as simulate,
        solver_named as solver_named,
    )
    from ._dynamics.results import DYNAMICS_RESULTS as DYNAMICS_RESULTS
    from ._fit import FitError as FitError, FitResult as FitResult, fit as fit, relative_mse as relative_mse

_LAZY = {
    "METHODS": "._dynamics",
    "EnergyMomentum": "._dynamics",
    "GeneralizedAlpha": "._dynamics",
    "MechanicalTerm": "._dynamics",
    "NewtonStepHalving": "._dynamics",
    "ClampedMotion": "._dynamics",
    "PiecewiseLinear": "._dynamics",
    "Trajectory": "._dynamics",
    "TripleJump": "._dynamics",
    "discrete_gradient": "._dynamics",
    "solver_named": "._dynamics",
    "angular_momentum": "._dynamics",
    "implicit_solver": "._dynamics",
    "kinetic_energy": "._dynamics",
    "linear_momentum": "._dynamics",
    "simulate": "._dynamics",
    "DYNAMICS_RESULTS": "._dynamics.results",
    "FitError": "._fit",
    "FitResult": "._fit",
    "fit": "._fit",
    "relative_mse": "._fit",
}


def __getattr__(name):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'cosserat_jax' has no attribute {name!r}")
    value = getattr(importlib.import_module(module, __name__), name)
    globals()[name] = value  # later reads skip this function
    return value


def __dir__():
    return sorted(set(globals()) | set(_LAZY))


__version__ = "0.1.0"

__all__ = sorted({name for name in dir() if not name.startswith("_") and name not in ("annotations", "TYPE_CHECKING", "importlib")}
                 | set(_LAZY))
