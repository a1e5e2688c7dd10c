"""Rods of different sections, materials and densities in one system (issue 28, deliverable
1): a welded stepped cantilever against the stepped beam's closed form, each rod's weight at
its own clamp, each rod's tube in contact, and a material per element in `make_rod`."""

import numpy as np
import pytest

import cosserat_jax as cj
from cosserat_jax._contact import contact_gaps

NU = 0.25


def _segment(z0, z1, H, mu, n, density=7800.0):
    pts = np.linspace([0.0, 0.0, z0], [0.0, 0.0, z1], n + 1)
    ref = cj.sampled_rod(pts, np.tile([1.0, 0.0, 0.0], (n + 1, 1)), H, H)
    return cj.make_rod(ref, cj.MooneyRivlin(mu=mu, nu=NU), k=0.1, density=density)


def test_a_welded_stepped_cantilever_meets_the_stepped_beam():
    # rod A (0 < z < a: H1, mu1) welded to rod B (a < z < L: H2 = 0.8 H1, mu2 = 3 mu1),
    # clamped at z = 0, a small tip force P across: Timoshenko's stepped beam by the unit
    # load method, delta = P/(3 E1 I1) (L^3 - (L-a)^3) + P (L-a)^3/(3 E2 I2)
    # + P a/(k G1 A1) + P (L-a)/(k G2 A2), k = 5/6
    H1, H2, mu1, mu2, L, a = 0.01, 0.008, 1e10, 3e10, 1.0, 0.5
    E1, E2 = 2 * mu1 * (1 + NU), 2 * mu2 * (1 + NU)
    I1, I2 = H1**4 / 12, H2**4 / 12
    P = 3e-4 * E2 * I2  # delta / L ~ 1e-4: the geometric nonlinearity is ~1e-8 of delta
    exact = (P / (3 * E1 * I1) * (L**3 - (L - a) ** 3) + P * (L - a) ** 3 / (3 * E2 * I2)
             + P * a / (5 / 6 * mu1 * H1**2) + P * (L - a) / (5 / 6 * mu2 * H2**2))
    errors, tips = [], []
    for n in (4, 8):
        A, B = _segment(0.0, a, H1, mu1, n), _segment(a, L, H2, mu2, n)
        system = cj.join_rods([A, B], [cj.Boundary.free(A.reference).clamp(0),
                                       cj.Boundary.free(B.reference).load(-1, "d0", [P, 0.0, 0.0])],
                              joints=[cj.Joint("welded", (0, "end"), (1, "start"))])
        assert isinstance(system.rod.material, cj.ElementMaterials)
        sol = cj.solve_equilibrium(system.rod, system.boundary)
        assert bool(sol.converged)
        tips.append(float(sol.X[-1, 0, 0]))
        errors.append(tips[-1] / exact - 1)
    # second order in the element length (measured 3.6e-3 and 9.2e-4: ratio 3.97)
    assert 3.5 < errors[0] / errors[1] < 4.5
    # Richardson's extrapolation meets the closed form within 3e-5 (measured 1e-5): half
    # the shear terms' share of delta (5.8e-5), so a rod taking the other's material or
    # section, or a missing shear flexibility, fails it
    richardson = tips[1] + (tips[1] - tips[0]) / 3
    assert abs(richardson / exact - 1) < 3e-5


def test_each_rod_hangs_its_own_weight_on_its_clamp():
    # two side-by-side cantilevers of different section and density under gravity: each
    # clamp carries its own rod's weight rho_k A_k L_k g (equilibrium of each rod, exact
    # whatever the deflection; Newton's tolerance)
    g = np.array([-9.81, 0.0, 0.0])
    A = _segment(0.0, 0.5, 0.01, 1e10, 4, density=7800.0)
    B = _segment(0.0, 0.3, 0.006, 2e9, 3, density=1200.0)
    B = cj.make_rod(cj.ReferenceRod(np.asarray(B.reference.nodes) + np.array([[0.0, 0.1, 0.0], [0, 0, 0], [0, 0, 0]]),
                                    section=B.reference.section), B.material, k=0.1, density=1200.0)
    system = cj.join_rods([A, B], [cj.Boundary.free(A.reference).clamp(0).gravity(g),
                                   cj.Boundary.free(B.reference).clamp(0).gravity(g)])
    assert system.rod.density.shape == (system.rod.n_elements,)
    sol = cj.solve_equilibrium(system.rod, system.boundary)
    assert bool(sol.converged)
    reactions = {r["node"]: np.asarray(r["force"]) for r in cj.end_reactions(system.rod, system.boundary, sol.X)}
    for (first, _), rho, H, L in ((system.nodes[0], 7800.0, 0.01, 0.5), (system.nodes[1], 1200.0, 0.006, 0.3)):
        weight = -rho * H * H * L * g
        np.testing.assert_allclose(reactions[first], weight, rtol=1e-8, atol=1e-8 * np.linalg.norm(weight))


def test_contact_takes_each_rods_own_tube():
    # a thin rod (r1 = H1/2) and a thick one (r2), the thick one second, side by side at
    # distance D above a plane at height h under both: the pair's gap is D - r1 - r2, the
    # plane's h - r of each
    H1, H2, D, h = 0.008, 0.02, 0.05, 0.03
    A = _segment(0.0, 0.5, H1, 1e10, 4)
    B = _segment(0.0, 0.5, H2, 1e10, 4)
    shift = np.zeros((3, 3))
    shift[0, 1] = D
    B = cj.make_rod(cj.ReferenceRod(np.asarray(B.reference.nodes) + shift, section=B.reference.section),
                    B.material, k=0.1)
    plane = cj.Plane(point=[-h, 0.0, 0.0], normal=[1.0, 0.0, 0.0])
    system = cj.join_rods([A, B], [cj.Boundary.free(A.reference).clamp(0), cj.Boundary.free(B.reference).clamp(0)],
                          cj.Contact(obstacles=(plane,)))
    contact = system.boundary.contact
    np.testing.assert_allclose(np.asarray(system.rod.reference.elements.radius)[[0, -1]], [H1 / 2, H2 / 2])
    gaps = contact_gaps(system.rod, contact, system.rod.reference.nodes[:, 0], exact=True)
    pair_gaps = np.asarray(gaps.pairs[0])
    np.testing.assert_allclose(pair_gaps[np.isfinite(pair_gaps)].min(), D - H1 / 2 - H2 / 2, rtol=1e-12)
    plane_gaps = np.asarray(gaps.obstacle[0][0])
    a, b = system.nodes
    np.testing.assert_allclose(plane_gaps[a[0]:a[1]], h - H1 / 2, rtol=1e-12)
    np.testing.assert_allclose(plane_gaps[b[0]:b[1]], h - H2 / 2, rtol=1e-12)
    # the default barrier: d_hat from the thicker tube, the stiffness the larger of the
    # rods' scales max(E I / L^3, rho A g0) / d_hat (L the system's length, 1 m): the
    # second rod's, not the first's
    _, d_hat, kappa, _ = contact.settings(system.rod)
    np.testing.assert_allclose(float(d_hat), 0.1 * H2 / 2, rtol=1e-15)
    E = 2 * 1e10 * (1 + NU)
    scale = max(max(E * H**4 / 12 / 1.0**3, 7800.0 * H**2 * 9.80665) for H in (H1, H2))
    np.testing.assert_allclose(float(kappa), scale / float(d_hat), rtol=1e-12)


def test_a_material_per_element_and_its_refusals():
    ref = cj.straight_rod(4, 1.0, 0.01, 0.01)
    soft, stiff = cj.MooneyRivlin(mu=1e9), cj.MooneyRivlin(mu=4e9)
    mixed = cj.make_rod(ref, cj.ElementMaterials.of([soft, stiff], [2, 2]), k=0.1)
    # each element's constants and energy are those of a rod of its own material
    X = np.asarray(ref.nodes).copy()
    X[:, 0, 2] *= 1.01  # a uniform stretch: every element strained alike
    X[:, 1, 0] *= 0.998
    e = np.asarray(cj.element_energies(mixed, X))
    for m, sl in ((soft, slice(0, 2)), (stiff, slice(2, 4))):
        alone = cj.make_rod(ref, m, k=0.1)
        np.testing.assert_allclose(e[sl], np.asarray(cj.element_energies(alone, X))[sl], rtol=1e-13)
        np.testing.assert_allclose(np.asarray(mixed.psi.k)[sl], np.asarray(alone.psi.k)[sl], rtol=1e-13)
    with pytest.raises(ValueError, match=r"materials\[1\] is NeoHookean"):
        cj.ElementMaterials.of([soft, cj.NeoHookean()], [2, 2])
    with pytest.raises(ValueError, match="join the rods it was made of"):
        cj.join_rods([mixed, mixed], [cj.Boundary.free(ref).clamp(0)] * 2)
