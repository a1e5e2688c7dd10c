"""The paper's problems (Rubin 2001, Sections 8 and 10), each a function of its parameters,
and the worked dynamic, 3-D and fitting cases built on them.

Defaults follow Eqs. (89), (161), (162): ``L0 = 1 m``, ``H = W = 0.1 m``, ``mu* = 10 GPa``,
``nu* = 0.25``, ``k = 0.001``; the density (not given by the paper) is 7800 kg/m^3.
"""

from ._branches import (
    FIG9_LOADS as FIG9_LOADS,
    branch_segment as branch_segment,
    cosserat_curled_branch as cosserat_curled_branch,
    curled_by_moment as curled_by_moment,
    curled_in_contact as curled_in_contact,
    curled_sides as curled_sides,
    elastica_branches as elastica_branches,
    fig9_states as fig9_states,
    in_contact_state as in_contact_state,
    resample as resample,
    solve_on_segment as solve_on_segment,
)
from ._buckling import (
    buckling as buckling,
    compressed_elastica_kappa0 as compressed_elastica_kappa0,
    critical_load_ratio as critical_load_ratio,
    euler_load as euler_load,
)
from ._calibration import (
    COARSE_LOADS as COARSE_LOADS,
    TRUE_CONSTANTS as TRUE_CONSTANTS,
    FitReport as FitReport,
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
from ._cantilever import (
    CantileverResult as CantileverResult,
    branch_one as branch_one,
    cantilever as cantilever,
    cantilever_sweep as cantilever_sweep,
    continue_with_stability as continue_with_stability,
    fold_estimate as fold_estimate,
)
from ._motion import (
    CLAMPED_FREE_ROOTS as CLAMPED_FREE_ROOTS,
    FREE_FREE_ROOTS as FREE_FREE_ROOTS,
    KINDS as KINDS,
    ReleaseResult as ReleaseResult,
    beam_root as beam_root,
    bernoulli_euler_hz as bernoulli_euler_hz,
    mode_kind as mode_kind,
    released_cantilever as released_cantilever,
    rigid_velocity as rigid_velocity,
    signal_frequency as signal_frequency,
    support_boundary as support_boundary,
    thrown_rod as thrown_rod,
    vibration as vibration,
)
from ._ring_torsion import (
    RingTorsionResult as RingTorsionResult,
    mean_element_jacobian as mean_element_jacobian,
    ring_chain as ring_chain,
    ring_element as ring_element,
    torsion_chain as torsion_chain,
    torsion_element as torsion_element,
)
from ._rod import (
    DEFAULT_DENSITY as DEFAULT_DENSITY,
    HOURGLASS_CONTROL_K as HOURGLASS_CONTROL_K,
    PAPER_K as PAPER_K,
    PAPER_LENGTH as PAPER_LENGTH,
    PAPER_MU as PAPER_MU,
    PAPER_NU as PAPER_NU,
    PAPER_SLENDERNESS as PAPER_SLENDERNESS,
    cantilever_boundary as cantilever_boundary,
    clamp_curvature_of as clamp_curvature_of,
    elastica_start as elastica_start,
    load_unit as load_unit,
    on_bucket as on_bucket,
    paper_rod as paper_rod,
)
from ._sensitivity import (
    SENSITIVITY_PARAMETERS as SENSITIVITY_PARAMETERS,
    cantilever_observables as cantilever_observables,
    cantilever_sensitivity as cantilever_sensitivity,
)
from ._spatial import (
    GREENHILL_CLAMPED as GREENHILL_CLAMPED,
    HelicalSpring as HelicalSpring,
    TwistedRod as TwistedRod,
    critical_twist as critical_twist,
    end_torque as end_torque,
    helical_spring as helical_spring,
    helical_spring_compliance as helical_spring_compliance,
    lateral_deflection as lateral_deflection,
    plectoneme as plectoneme,
    section_stiffnesses as section_stiffnesses,
    spring_response as spring_response,
    spring_stiffness_ratio as spring_stiffness_ratio,
    twisted_postbuckling as twisted_postbuckling,
    twisted_rod as twisted_rod,
)
from ._tables import fig8_table as fig8_table, fig11_table as fig11_table, fig11c_table as fig11c_table
from ._uniaxial import uniaxial as uniaxial, uniaxial_stress as uniaxial_stress
