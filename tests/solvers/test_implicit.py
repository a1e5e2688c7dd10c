"""The implicit integrators (issue 26): generalized-alpha and the energy-momentum scheme.

Oracles: the closed-form amplification matrix of generalized-alpha on ``q'' + w^2 q = 0``
(from the scheme's defining equations, with Chung and Hulbert's limit ``rho_inf`` at
``w h -> inf``), the eigen-analysis of `natural_frequencies` for the first period, exact
conservation laws of a free rod, the dissipation integral (39) and central differences.
The rods are small (N = 4 to 16) and the runs short, and the problems share compiled
programs (the step is traced, so the three step sizes of the order test compile once).
"""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import cosserat_jax as cj
from cosserat_jax import _dynamics as D
from cosserat_jax.paper import cantilever_boundary, paper_rod


def _amplification_closed_form(wh, rho):
    """The 3x3 map of ``(q, h q', h^2 a)`` over one step of generalized-alpha on
    ``q'' + w^2 q = 0`` (forces at the ``1 - alpha_f`` point)."""
    am, af = (2 * rho - 1) / (rho + 1), rho / (rho + 1)
    g, b = 0.5 - am + af, 0.25 * (1 - am + af) ** 2
    w2 = wh * wh
    # unknown z1 = h^2 a1; u1 = u0 + v0 + (1/2 - b) z0 + b z1, v1 = v0 + (1 - g) z0 + g z1
    # (1 - am) z1 + am z0 + w2 ((1 - af) u1 + af u0) = 0
    lhs = (1 - am) + w2 * (1 - af) * b
    z1 = np.array([-w2 * ((1 - af) + af), -w2 * (1 - af), -am - w2 * (1 - af) * (0.5 - b)]) / lhs
    u1 = np.array([1.0, 1.0, 0.5 - b]) + b * z1
    v1 = np.array([0.0, 1.0, 1 - g]) + g * z1
    return np.stack([u1, v1, z1])


def _cantilever(n=4, slenderness=10.0):
    rod = paper_rod(n, slenderness)
    return rod, cantilever_boundary(rod.reference, 0.0, 90.0)


def _free_modes(rod, b):
    """Dense ``K, M`` on the free local components at the reference, and the mass-normalized
    eigenpairs ``(w2, Phi)`` of ``K phi = w2 M phi`` (NumPy)."""
    K, M = (np.asarray(a) for a in cj.free_matrices(rod, b, rod.reference.nodes, 0.0))
    L = np.linalg.cholesky(M)
    Li = np.linalg.inv(L)
    w2, Y = np.linalg.eigh(Li @ K @ Li.T)
    return w2, Li.T @ Y, M


def _problem(rod, b, **kw):
    one = D._Constant(jnp.asarray(1.0))
    return D._Problem(rod=rod, boundary=b, damping=kw.get("damping", cj.Damping()), load=one, motion=one,
                      moving=False, damped=False, scalar_mass=False)


@eqx.filter_jit
def _linearised_step(solver, term, h, u0, phi, M):
    """The 3x3 action of one step, linearised at ``(u0, 0, 0)``, on ``phi`` in the
    coordinates ``(q, h q', h^2 a)`` (``q = phi^T M u``)."""
    zero = jnp.zeros_like(u0)

    def step(du, dv, da):
        state = D.implicit._ImplicitState(a=da, iterations=jnp.zeros((), jnp.int32))
        (u1, v1, _), a1, _, _ = solver._step(term, 0.0, h, (u0 + du, dv, jnp.zeros(())), state)
        return u1 - u0, v1, a1

    scale = jnp.array([1.0, h, h * h])
    seeds = jnp.stack([phi, phi / h, phi / h**2])
    columns = []
    for j in range(3):
        tangent = tuple(seeds[j] if i == j else zero for i in range(3))
        _, out = jax.jvp(step, (zero, zero, zero), tangent)
        columns.append(jnp.stack([phi @ M @ o for o in out]) * scale)
    return jnp.stack(columns, axis=1)


@pytest.mark.parametrize("rho", [0.0, 0.5, 0.9, 1.0])
def test_generalized_alpha_amplifies_the_highest_mode_as_the_closed_form(rho):
    # The step linearised about the unstressed reference (jax.jvp through the Newton solve,
    # i.e. the implicit function theorem: exactly the linear scheme) maps the highest mode
    # phi into itself; its 3x3 action on (q, h q', h^2 a) has the eigenvalues of the
    # closed form at that mode's w h.  Tolerance 1e-6 (the issue's): the Newton tolerance
    # 1e-12 and the M-orthogonality of phi to round-off bound the discrepancy far below it.
    rod, b = _cantilever()
    w2, Phi, M = _free_modes(rod, b)
    w, phi = np.sqrt(w2[-1]), Phi[:, -1]
    h = 40.0 / w  # w h = 40: far beyond the explicit limit of 2
    term = D.MechanicalTerm.of(_problem(rod, b))
    # rho traced: the four cases share one compiled program
    solver = cj.GeneralizedAlpha(rho_inf=jnp.asarray(rho), tol=1e-12)
    A = np.asarray(_linearised_step(solver, term, jnp.asarray(h), b.reduce(rod.reference.nodes, 1.0),
                                    jnp.asarray(phi), jnp.asarray(M)))
    expected = _amplification_closed_form(w * h, rho)
    measured_radius = np.max(np.abs(np.linalg.eigvals(A)))
    radius = np.max(np.abs(np.linalg.eigvals(expected)))
    assert abs(measured_radius - radius) < 1e-6
    np.testing.assert_allclose(A, expected, atol=1e-6 * np.abs(expected).max())
    # Chung and Hulbert's design: the radius tends to rho_inf as w h grows
    far = np.max(np.abs(np.linalg.eigvals(_amplification_closed_form(1e5, rho))))
    assert abs(far - rho) < 1e-3
