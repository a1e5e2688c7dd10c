"""Continuation of a rod's equilibria (the arclength engine itself is `_solver.arclength`)."""

from .rod import (
    HOMOTOPY_CONTINUATION as HOMOTOPY_CONTINUATION,
    ROD_CONTINUATION as ROD_CONTINUATION,
    LoadPath as LoadPath,
    continue_between as continue_between,
    continue_homotopy as continue_homotopy,
    continue_load as continue_load,
    continue_parameter as continue_parameter,
    switch_branch as switch_branch,
)
