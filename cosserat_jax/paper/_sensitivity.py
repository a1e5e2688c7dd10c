"""Sensitivities of the cantilever (CLI ``sensitivity``): derivatives of its tip and clamp
curvature with respect to the load and the model's constants, through the implicit
adjoint of `solve_equilibrium`."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._model.geometry import straight_rod
from .._model.material import MooneyRivlin
from .._model.paper_values import PAPER_K, PAPER_LENGTH, PAPER_MU, PAPER_NU, PAPER_SLENDERNESS
from .._model.psi import PaperPsi
from .._model.rod import make_rod
from .._postprocess import clamp_curvature
from .._solver.load_stepping import LoadStepping
from .._static import solve_equilibrium
from ._rod import cantilever_boundary

SENSITIVITY_PARAMETERS = ("load", "k", "k1", "k3", "mu", "nu", "height")
"""The parameters `cantilever_sensitivity` differentiates with respect to."""


def cantilever_observables(params, *, n_elements=8, angle_deg=90.0, length=PAPER_LENGTH, load_steps=10):
    """Tip position and ``kappa(0)`` of the cantilever as a differentiable function of
    ``params`` (a dict with the keys of `SENSITIVITY_PARAMETERS`).

    ``load`` is ``P/(mu* A)``; ``k`` the hour-glass constant (121); ``k1``, ``k3`` are
    *increments* [Pa] added to the constants (100), (116) of every element (so the
    derivative is per unit of the constant); ``mu`` [Pa], ``nu``, ``height`` [m] (square
    section) rebuild the rod and its constants.  The force is ``P = load * mu * H^2``.

    Returns:
        ``(tip (3,), kappa0, converged)``.
    """
    H = params["height"]
    ref = straight_rod(n_elements, length, H, H)
    rod = make_rod(ref, MooneyRivlin(params["mu"], params["nu"]), k=params["k"])
    k = rod.psi.k.at[:, 0].add(params["k1"]).at[:, 2].add(params["k3"])
    rod = eqx.tree_at(lambda r: r.psi, rod, PaperPsi(k))
    force = params["load"] * params["mu"] * H * H
    b = cantilever_boundary(ref, 1.0, angle_deg)
    sol = solve_equilibrium(rod, b, load=force, stepping=LoadStepping(steps=load_steps), check=None, throw=False)
    return sol.X[-1, 0], clamp_curvature(rod, sol.X), sol.converged


def cantilever_sensitivity(n_elements=8, load=0.001, angle_deg=90.0, wrt=SENSITIVITY_PARAMETERS,
                           *, slenderness=PAPER_SLENDERNESS, k=PAPER_K, mu=PAPER_MU, nu=PAPER_NU):
    """Derivatives of the tip position and ``kappa(0)`` by implicit differentiation.

    ``load`` and ``k`` as the `cantilever` command takes them; for ``mu``, ``nu``,
    ``height`` the tip force in newtons is held fixed.  Returns a JSON-ready dict
    ``{"tip", "kappa0", "converged", "d_tip": {name: [3]}, "d_kappa0": {name: value}}``.
    """
    unknown = [w for w in wrt if w not in SENSITIVITY_PARAMETERS]
    if unknown:
        raise ValueError(f"--wrt: unknown parameter(s) {unknown}; allowed {list(SENSITIVITY_PARAMETERS)}")
    H = PAPER_LENGTH / slenderness
    p0 = {"load": jnp.asarray(float(load)), "k": jnp.asarray(float(k)), "k1": jnp.asarray(0.0),
          "k3": jnp.asarray(0.0), "mu": jnp.asarray(float(mu)), "nu": jnp.asarray(float(nu)),
          "height": jnp.asarray(H)}
    P = float(load) * float(mu) * H * H

    def obs(p):
        force_scale = p["load"] / float(load)
        q = dict(p)
        # rewrite load so that force = (P * force_scale) regardless of mu, height
        q["load"] = P * force_scale / (p["mu"] * p["height"] ** 2)
        tip, k0, ok = cantilever_observables(q, n_elements=n_elements, angle_deg=angle_deg)
        return jnp.concatenate([tip, k0[None]]), ok

    (val, ok) = obs(p0)
    # forward mode over the requested parameters only (one tangent each)
    sub = {name: p0[name] for name in wrt}
    jac = jax.jacfwd(lambda q: obs({**p0, **q})[0])(sub)
    out = {"tip": [float(v) for v in val[:3]], "kappa0": float(val[3]), "converged": bool(ok),
           "d_tip": {}, "d_kappa0": {}}
    for name in wrt:
        d = np.asarray(jac[name])
        out["d_tip"][name] = [float(v) for v in d[:3]]
        out["d_kappa0"][name] = float(d[3])
    return out
