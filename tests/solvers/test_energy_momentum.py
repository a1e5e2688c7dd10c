"""The energy-momentum scheme (issue 26): conservation at large steps and the energy
balance with damping.  Oracles: the exact conservation laws of a free rod, the dissipation
integral (39) and Rayleigh's power from the library's own rate functions."""

import jax
import jax.numpy as jnp
import numpy as np

import cosserat_jax as cj
from cosserat_jax.paper import paper_rod
from implicit_cases import cantilever as _cantilever, free_modes as _free_modes, mode_start as _mode_start


def _thrown_rod():
    rod = paper_rod(4, 10.0)
    b = cj.Boundary.free(rod.reference)
    X = np.asarray(rod.reference.nodes)
    centre = X[:, 0].mean(axis=0)
    omega = np.array([3.0, -2.0, 5.0])  # rad/s, spin about a skew axis
    V = np.zeros_like(X)
    V[:, 0] = np.array([1.0, 0.5, -2.0]) + np.cross(omega, X[:, 0] - centre)
    V[:, 1:] = np.cross(omega, X[:, 1:])
    rng = np.random.default_rng(3)
    V = V + 0.05 * rng.standard_normal(V.shape)  # and some deformation rate
    return rod, b, jnp.asarray(V)


def test_energy_momentum_conserves_energy_and_momenta_at_100x_the_explicit_step():
    # Free rod thrown with spin: no loads, no damping.  The scheme conserves the total
    # energy to the Newton tolerance (1e-13 on the scaled correction, quadratic
    # convergence) and the momenta to round-off; the saved energies carry the strain
    # energy's evaluation round-off (~1e-16 mu* V / E_kin ~ 1e-13 relative here).
    rod, b, V0 = _thrown_rod()
    w, _, _ = _free_modes(rod, b)
    h = 100 * 2.0 / np.sqrt(w[-1])
    tr = cj.simulate(rod, b, t1=30 * h, V0=V0, dt0=h, solver=cj.EnergyMomentum(tol=1e-13), n_save=31)
    E = np.asarray(tr.total)
    assert np.max(np.abs(E - E[0])) < 1e-10 * E[0]
    P, Lm = np.asarray(tr.momentum), np.asarray(tr.angular_momentum)
    assert np.max(np.abs(P - P[0])) < 1e-12 * np.linalg.norm(P[0])
    assert np.max(np.abs(Lm - Lm[0])) < 1e-12 * np.linalg.norm(Lm[0])
    assert float(np.max(tr.strain)) > 1e-6 * E[0]  # the rod does deform


def test_damped_energy_momentum_dissipates_exactly_the_integral_of_39():
    # Viscous couples (41) and Rayleigh damping on a cantilever released from its first
    # mode: the mechanical energy never increases (to the strain energy's round-off,
    # 1e-12 of E0), falls by exactly the reported dissipation (the scheme's energy balance,
    # to the Newton tolerance) and that equals the integral of the rate (39) plus
    # Rayleigh's along the history.
    rod, b = _cantilever()
    X0, w, _ = _mode_start(rod, b, 0, 0.01 * float(rod.reference.total_length))
    T1 = 2 * np.pi / w[0]
    h = T1 / 40
    damping = cj.Damping(eta1=1e5, eta2=1e5, eta4=1e3, eta5=1e3)
    rayleigh = cj.Rayleigh(alpha=2.0, beta=1e-6)
    tr = cj.simulate(rod, b, t1=80 * h, X0=X0, dt0=h, solver=cj.EnergyMomentum(tol=1e-12), damping=damping,
                     rayleigh=rayleigh, ts=jnp.arange(81) * h)
    mech = np.asarray(tr.kinetic + tr.strain + tr.load_potential)
    E0 = mech[0]
    mech = mech[:81]  # the last row repeats t1
    assert np.all(np.diff(mech) <= 1e-12 * E0)
    assert mech[-1] < 0.9 * E0  # it does damp
    np.testing.assert_allclose(E0 - mech, np.asarray(tr.dissipated)[:81], atol=1e-9 * E0)
    # the rate at the midpoint states of the saved steps, ((X_n + X_n+1) / 2, (X_n+1 -
    # X_n) / h), by the library's (39) and Rayleigh's power -- the midpoint rule of the
    # integral, the scheme's own quadrature, so equal to its Newton tolerance.  (Not the
    # saved end-of-step rates: the midpoint rule's velocities of the section modes at
    # w h >> 1 alternate in sign from step to step, as for the trapezoidal rule.)
    X = tr.X[:81]
    Xm, Vm = 0.5 * (X[1:] + X[:-1]), (X[1:] - X[:-1]) / h
    mass = cj.mass_operator(rod)
    rate = jax.vmap(lambda x, v: cj.dissipation_rate(rod, damping, x, v)
                    + jnp.sum(cj.rayleigh_forces(rod, rayleigh, mass.mv, x, v) * v))(Xm, Vm)
    integral = np.concatenate([[0.0], np.cumsum(h * np.asarray(rate))])
    np.testing.assert_allclose(np.asarray(tr.dissipated)[:81], integral, rtol=1e-9, atol=1e-10 * E0)
