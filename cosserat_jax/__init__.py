"""cosserat-jax: nonlinear elastic rods as connected Cosserat points (Rubin 2001), in JAX.

Float64: importing this package enables JAX's 64-bit mode (``jax_enable_x64``), because
every result of this library is meant to be float64 and JAX defaults to float32.  This
is a process-wide JAX setting; it is documented in the README and checked by the tests.
Set the environment variable ``COSSERAT_JAX_NO_X64=1`` before import to opt out; the
entry points then raise instead of computing silently in float32.

Compile time: importing also adds an XLA:CPU flag that compiles this library's programs
about a third faster (`_xla_flags`; jaxlib 0.10 only; ``COSSERAT_JAX_XLA_DEFAULTS=1`` keeps
XLA's defaults).
"""

import os as _os

import jax as _jax

if _os.environ.get("COSSERAT_JAX_NO_X64", "") not in ("1", "true", "True"):
    _jax.config.update("jax_enable_x64", True)

from ._xla_flags import apply_fast_compile_flags as _apply_fast_compile_flags

_apply_fast_compile_flags()

from ._constants import (
    HOURGLASS_CONTROL_K,
    BEAM_FREE_FREE_K,
    INERTIA_PRESETS,
    PaperPsi,
    QuadraticPsi,
    director_inertia,
    galerkin_constants,
    paper_constants,
    torsion_function,
)
from ._energy import (
    Rod,
    element_couples,
    element_energies,
    element_energy,
    element_stress,
    internal_forces,
    make_rod,
    strain_energy,
)
from ._geometry import ElementReference, ReferenceRod, arc_rod, curved_rod, helix_rod, sampled_rod, straight_rod
from ._kinematics import Kinematics, element_directors, element_kinematics, rod_kinematics
from ._continuation import (
    LoadPath,
    Path,
    SpecialPoint,
    continue_between,
    continue_homotopy,
    continue_load,
    continue_parameter,
    path_frequencies,
    path_planar_stability,
    planar_stability,
    pseudo_arclength,
    solve_batch,
    switch_branch,
)
from ._banded import BlockTridiagonal, TangentBlocks, tangent_blocks
from ._mass import MassOperator, block_tridiagonal_solve, mass_operator
from ._material import INCOMPRESSIBLE_BULK_RATIO, AbstractMaterial, MooneyRivlin, NeoHookean, StVenantKirchhoff
from ._newton import DenseNewton
from ._section import SECTION_SHAPES, Section
from ._boundary import Boundary, moment_work, rotation_matrix
from ._elastica import ElasticaSolution, elastica, elastica_directors
from ._elliptic import elastica_exact
from ._postprocess import (
    axial_stretches,
    bending_stiffness,
    clamp_curvature,
    hourglass_indicator,
    nodal_stretches,
    section_angle,
    section_couples,
    section_moments,
    strains,
)
from ._fit import FitError, FitResult, fit, relative_mse
from ._solution import RESULTS, StaticSolution
from ._vibration import Vibration, free_matrices, natural_frequencies
from ._dynamics import (
    DYNAMICS_RESULTS,
    Damping,
    Trajectory,
    angular_momentum,
    damping_forces,
    director_velocities,
    dissipation_rate,
    dissipative_couples,
    implicit_solver,
    kinetic_energy,
    linear_momentum,
    simulate,
)
from ._padding import PAD_MULTIPLE, padded_elements
from ._static import attach_equilibrium, gravity_work, min_jacobian, solve_equilibrium, total_potential

__version__ = "0.1.0"

__all__ = [
    "HOURGLASS_CONTROL_K",
    "DYNAMICS_RESULTS",
    "Damping",
    "Trajectory",
    "angular_momentum",
    "damping_forces",
    "director_velocities",
    "dissipation_rate",
    "dissipative_couples",
    "implicit_solver",
    "kinetic_energy",
    "linear_momentum",
    "simulate",
    "FitError",
    "FitResult",
    "Vibration",
    "fit",
    "free_matrices",
    "natural_frequencies",
    "relative_mse",
    "Boundary",
    "moment_work",
    "ElasticaSolution",
    "RESULTS",
    "StaticSolution",
    "axial_stretches",
    "bending_stiffness",
    "clamp_curvature",
    "elastica",
    "elastica_directors",
    "elastica_exact",
    "gravity_work",
    "hourglass_indicator",
    "min_jacobian",
    "nodal_stretches",
    "rotation_matrix",
    "section_angle",
    "section_couples",
    "section_moments",
    "attach_equilibrium",
    "solve_equilibrium",
    "padded_elements",
    "PAD_MULTIPLE",
    "strains",
    "total_potential",
    "AbstractMaterial",
    "INCOMPRESSIBLE_BULK_RATIO",
    "SECTION_SHAPES",
    "Section",
    "BEAM_FREE_FREE_K",
    "ElementReference",
    "INERTIA_PRESETS",
    "Kinematics",
    "MassOperator",
    "MooneyRivlin",
    "NeoHookean",
    "PaperPsi",
    "QuadraticPsi",
    "ReferenceRod",
    "Rod",
    "StVenantKirchhoff",
    "arc_rod",
    "block_tridiagonal_solve",
    "BlockTridiagonal",
    "DenseNewton",
    "LoadPath",
    "Path",
    "SpecialPoint",
    "continue_between",
    "continue_homotopy",
    "continue_load",
    "continue_parameter",
    "path_frequencies",
    "path_planar_stability",
    "planar_stability",
    "pseudo_arclength",
    "solve_batch",
    "switch_branch",
    "TangentBlocks",
    "tangent_blocks",
    "curved_rod",
    "director_inertia",
    "element_couples",
    "element_directors",
    "element_energies",
    "element_energy",
    "element_kinematics",
    "element_stress",
    "galerkin_constants",
    "helix_rod",
    "internal_forces",
    "make_rod",
    "mass_operator",
    "paper_constants",
    "rod_kinematics",
    "sampled_rod",
    "straight_rod",
    "strain_energy",
    "torsion_function",
]
