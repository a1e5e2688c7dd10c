"""The result codes of `simulate`: diffrax's, plus why a run was stopped.

Apart from `_solution` (the other result codes) so that importing the package does not
import diffrax: the dynamics layer, which needs it, is imported on first use.
"""

import diffrax


class DYNAMICS_RESULTS(diffrax.RESULTS):  # pyright: ignore
    """Result codes of `simulate` (diffrax's, plus why a run was stopped)."""

    element_inverted = (
        "An element's J or det(Fbar) fell to `jacobian_floor` (the rod is inverting, J <= 0)."
    )
    nonfinite_state = "The state became non-finite (the integration blew up)."
    newton_failed = (
        "The Newton iteration of an implicit step did not converge, even at the smallest step "
        "(dt0 halved down to NewtonStepHalving.min_fraction)."
    )
