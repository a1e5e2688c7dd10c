"""Contact in dynamics (issue 28): a free rod dropped on a plane bounces off it with the
energy-momentum method conserving the total energy (barrier included) to the Newton
tolerance, and never touching it; two free rods collide under generalized-alpha (the pairs'
coupling by Woodbury), keeping their total momentum, with friction between them, and
without it under the energy-momentum method, keeping their total energy too; what dynamics
with contact refuses."""

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import cosserat_jax as cj

N, L, H = 4, 0.2, 0.02
DROP = 0.01  # the rod's surface above the plane [m]; it falls for sqrt(2 DROP / g) = 45 ms


def _dropped_rod(d_hat=1e-3):
    ref = cj.straight_rod(N, L, H, H)
    rod = cj.make_rod(ref, k=0.1)
    # a soft barrier (kappa 1e5 N/m^2 against the default 4e7): the 0.05 J of the fall take
    # it to ~0.06 d_hat and the contact lasts long enough to be seen at the saved times
    contact = cj.Contact(obstacles=(cj.Plane([-(DROP + H / 2), 0, 0], [1, 0, 0]),), d_hat=d_hat, stiffness=1e5)
    return rod, cj.Boundary.free(ref).gravity([-9.81, 0, 0]).with_contact(contact), contact


def test_a_dropped_rod_bounces_off_a_plane_conserving_energy():
    rod, b, contact = _dropped_rod()
    tr = cj.simulate(rod, b, t1=0.1, dt0=2e-4, solver=cj.EnergyMomentum(), n_save=101)
    assert bool(tr.completed)
    kinetic, total = np.asarray(tr.kinetic), np.asarray(tr.total)
    # Newton's tolerance 1e-10 on the scaled correction: the energy error per step is of
    # the order of its square; the barrier's own discrete gradient is exact per term
    assert np.max(np.abs(total - total[0])) < 1e-8 * kinetic.max()
    # it hit the plane: the barrier took up (nearly) all the kinetic energy of the fall
    assert np.asarray(tr.contact_energy).max() > 0.5 * kinetic.max()
    # (the 101 saved times; simulate appends the time reached, t1 again, as a last row)
    height = np.asarray(tr.X[:101, :, 0, 0]).mean(axis=1) + DROP
    rate = np.gradient(height, np.asarray(tr.ts[:101]))
    low = int(np.argmin(height))
    assert 0 < low < 100 and rate[low - 5] < 0 < rate[low + 5]  # down, then up again
    gaps = jax.vmap(lambda X: cj.contact_report(rod, contact, X).min_gap)(tr.X)
    assert float(jnp.min(gaps)) > 0  # every saved state is free of contact


def test_dynamics_with_contact_refuses_what_it_cannot_do():
    rod, b, _ = _dropped_rod()
    low = b.with_contact(cj.Contact(obstacles=(cj.Plane([0.0, 0, 0], [1, 0, 0]),)))
    with pytest.raises(ValueError, match=r"obstacles\[0\] \(plane\) overlaps the initial state"):
        cj.simulate(rod, low, t1=0.01, dt0=1e-3, solver=diffrax.Tsit5())


def _colliding_rods(friction=0.0, solver=None, apart=0.013, t1=0.024, dt0=4e-4):
    # two free rubber rods `apart` side by side (1.3 cm: their surfaces 3 mm apart); rod A is
    # thrown at rod B at 0.5 m/s, and along its axis at 0.3 m/s (a sliding contact)
    def rod(y):
        pts = np.array([[0.0, y, 0.1 * i] for i in range(N + 1)])
        return cj.make_rod(cj.sampled_rod(pts, np.tile([1.0, 0, 0], (N + 1, 1)), 0.01, 0.01),
                           cj.MooneyRivlin(mu=1e5, nu=0.25), k=0.1)

    a, b = rod(0.0), rod(apart)
    system = cj.join_rods([a, b], [cj.Boundary.free(a.reference), cj.Boundary.free(b.reference)],
                          cj.Contact(d_hat=1e-3, friction=friction))
    V0 = np.zeros(system.rod.reference.nodes.shape)
    V0[: N + 1, 0] = [0.0, 0.5, 0.3]
    tr = cj.simulate(system.rod, system.boundary, t1=t1, V0=jnp.asarray(V0), ts=jnp.linspace(0, t1, 31),
                     dt0=dt0, solver=cj.GeneralizedAlpha() if solver is None else solver)
    P = np.asarray(jax.vmap(lambda V: cj.linear_momentum(system.rod, V))(tr.V))
    rods = [np.asarray(jax.vmap(lambda V, r=r: cj.linear_momentum(r, V))(tr.V[:, first:stop]))
            for r, (first, stop) in zip((a, b), system.nodes)]
    gaps = jax.vmap(lambda X: cj.contact_report(system.rod, system.boundary.contact, X).min_gap)(tr.X)
    return tr, P, rods, gaps


def test_two_rods_collide_with_friction_under_generalized_alpha_keeping_their_momentum():
    # the collision in 63 steps of 0.4 ms.  (The frictionless collision under
    # generalized-alpha, 60 s of compilation, is not run: the energy-momentum test below
    # collides the rods without friction through the same coupling and Woodbury solve.)
    tr, P, (Pa, Pb), gaps = _colliding_rods(0.5)
    assert bool(tr.completed)
    assert float(jnp.min(gaps)) > 0  # no saved state interpenetrates
    # the barrier and friction between the rods are internal forces (each pair's terms
    # depend on their relative positions and velocities): the total momentum is kept to
    # the Newton tolerance's residual (measured 1.4e-12 of it)
    np.testing.assert_allclose(P, np.broadcast_to(P[0], P.shape), atol=1e-10 * np.abs(P[0]).max())
    # the collision passed the sideways momentum on: B leaves with most of it (equal rods)
    assert Pb[-1, 1] > 0.8 * P[0, 1] and Pa[-1, 1] < 0.2 * P[0, 1]
    # friction drags B along A's axis: mu = 0.5 stops the slip during the contact
    # (measured 0.492): the rods then share the axial momentum, and friction, which only
    # opposes the slip, passes on no more
    assert 0.4 * P[0, 2] < Pb[-1, 2] < (0.5 + 1e-3) * P[0, 2]
    # the pairs' coupling keeps Newton quadratic: ~2 iterations a step (measured 2.0)
    assert int(tr.newton_iterations) < 3 * int(tr.steps)


def test_two_rods_collide_under_energy_momentum_keeping_energy_and_momentum():
    # the same collision as above, without friction
    tr, P, (Pa, Pb), gaps = _colliding_rods(solver=cj.EnergyMomentum())
    assert bool(tr.completed)
    assert float(jnp.min(gaps)) > 0  # no saved state interpenetrates
    kinetic, total, barrier = (np.asarray(a) for a in (tr.kinetic, tr.total, tr.contact_energy))
    # the collision happened: the barrier took up a third of the kinetic energy (measured
    # 0.37), and gave it all back by the end (exactly zero beyond d_hat)
    assert barrier.max() > 0.1 * kinetic.max() and barrier[-1] == 0.0
    # each pair's discrete gradient is exact term by term: the total energy is kept to the
    # Newton tolerance (1e-10 on the scaled correction, the energy error of a step of the
    # order of its square; measured 1.7e-10 of the kinetic energy over 60 steps, against
    # 2.2e-2 under generalized-alpha in the same collision)
    assert np.max(np.abs(total - total[0])) < 1e-8 * kinetic.max()
    # its forces sum to zero pair by pair (relative positions): the momentum is kept to
    # the Newton tolerance's residual (measured 3.9e-13 of it)
    np.testing.assert_allclose(P, np.broadcast_to(P[0], P.shape), atol=1e-10 * np.abs(P[0]).max())
    assert Pb[-1, 1] > 0.8 * P[0, 1] and Pa[-1, 1] < 0.2 * P[0, 1]
    # the discrete gradients' Jacobians keep Newton quadratic: ~2 iterations a step (measured 2.2)
    assert int(tr.newton_iterations) < 3 * int(tr.steps)


def test_the_pairs_discrete_gradient_does_the_work_of_the_barrier_change():
    # two crossing elements inside d_hat at both states: the discrete gradient's work over
    # the move equals the change of the pairs' barrier energy to round-off, its forces sum
    # to zero, and it tends to the barrier's gradient as the move shrinks
    from cosserat_jax._contact import pair_discrete_gradient

    def rod(pts):
        return cj.make_rod(cj.sampled_rod(np.asarray(pts), np.tile([0.0, 0.0, 1.0], (3, 1)), 0.01, 0.01), k=0.1)

    a = rod([[-0.1, 0.0, 0.0], [0.0, 0.0, 0.0], [0.1, 0.0, 0.0]])
    b = rod([[0.0, -0.1, 0.0105], [0.0, 0.0, 0.0105], [0.0, 0.1, 0.0105]])
    system = cj.join_rods([a, b], [cj.Boundary.free(a.reference), cj.Boundary.free(b.reference)],
                          cj.Contact(d_hat=1e-3))
    contact = system.boundary.contact
    Xa = system.rod.reference.nodes
    move = jnp.zeros_like(Xa).at[:, 0].set(jax.random.normal(jax.random.PRNGKey(0), Xa[:, 0].shape) * 1e-4)
    energy = lambda X: cj.contact_energy(system.rod, contact, X)
    for scale in (1.0, 1e-3):
        Xb = Xa + scale * move
        g = pair_discrete_gradient(system.rod, contact, Xa, Xb)
        work, change = float(jnp.sum(g * (Xb - Xa)[:, 0])), float(energy(Xb) - energy(Xa))
        assert change != 0.0 and abs(work - change) < 1e-12 * abs(energy(Xa))
        np.testing.assert_allclose(np.asarray(g.sum(axis=0)), 0.0, atol=1e-12 * float(jnp.abs(g).max()))
    # (a move of 1e-7 m: the midpoint rule's gradient is within O(move^2) of the exact one)
    exact = jax.grad(energy)(Xa + 0.5 * scale * move)[:, 0]
    np.testing.assert_allclose(np.asarray(g), np.asarray(exact), atol=1e-6 * float(jnp.abs(exact).max()))
