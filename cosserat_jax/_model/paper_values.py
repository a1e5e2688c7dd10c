"""The numbers of the paper (and the two of ours that stand beside them), in one place.

Every default that reproduces Rubin (2001) is taken from here, so that a literal such as the
hour-glass constant ``k = 0.001`` is written once.
"""

PAPER_K = 0.001
"""The hour-glass constant ``k`` of (121) as the paper's examples use it (161)."""
PAPER_MU = 1.0e10
"""The shear modulus ``mu*`` [Pa] of the paper's examples (89)."""
PAPER_NU = 0.25
"""Poisson's ratio ``nu*`` of the paper's examples (89)."""
PAPER_LENGTH = 1.0
"""The length ``L0`` [m] of the cantilever of Section 10 (162)."""
PAPER_HEIGHT = 0.1
"""The section height ``H = W`` [m] of the cantilever of Section 10 (162)."""
PAPER_SLENDERNESS = 10.0
"""``L0 / H`` of the cantilever of Section 10 (162)."""
DEFAULT_DENSITY = 7800.0
"""The density ``rho_0*`` [kg/m^3] used where the paper gives none (reported with every
result that depends on it, NOTES)."""
HOURGLASS_CONTROL_K = 0.1
"""Our hour-glass control option (docs/hourglass.md): ``k`` of (121) raised to 0.1.
benchmarks/hourglass_study.py measured that it removes the spurious loss of stability on
branch I of the Section 10 cantilever while the responses of Figs. 3-5, the Timoshenko
small-load limit and the thin-rod (elastica) limit change by less than 2e-7 relative."""
BEAM_FREE_FREE_K = 4.730040744862704
"""The smallest positive root of ``cos K cosh K = 1`` (133), to double precision."""
