"""Problem files: `cosserat_jax.io` under its earlier module name (kept for one release)."""

from .io._problem_file import (
    ENDS as ENDS,
    Problem as Problem,
    ProblemFileError as ProblemFileError,
    load_problem as load_problem,
    parse_problem as parse_problem,
    solve_problem as solve_problem,
)
