"""Shared problems of the implicit-dynamics tests (test_implicit.py, test_energy_momentum.py):
small cantilevers of the paper's rod, their dense eigen-analysis, first-mode starts."""

import jax.numpy as jnp
import numpy as np

import cosserat_jax as cj
from cosserat_jax import _dynamics as D
from cosserat_jax.paper import cantilever_boundary, paper_rod


def cantilever(n=4, slenderness=10.0):
    rod = paper_rod(n, slenderness)
    return rod, cantilever_boundary(rod.reference, 0.0, 90.0)


def free_modes(rod, b):
    """Dense ``K, M`` on the free local components at the reference, and the mass-normalized
    eigenpairs ``(w2, Phi)`` of ``K phi = w2 M phi`` (NumPy)."""
    K, M = (np.asarray(a) for a in cj.free_matrices(rod, b, rod.reference.nodes, 0.0))
    L = np.linalg.cholesky(M)
    Li = np.linalg.inv(L)
    w2, Y = np.linalg.eigh(Li @ K @ Li.T)
    return w2, Li.T @ Y, M


def problem(rod, b, **kw):
    one = D._Constant(jnp.asarray(1.0))
    return D._Problem(rod=rod, boundary=b, damping=kw.get("damping", cj.Damping()), load=one, motion=one,
                      moving=False, damped=False, scalar_mass=False)


def mode_start(rod, b, mode, tip_amplitude):
    """Nodal directors ``X0 = full(u_ref + c phi)`` with ``c`` giving the tip centroid a
    displacement of `tip_amplitude` [m], and the mode's ``(w, phi)``."""
    w2, Phi, _ = free_modes(rod, b)
    u_ref = b.reduce(rod.reference.nodes, 1.0)
    phi = jnp.asarray(Phi[:, mode])
    tip = b.full(u_ref + phi, 1.0)[-1, 0] - b.full(u_ref, 1.0)[-1, 0]
    c = tip_amplitude / float(jnp.linalg.norm(tip))
    return b.full(u_ref + c * phi, 1.0), np.sqrt(w2), Phi
