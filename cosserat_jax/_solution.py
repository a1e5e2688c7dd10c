"""Result codes and the static solution (failure as data, as in optimistix/lineax).

The convention of every result type of the library (`StaticSolution`, `Path`, `LoadPath`,
`Trajectory`, `FitResult`, the paper problems' results): an `eqx.Module` with a ``result``
field -- an item of one of the enumerations below, whose messages are the human-readable
reasons -- and a ``reason`` property (``""`` on success); the ones the CLI prints have a
``to_json()`` that returns plain Python values.  A batched result's messages:
`result_messages`.
"""

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jaxtyping import Array, Bool, Float, Int


class RESULTS(optx.RESULTS):  # pyright: ignore
    """Result codes; ``RESULTS[code]`` is the human-readable reason."""

    successful = ""
    load_step_failed = (
        "Newton's method did not converge even with the smallest allowed load increment."
    )
    not_adaptive = "Newton's method did not converge and adaptive load stepping is disabled."
    max_load_steps = "The maximum number of load increments was reached before the target load."
    nonpositive_jacobian = "Every trial state had an element with J <= 0 or det(Fbar) <= 0."
    singular_tangent = (
        "The tangent stiffness is singular at the solution: the state is not determined "
        "(zero-energy modes, e.g. hour-glass modes with k = 0); see `null_modes`."
    )
    limit_point = "A limit point (fold) of the load path was met before the target load."
    nonfinite_state = "The solver produced a non-finite state."
    search_failed = "The scalar search around the equilibrium solves did not converge."
    neighbour_overflow = (
        "The contact broad phase overflowed: more element pairs may touch than Contact.neighbours "
        "per element holds, so some may have been missed; raise Contact.neighbours."
    )
    coupling_overflow = (
        "More element pairs are inside d_hat than the Contact.coupled_pairs nearest ones in the block "
        "tangent, so its eigen-check misses the others' stiffness (the equilibrium itself is exact); "
        "raise Contact.coupled_pairs, or give check=None."
    )


class StaticSolution(eqx.Module):
    """An equilibrium (or the last accepted state of a failed load path).

    Attributes:
        X: nodal directors (N+1, 3, 3) at `load_factor`.
        load_factor: load factor reached (equals the target when `converged`).
        target: the requested load factor.
        converged: True only when the target was reached with a converged Newton
            solve and a non-singular tangent.
        result: a `RESULTS` code; ``RESULTS[sol.result]`` (or `reason`) explains it.
        iterations: total Newton iterations over all load increments.
        load_steps: accepted load increments.
        residual: max-norm of the scaled residual at `X` (dimensionless, see `scales`).
        min_jacobian: smallest element ``J`` at `X`.
        min_eigenvalues: the lowest (algebraic, ascending) eigenvalues of the scaled
            tangent on the free dofs (NaN when not computed); all > 0 means stable.
        null_modes: eigenvectors of `min_eigenvalues` as (k, N+1, 3, 3) displacements.
        tangent_scale: largest ``|eigenvalue|`` of the scaled tangent (NaN when not
            computed), the scale of `singular_tol` and of `zero_modes`.
        negative_eigenvalues: the number of negative eigenvalues of the tangent on the free
            dofs (its inertia; -1 when not computed): 0 for a stable equilibrium.
    """

    X: Float[Array, "nodes 3 3"]
    load_factor: Float[Array, ""]
    target: Float[Array, ""]
    converged: Bool[Array, ""]
    result: RESULTS
    iterations: Int[Array, ""]
    load_steps: Int[Array, ""]
    residual: Float[Array, ""]
    min_jacobian: Float[Array, ""]
    min_eigenvalues: Float[Array, " k"]
    null_modes: Float[Array, "k nodes 3 3"]
    tangent_scale: Float[Array, ""]
    negative_eigenvalues: Int[Array, ""]

    @property
    def stable(self):
        """Positive-definite tangent on the free dofs (dead loads: minimum of the potential)."""
        return self.min_eigenvalues[0] > 0

    def zero_modes(self, rtol=1e-14):
        """Mask (k,) of the `min_eigenvalues` that vanish to round-off,
        ``|w| <= rtol * tangent_scale``.

        A symmetric eigensolver's eigenvalues carry errors of order ``eps max|w|`` (bounded
        by ``n eps max|w|``); the default ``1e-14`` is ~50 eps.  The k = 0 hour-glass modes
        of Fig. 7 come out at ~7e-18 relative, the next eigenvalue at 5e-13.
        """
        return jnp.abs(self.min_eigenvalues) <= rtol * self.tangent_scale

    @property
    def reason(self) -> str:
        """Why the solve ended (empty when successful); concrete results only."""
        return RESULTS[self.result]


class CONTINUATION_RESULTS(optx.RESULTS):  # pyright: ignore
    """Result codes of `pseudo_arclength` and the continuations built on it."""

    successful = ""
    stopped_at_fold = "Stopped at the first fold (stop_at_first_fold)."
    corrector_failed = "The corrector failed with the smallest arclength step ds_min."
    turns_too_sharply = "The path turns too sharply to follow with the smallest arclength step ds_min."
    landing_failed = "The path could not be landed on lam_stop."
    max_points = "The maximum number of path points was reached before lam_stop."
    infeasible_step = (
        "Every step down to ds_min left the feasible set: the straight move from the last point "
        "to the corrected one would bring a contact gap to zero (conservative advancement)."
    )


class FIT_RESULTS(optx.RESULTS):  # pyright: ignore
    """Result codes of `fit` (its ``message`` adds the iteration and the load cases)."""

    successful = ""
    loss_below_tol = "The loss fell below tol."
    step_vanished = "The step vanished (no decrease along the search direction)."
    max_iterations = "The maximum number of iterations was reached."
    equilibrium_failed = "An equilibrium of the observable did not converge."
    diverged = "The loss became non-finite or grew past divergence times its best value."


def reason_of(result) -> str:
    """The message of a concrete (unbatched) result item."""
    return result._enumeration[result]


def result_messages(result) -> list:
    """The messages of a batched result item (e.g. ``solve_batch(...).result``), one per
    case ("" for success)."""
    values = np.atleast_1d(np.asarray(result._value))
    return [result._enumeration._index_to_message[int(v)] for v in values]
