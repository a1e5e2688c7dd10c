"""Worked fitting cases (issue 6): the constants ``k_i`` by gradient descent, not by hand.

Section 8 of the paper chooses ``k1..k6`` and ``y^{44}`` by matching exact solutions; each
function here does one such calibration with `cosserat_jax.fit` (optax, gradients through
the implicit adjoint of `solve_equilibrium` or through an eigen-analysis) and returns a
JSON-ready report.

* `recover_constants`: (a) known ``k1, k3, k4`` recovered from the model's own data, with or
  without noise; with noise, the fit is checked against the Gauss-Newton estimate
  ``dp = (J^T J)^{-1} J^T (y_noisy - y_true)`` of the least-squares minimiser.
* `calibrate_coarse`: (b) per-element ``k1, k2`` of an N = 4 cantilever fitted so that its tip
  deflections match an N = 64 model over a range of loads, in and out of plane.
* `fit_y44`: (c) ``y^{44}`` so that one element has the Bernoulli-Euler bending frequency;
  recovers Eq. (134).
* `fit_torsion_k3`: (d) ``k3`` so that the rod's linear torsional stiffness is the
  Saint-Venant value ``mu* J / L``; compared with Eq. (116).
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._batch import solve_batch
from .._boundary import Boundary
from .._fit import fit
from .._misc.arrays import as_float, namespace
from .._misc.validate import check_int_at_least, check_nonnegative
from .._model.energy import strain_energy
from .._model.geometry import straight_rod
from .._model.paper_values import BEAM_FREE_FREE_K
from .._model.psi import PaperPsi
from .._model.rod import make_rod
from .._solution import FIT_RESULTS
from .._solver.load_stepping import LoadStepping
from .._static import attach_equilibrium, solve_equilibrium
from .._vibration import free_matrices
from ._rod import cantilever_boundary, paper_rod

__all__ = [
    "COARSE_LOADS",
    "FitReport",
    "TRUE_CONSTANTS",
    "calibrate_coarse",
    "coarse_tip_error",
    "constants_observable",
    "fit_torsion_k3",
    "fit_y44",
    "gauss_newton",
    "recover_constants",
    "saint_venant_torsion_constant",
    "torsional_stiffness",
]

TRUE_CONSTANTS = {"k1": 1.3, "k3": 0.8, "k4": 0.7}
"""The multipliers of the paper's ``k1, k3, k4`` that `recover_constants` recovers."""


class FitReport(eqx.Module):
    """Outcome of a worked fitting case.

    Attributes:
        fitted: the fitted parameters (floats or lists).
        expected: what the fit should give (true values, an equation's value), same keys.
        relative_error: ``|fitted / expected - 1|`` per key (max over entries).
        loss_history: the loss at every iteration.
        converged: the optimiser's verdict; message: why it stopped.
        result: the fit's `FIT_RESULTS` code (`reason` is its message).
        extra: case-specific numbers (errors before and after, data...).
    """

    fitted: dict
    expected: dict
    relative_error: dict
    loss_history: list
    converged: bool
    message: str
    result: FIT_RESULTS
    extra: dict = eqx.field(default_factory=dict)

    @property
    def reason(self) -> str:
        return FIT_RESULTS[self.result]

    def to_json(self) -> dict:
        out = {k: getattr(self, k) for k in ("fitted", "expected", "relative_error", "loss_history", "converged",
                                             "message", "extra")}
        out["reason"] = self.reason
        return out


def _tolist(tree):
    return jax.tree.map(lambda a: np.asarray(a).tolist(), tree)


def _rel(fitted, expected):
    return {k: float(np.max(np.abs(np.asarray(fitted[k]) / np.asarray(expected[k]) - 1))) for k in expected}


# ----------------------------------------------------------------------------- (a)


def _constants_case():
    ref = straight_rod(2, 1.0, 0.1, 0.1)
    base = make_rod(ref)
    e1, e2 = jnp.eye(3)[0], jnp.eye(3)[1]
    # P/(mu* A) = 3e-4 (mu* A = 1e8 N) and an end torque of 2 kN m as director couples
    b = cantilever_boundary(ref, 3e4, 90.0).load(-1, "d1", -2e3 * e2).load(-1, "d2", 2e3 * e1)
    return base, b


def constants_observable(p):
    """Tip (x, z), clamp-section stretch and end twist of the N = 2 combined-load case as a
    function of multipliers ``{"k1", "k3", "k4"}`` of the paper's constants: the data of
    case (a).  Returns ``(prediction (4,), converged (1,))``."""
    base, b = _constants_case()
    k = base.psi.k.at[:, 0].mul(p["k1"]).at[:, 2].mul(p["k3"]).at[:, 3].mul(p["k4"])
    rod = eqx.tree_at(lambda r: r.psi, base, PaperPsi(k))
    sol = solve_equilibrium(rod, b, load=1.0, stepping=LoadStepping(steps=4), check=None, throw=False)
    pred = jnp.stack([sol.X[-1, 0, 0], sol.X[-1, 0, 2], jnp.linalg.norm(sol.X[0, 1]), sol.X[-1, 1, 1]])
    return pred, sol.converged[None]


# one jitted wrapper, so that repeated calls of `recover_constants` compile the data once
_constants_data = eqx.filter_jit(constants_observable)


@eqx.filter_jit
def _value_and_jacobian(observable, keys, v):
    f = lambda w: observable(dict(zip(keys, w)))[0]
    return f(v), jax.jacfwd(f)(v)


def gauss_newton(observable, p0: dict, target, iterations: int = 10) -> dict:
    """Least-squares minimiser of ``|observable(p) - target|`` by Gauss-Newton from `p0`
    (scalar parameters; Jacobian by forward mode through the implicit adjoint): an
    optimiser independent of optax, to check fits against."""
    keys = tuple(p0)
    v = jnp.stack([jnp.asarray(p0[k], jnp.float64) for k in keys])
    for _ in range(iterations):
        f, J = _value_and_jacobian(observable, keys, v)
        v = v + jnp.asarray(np.linalg.lstsq(np.asarray(J), np.asarray(target - f), rcond=None)[0])
    return {k: float(x) for k, x in zip(keys, v)}


def recover_constants(noise: float = 0.0, *, seed: int = 0, start=1.0, steps: int = 80) -> FitReport:
    """Case (a): recover the multipliers `TRUE_CONSTANTS` of ``k1, k3, k4`` from the
    model's own data, with relative Gaussian noise of size `noise` on each datum.

    ``extra["gauss_newton"]`` is the least-squares minimiser found independently by
    `gauss_newton` from the true values: what the optax fit must reproduce.
    """
    check_nonnegative("noise", noise)
    true = {k: jnp.asarray(v) for k, v in TRUE_CONSTANTS.items()}
    clean, ok = _constants_data(true)
    if not bool(np.all(ok)):
        raise RuntimeError("the synthetic data of case (a) did not converge")
    rng = np.random.default_rng(seed)
    target = clean * (1 + noise * jnp.asarray(rng.normal(size=clean.shape)))
    p0 = {k: jnp.asarray(float(start)) for k in true}
    res = fit(constants_observable, p0, target, steps=steps, tol=1e-26)
    fitted = {k: float(v) for k, v in res.params.items()}
    gn = gauss_newton(constants_observable, true, target) if noise > 0 else dict(fitted)
    expected = {k: float(v) for k, v in true.items()}
    return FitReport(fitted, expected, _rel(fitted, expected), res.loss_history, res.converged, res.message,
                     res.result, {"noise": noise, "gauss_newton": gn, "target": _tolist(target), "clean": _tolist(clean)})


# ----------------------------------------------------------------------------- (b)

COARSE_LOADS = (2e-4, 4e-4, 6e-4, 8e-4, 1e-3)
"""The loads ``P / (mu* A)`` of the coarse calibration, below the N = 4 branch-I limit 0.0013."""


def _two_directions(reference, P):
    """The partial clamp (156) with a tip force along e1 (in plane) and along e2."""
    base = cantilever_boundary(reference, 0.0, 90.0)
    e = np.eye(3)
    return base.load(-1, "d0", P * e[0]), base.load(-1, "d0", P * e[1])


def _cases(rod, loads):
    """The 2 L load cases of `_tips`: batched boundaries (tip force along e1, then e2, each
    at every load) and their load factors."""
    # NumPy where concrete (also inside the fit's gradient, which traces only the
    # constants): eager jax.numpy would compile each of these small operations
    xp = namespace(rod.material, rod.reference)
    unit = as_float(xp, rod.material.mu) * as_float(xp, rod.reference.area)
    L = loads.shape[0]
    dirs = _two_directions(rod.reference, unit)
    xp = namespace(dirs, loads)
    both = jax.tree_util.tree_map(lambda *b: xp.repeat(xp.stack([xp.asarray(v) for v in b]), L, axis=0), *dirs)
    return both, xp.tile(as_float(xp, loads), 2)


def _tip_displacements(rod, X):
    """Tip displacements (2, L, 3) of the 2 L states ``X`` of `_cases`."""
    xp = namespace(X, rod.reference)
    return (as_float(xp, X)[:, -1, 0] - as_float(xp, rod.reference.nodes)[-1, 0]).reshape(2, -1, 3)


def _solve_cases(rod, loads, **kw):
    """The equilibria (2 L, N+1, 3, 3) of `_cases` and their converged flags (2 L,)."""
    both, factors = _cases(rod, loads)
    s = solve_batch(rod, both, factors, batched_boundary=True, stepping=LoadStepping(steps=4), check=None,
                    devices=[jax.devices()[0]], **kw)
    return s.X, s.converged


def _tips(rod, loads, **kw):
    """Tip displacements (2, L, 3) and converged flags (2, L) under the tip force along e1
    and along e2 at each of the L `loads`."""
    X, ok = _solve_cases(rod, loads, **kw)
    return _tip_displacements(rod, X), namespace(ok).asarray(ok).reshape(2, -1)


def _attached_tips(rod, loads, X):
    """`_tips` of equilibria ``X`` solved apart, as a differentiable function of the rod
    (`attach_equilibrium`): the fit's gradient program then holds no solve."""
    both, factors = _cases(rod, loads)
    Xa = jax.vmap(lambda b, lam, x: attach_equilibrium(rod, b, x, lam))(both, factors, X)
    return _tip_displacements(rod, Xa)


def coarse_tip_error(tips, reference_tips):
    """Largest tip-displacement error relative to the largest reference displacement."""
    return float(jnp.max(jnp.linalg.norm(tips - reference_tips, axis=-1))
                 / jnp.max(jnp.linalg.norm(reference_tips, axis=-1)))


def calibrate_coarse(n_coarse: int = 4, n_fine: int = 64, loads=COARSE_LOADS, *, held_out=9e-4,
                     steps: int = 60) -> FitReport:
    """Case (b): per-element multipliers of ``k1`` and ``k2`` of an `n_coarse` cantilever
    fitted so that its tip displacements match an `n_fine` one (the paper's rod, L0/H = 10,
    k = 0.001) under tip forces along e1 and e2 at `loads` (P / (mu* A)).

    ``extra`` has the error (`coarse_tip_error`) before and after, on the fitted loads and
    on the `held_out` load.
    """
    check_int_at_least("n_coarse", n_coarse, 1)
    check_int_at_least("n_fine", n_fine, n_coarse)
    loads = jnp.asarray(loads, jnp.float64)
    check_loads = jnp.append(loads, held_out)
    fine, ok = _tips(paper_rod(n_fine), check_loads)
    if not bool(np.all(ok)):
        raise RuntimeError(f"the N = {n_fine} reference solves did not converge: {np.asarray(ok)}")
    coarse = paper_rod(n_coarse)

    def rod_with(p):
        k = coarse.psi.k.at[:, 0].mul(p["k1"]).at[:, 1].mul(p["k2"])
        return eqx.tree_at(lambda r: r.psi, coarse, PaperPsi(k))

    def prepare(p):
        # the equilibria by the static solve every rod of the size shares (compiled once)
        X, ok = _solve_cases(rod_with(p), loads)
        return np.asarray(X), np.asarray(ok).reshape(2, -1)

    def observable(p, solved):
        X, ok = solved
        return _attached_tips(rod_with(p), loads, X), ok

    n = coarse.psi.k.shape[0]
    p0 = {"k1": jnp.ones(n), "k2": jnp.ones(n)}
    target = fine[:, :-1]
    res = fit(observable, p0, target, steps=steps, tol=1e-24, prepare=prepare)
    before, _ = _tips(coarse, check_loads)
    after, _ = _tips(rod_with(res.params), check_loads)
    extra = {
        "n_coarse": n_coarse, "n_fine": n_fine, "loads": _tolist(loads), "held_out": held_out,
        "error_before": coarse_tip_error(before[:, :-1], fine[:, :-1]),
        "error_after": coarse_tip_error(after[:, :-1], fine[:, :-1]),
        "held_out_error_before": coarse_tip_error(before[:, -1:], fine[:, -1:]),
        "held_out_error_after": coarse_tip_error(after[:, -1:], fine[:, -1:]),
        "fine_tips": _tolist(fine), "coarse_tips_before": _tolist(before), "coarse_tips_after": _tolist(after),
    }
    fitted = _tolist(res.params)
    expected = {"k1": [1.0] * n, "k2": [1.0] * n}  # the paper's values, for reference
    return FitReport(fitted, expected, _rel(fitted, expected), res.loss_history, res.converged, res.message,
                     res.result, extra)


# ----------------------------------------------------------------------------- (c)


def fit_y44(*, height=0.1, width=0.07, length=1.0, steps: int = 100) -> FitReport:
    """Case (c): ``y^{44}`` of one free-free element fitted so that its symmetric bending
    frequency equals the Bernoulli-Euler value (132); expected: Eq. (134),
    ``y^{44} = (L / K)^4`` with ``cos K cosh K = 1``.

    The symmetric bending pattern (125) is an eigenvector of the free-free element by its
    symmetry, so its frequency is the Rayleigh quotient ``p.K p / p.M p``: smooth in
    ``y^{44}``.  Picking the mode of largest overlap with ``p`` instead is not: where the
    mode's eigenvalue is (nearly) double -- at the starting guess, and for any square
    section -- the overlap splits between the pair by round-off, and on some CPUs the
    descent followed another mode (measured: stuck at ``y^{44}`` 100x too large).
    """
    H, W, L = height, width, length
    ref = straight_rod(1, L, H, W)
    base = make_rod(ref, inertia="integrated")
    b = Boundary.free(ref)
    E = float(base.material.young)
    target = E * H**2 / (12 * float(base.density)) * (BEAM_FREE_FREE_K / L) ** 4  # (132)
    p = np.zeros((2, 3, 3))
    p[0, 1, 2], p[1, 1, 2] = 1.0, -1.0  # symmetric bending pattern (125)
    v = jnp.asarray(p.reshape(-1)[np.asarray(b.free_index)])  # global frames: local = global
    scale = 1e-4  # y44 ~ 2e-4 m^4 for L = 1: fit y44 / scale, an O(1) unknown

    def observable(params):
        y = base.inertia.at[:, 4, 4].set(params["y44"] * scale)
        rod = eqx.tree_at(lambda r: r.inertia, base, y)
        K, M = free_matrices(rod, b, ref.nodes, 0.0)
        w2 = (v @ K @ v) / (v @ M @ v)
        return jnp.atleast_1d(w2 / target), jnp.asarray(True)

    res = fit(observable, {"y44": jnp.asarray(H**2 * L**2 / 144 / scale)}, jnp.ones(1), steps=steps, tol=1e-24)
    fitted = {"y44": float(res.params["y44"]) * scale}
    expected = {"y44": (L / BEAM_FREE_FREE_K) ** 4}
    return FitReport(fitted, expected, _rel(fitted, expected), res.loss_history, res.converged, res.message,
                     res.result)


# ----------------------------------------------------------------------------- (d)


def saint_venant_torsion_constant(height: float, width: float, terms: int = 200) -> float:
    """Classical ``J`` of a rectangle (Timoshenko & Goodier), ``a = min(H, W)``, ``b = max``:
    ``J = a^3 b / 3 [1 - (192 a / (pi^5 b)) sum_{n odd} tanh(n pi b / 2a) / n^5]`` [m^4].
    An implementation independent of `torsion_function` (NumPy, no symmetry transform)."""
    a, b = min(height, width), max(height, width)
    n = np.arange(1, 2 * terms, 2, dtype=float)
    return a**3 * b / 3 * (1 - 192 * a / (np.pi**5 * b) * np.sum(np.tanh(n * np.pi * b / (2 * a)) / n**5))


def torsional_stiffness(rod, boundary) -> jax.Array:
    """Linear torsional stiffness ``T / theta`` [N m / rad] of a rod clamped at node 0 under
    a unit end torque about e3, from the exact Hessian of the strain energy at the
    reference (``theta = f . K^{-1} f`` for the director couples ``f`` of a unit torque)."""
    u0 = boundary.reduce(rod.reference.nodes, 0.0)
    K = jax.hessian(lambda u: strain_energy(rod, boundary.full(u, 0.0)))(u0)
    f = boundary.loads.reshape(-1)[boundary.free_index]
    return 1.0 / (f @ jnp.linalg.solve(K, f))


def fit_torsion_k3(n_elements: int = 2, *, slenderness: float = 10.0, steps: int = 60) -> FitReport:
    """Case (d): ``k3`` (one value for every element) fitted so that the linear torsional
    stiffness of a clamped rod equals Saint-Venant's ``mu* J / L0``; expected: Eq. (116).

    The unit torque ``T e3`` enters as director couples ``m^1 = (T/2) e2``,
    ``m^2 = -(T/2) e1`` (so ``sum_alpha d_alpha x m^alpha = T e3`` at the reference).
    """
    check_int_at_least("elements", n_elements, 1)
    base = paper_rod(n_elements, slenderness)
    ref = base.reference
    e1, e2 = jnp.eye(3)[0], jnp.eye(3)[1]
    b = Boundary.free(ref).clamp(0).load(-1, "d1", 0.5 * e2).load(-1, "d2", -0.5 * e1)
    H, W = float(ref.height), float(ref.width)
    mu = float(base.material.mu)
    target = mu * saint_venant_torsion_constant(H, W) / float(ref.total_length)
    k3_scale = mu * H * W / float(ref.elements.length[0]) ** 2  # k3 / k3_scale = g / 3 ~ 0.14

    def observable(p):
        k = base.psi.k.at[:, 2].set(p["k3"] * k3_scale)
        rod = eqx.tree_at(lambda r: r.psi, base, PaperPsi(k))
        return jnp.atleast_1d(torsional_stiffness(rod, b) / target), jnp.asarray(True)

    res = fit(observable, {"k3": jnp.asarray(0.05)}, jnp.ones(1), steps=steps, tol=1e-26)
    fitted = {"k3": float(res.params["k3"]) * k3_scale}
    expected = {"k3": float(base.psi.k[0, 2])}  # (116)
    return FitReport(fitted, expected, _rel(fitted, expected), res.loss_history, res.converged, res.message,
                     res.result, {"target_stiffness": target, "saint_venant_J": saint_venant_torsion_constant(H, W)})
