"""Contact in dynamics (issue 28): a free rod dropped on a plane bounces off it with the
energy-momentum method conserving the total energy (barrier included) to the Newton
tolerance, and never touching it; what dynamics with contact refuses."""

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
    selfish = b.with_contact(cj.Contact(self_contact=True))
    with pytest.raises(ValueError, match="contact between rods couple distant nodes"):
        cj.simulate(rod, selfish, t1=0.01, dt0=1e-3, solver=cj.GeneralizedAlpha())
    low = b.with_contact(cj.Contact(obstacles=(cj.Plane([0.0, 0, 0], [1, 0, 0]),)))
    with pytest.raises(ValueError, match=r"obstacles\[0\] \(plane\) overlaps the initial state"):
        cj.simulate(rod, low, t1=0.01, dt0=1e-3, solver=diffrax.Tsit5())
