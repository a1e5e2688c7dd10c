"""Input and output: declarative problem files (JSON) and deformed shapes to files (NumPy
``.npz``, VTK PolyData ``.vtp`` for ParaView)."""

from ._export import save_npz as save_npz, save_vtp as save_vtp, section_corners as section_corners
from ._problem_file import (
    ENDS as ENDS,
    Problem as Problem,
    ProblemFileError as ProblemFileError,
    load_problem as load_problem,
    parse_problem as parse_problem,
    simulate_problem as simulate_problem,
    solve_problem as solve_problem,
)
