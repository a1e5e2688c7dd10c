"""Issue 2: the Cosserat point element -- energy, autodiff forces and their invariants."""

import equinox as eqx
import hypothesis.strategies as st
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from scipy.optimize import fsolve

import cosserat_jax as cj
from helpers import (
    element_directors_np,
    mooney_rivlin_kirchhoff,
    paper_couples_np,
    random_rotation,
    random_stretch,
    relerr,
    run_notebook,
    uniaxial_closed_form,
)

couples = eqx.filter_jit(cj.element_couples)
energy = eqx.filter_jit(cj.strain_energy)
forces = eqx.filter_jit(cj.internal_forces)
energies = eqx.filter_jit(cj.element_energies)
kinematics = eqx.filter_jit(cj.rod_kinematics)
stress = eqx.filter_jit(cj.element_stress)

MAT = cj.MooneyRivlin(1.0e10, 0.25)


def references():
    return {
        "straight": cj.straight_rod(3, 1.0, 0.1, 0.07),
        "arc": cj.arc_rod(3, radius=0.8, angle=1.2, height=0.1, width=0.05),
        "helix": cj.helix_rod(3, radius=0.2, pitch=0.3, turns=0.5, height=0.05, width=0.03),
    }


def perturbed(ref, rng, amount=0.03):
    """Random admissible inhomogeneous deformation: rigid motion + stretch + noise."""
    X = np.asarray(ref.nodes)
    F = random_stretch(rng, 0.15)
    Y = np.einsum("ij,nkj->nki", F, X)
    scale = np.array([float(ref.total_length), 1.0, 1.0])[None, :, None]
    return jnp.asarray(Y + amount * scale * rng.normal(size=X.shape))


# ----------------------------------------------------------------------------- geometry


def test_straight_reference_matches_eqs_78_79_123():
    ref = cj.straight_rod(4, 2.0, 0.1, 0.2)
    el = ref.elements
    L = 0.5
    np.testing.assert_allclose(el.length, L, rtol=1e-15)
    np.testing.assert_allclose(el.dhalf, 1.0, rtol=1e-15)
    np.testing.assert_allclose(el.volume, L * 0.1 * 0.2, rtol=1e-14)  # (79)
    np.testing.assert_allclose(el.v_alpha, 0.0, atol=1e-15)  # (79)
    np.testing.assert_allclose(el.directors[:, 3], [[0, 0, 1]] * 4, atol=1e-15)  # (78)
    y = np.asarray(el.inertia[0])
    expected = np.diag([1, 0.01 / 12, 0.04 / 12, L**2 / 12, 0.01 * L**2 / 144, 0.04 * L**2 / 144])
    np.testing.assert_allclose(y, expected, atol=1e-15)  # (123)


def test_nonuniform_nodes_and_curved_constructors():
    ref = cj.straight_rod(3, 1.0, node_positions=[0.0, 0.1, 0.5, 1.0])
    np.testing.assert_allclose(ref.elements.length, [0.1, 0.4, 0.5], rtol=1e-14)
    arc = cj.arc_rod(8, radius=2.0, angle=np.pi / 2)
    # quarter circle from the origin, tangent +y, centre (R, 0, 0): ends at (R, R, 0)
    np.testing.assert_allclose(arc.nodes[-1, 0], [2.0, 2.0, 0.0], atol=1e-14)
    np.testing.assert_allclose(arc.nodes[0, 0], 0.0, atol=1e-15)
    # chord length of each element: 2 R sin(dphi/2)
    np.testing.assert_allclose(arc.elements.length, 4 * np.sin(np.pi / 32), rtol=1e-14)


def test_v_alpha_nonzero_for_helix_and_matches_brute_force():
    ref = cj.helix_rod(2, radius=0.2, pitch=0.3, turns=0.5, height=0.05, width=0.03)
    V = np.asarray(ref.elements.v_alpha)
    assert np.max(np.abs(V)) > 1e-6  # a twisted section frame gives V^alpha != 0
    # brute force: midpoint rule on a fine grid with G^i from np.linalg.inv (independent)
    el = ref.elements
    e = 0
    D = np.asarray(el.directors[e])
    H, W, L = 0.05, 0.03, float(el.length[e])
    n = 40
    a = (np.arange(n) + 0.5) / n - 0.5
    tot, v1, v2 = 0.0, np.zeros(3), np.zeros(3)
    for t1 in a * H:
        for t2 in a * W:
            for t3 in a * L:
                G = np.stack([D[1] + t3 * D[4], D[2] + t3 * D[5], D[3] + t1 * D[4] + t2 * D[5]], 1)
                g = np.linalg.det(G)
                Gi = np.linalg.inv(G)  # rows G^i
                tot += g
                v1 += (Gi[0] * t3 + Gi[2] * t1) * g
                v2 += (Gi[1] * t3 + Gi[2] * t2) * g
    # midpoint rule error O(h^2) ~ (1/40)^2 relative on these smooth integrands
    np.testing.assert_allclose(V[e], np.array([v1, v2]) / tot, rtol=5e-3, atol=1e-3 * np.abs(V).max())
    np.testing.assert_allclose(el.dhalf[e] * el.volume[e], tot * H * W * L / n**3, rtol=1e-3)


# ----------------------------------------------------------------------------- forces


@pytest.mark.parametrize("name", ["straight", "arc", "helix"])
def test_autodiff_couples_equal_paper_formulas(name):
    """t^i by autodiff == (64) with (37) for random admissible deformations (rel 1e-10)."""
    ref = references()[name]
    rod = cj.make_rod(ref, MAT, k=0.01)
    rng = np.random.default_rng(1)
    el = ref.elements
    for _ in range(3):
        X = perturbed(ref, rng)
        t = np.asarray(couples(rod, X))
        Xn = np.asarray(X)
        for e in range(ref.n_elements):
            L = float(el.length[e])
            d = element_directors_np(Xn[e], Xn[e + 1], L)
            t_ref, _ = paper_couples_np(
                d, np.asarray(el.directors[e]), L, float(el.dhalf[e] * el.volume[e]),
                np.asarray(el.v_alpha[e]), float(MAT.bulk), float(MAT.mu), np.asarray(rod.psi.k[e]),
            )
            # float64 round-off of O(100) operations on O(1e8) magnitudes: 1e-10 relative
            assert relerr(t[e, 1:], t_ref) < 1e-10
            np.testing.assert_array_equal(t[e, 0], 0.0)  # t^0 = 0 (6a)


@pytest.mark.parametrize("name", ["straight", "helix"])
def test_angular_momentum_and_symmetric_T(name):
    ref = references()[name]
    rod = cj.make_rod(ref, MAT, k=0.01)
    rng = np.random.default_rng(2)
    X = perturbed(ref, rng, 0.05)
    t = np.asarray(couples(rod, X))
    d = np.asarray(cj.element_directors(X, ref.elements.length))
    torque = np.einsum("naj,naj->nj", np.cross(d[:, 1:], t[:, 1:]), np.ones_like(t[:, 1:]))
    scale = np.max(np.abs(t[:, 1:] * np.linalg.norm(d[:, 1:], axis=-1, keepdims=True)))
    assert np.max(np.abs(torque)) < 1e-12 * scale  # (8), round-off
    T = np.asarray(stress(rod, X))
    assert np.max(np.abs(T - np.swapaxes(T, 1, 2))) < 1e-12 * np.max(np.abs(T))  # (10)


@pytest.mark.parametrize("name", ["straight", "arc", "helix"])
def test_superposed_rigid_motion(name):
    ref = references()[name]
    rod = cj.make_rod(ref, MAT)
    rng = np.random.default_rng(3)
    X = perturbed(ref, rng)
    Q = random_rotation(rng)
    c = rng.normal(size=3)
    Xp = jnp.einsum("ij,nkj->nki", Q, X).at[:, 0].add(c)
    e0, e1 = float(energy(rod, X)), float(energy(rod, Xp))
    assert abs(e1 - e0) < 1e-11 * abs(e0)  # (32): Sigma unaltered, round-off
    t0, t1 = np.asarray(couples(rod, X)), np.asarray(couples(rod, Xp))
    assert relerr(t1, np.einsum("ij,naj->nai", Q, t0)) < 1e-10  # (31e)


# ----------------------------------------------------------------------------- patch test


@pytest.mark.parametrize("n", [1, 3, 17])
@pytest.mark.parametrize("kind", ["straight", "helix"])
def test_patch_test_homogeneous_deformations_are_exact(n, kind):
    if kind == "straight":
        ref = cj.straight_rod(n, 1.0, 0.1, 0.06)
    else:
        ref = cj.helix_rod(n, radius=0.2, pitch=0.3, turns=min(0.6, 0.1 * n), height=0.05, width=0.03)
    rod = cj.make_rod(ref, MAT, k=0.05)
    rng = np.random.default_rng(n)
    F = random_stretch(rng, 0.3)
    c = rng.normal(size=3)
    X = jnp.einsum("ij,nkj->nki", F, ref.nodes).at[:, 0].add(c)
    kin = kinematics(X, ref)
    assert np.max(np.abs(kin.beta)) < 1e-12  # (43)
    np.testing.assert_allclose(kin.F, np.broadcast_to(F, kin.F.shape), atol=1e-13)  # (44)
    el = ref.elements
    dV = np.asarray(el.dhalf * el.volume)
    C = F.T @ F
    W = float(MAT(jnp.asarray(C)))
    # Psi = 0: the energy is exactly the 3-D energy of the element volume
    np.testing.assert_allclose(energies(rod, X), dV * W, rtol=1e-12, atol=1e-12 * np.max(dV) * abs(W))
    tau = mooney_rivlin_kirchhoff(F, float(MAT.bulk), float(MAT.mu))  # J T*
    t = np.asarray(couples(rod, X))
    # (C.11): d^{1/2} T = J V D^{1/2} T*, t^4 = 2 m F dSigma/dC V^1 = D^{1/2}V (J T*) F^{-T} V^1
    dT = np.einsum("nai,naj->nij", t[:, 1:], np.asarray(cj.element_directors(X, el.length))[:, 1:])
    assert relerr(dT, dV[:, None, None] * tau) < 1e-10
    FinvT = np.linalg.inv(F).T
    t45 = dV[:, None, None] * np.einsum("ij,jk,nak->nai", tau, FinvT, np.asarray(el.v_alpha))
    assert np.max(np.abs(t[:, 4:] - t45)) < 1e-10 * np.max(np.abs(dT))


# ----------------------------------------------------------------------------- closed forms


def _one_element(H=0.1, W=0.1, L=1.0, k=0.001):
    ref = cj.straight_rod(1, L, H, W)
    return ref, cj.make_rod(ref, MAT, k=k)


@pytest.mark.parametrize("eps3", np.linspace(-0.3, 0.3, 7))
def test_uniaxial_stress_state_is_in_equilibrium(eps3):
    """(81)-(87): the closed-form uniaxial state balances the end forces (85)."""
    ref, rod = _one_element()
    K, mu = float(MAT.bulk), float(MAT.mu)
    l1, P_A = uniaxial_closed_form(eps3, K, mu)
    P = P_A * 0.01
    e = np.eye(3)
    X = jnp.array([[0 * e[0], l1 * e[0], l1 * e[1]], [(1 + eps3) * e[2], l1 * e[0], l1 * e[1]]])
    f = np.asarray(forces(rod, X))
    expected = np.zeros((2, 3, 3))
    expected[0, 0] = -P * e[2]  # m_1^0 = -P e3 (85)
    expected[1, 0] = P * e[2]
    # brentq solves (87) to 1e-15; forces scale as E A, so 1e-10 of E A is round-off
    assert np.max(np.abs(f - expected)) < 1e-10 * float(MAT.young) * 0.01


def bending_closed_form(beta, H, W, L, K, mu, E):
    k1 = E * H**2 / (12 * L**2)
    t = np.tan(beta / 2)

    def eqs(z):
        lb, l3 = z
        J = lb * lb * l3
        return [
            K * (J - 1) + J ** (-2 / 3) * mu * (lb**2 - l3**2) / 3,
            K * (J - 1) - 2 / 3 * J ** (-2 / 3) * mu * (lb**2 - l3**2) - 4 * k1 * lb**2 * t**2 / l3**2,
        ]

    lb, l3 = fsolve(eqs, [1.0, 1.0], xtol=1e-13)
    M = 2 * L * H * W * k1 * lb**2 * t / l3**2  # (96), V = L H W
    return lb, l3, M


@pytest.mark.parametrize("beta", [0.05, 0.3, 0.8])
@pytest.mark.parametrize("H", [0.01, 0.2])
def test_pure_bending_state_is_in_equilibrium(beta, H):
    """(90)-(96): the bent element with the closed-form stretches balances the couples (94)."""
    W, L = 0.1, 1.0
    ref, rod = _one_element(H=H, W=W, L=L)
    K, mu, E = float(MAT.bulk), float(MAT.mu), float(MAT.young)
    lb, l3, M = bending_closed_form(beta, H, W, L, K, mu, E)
    e1, e2, e3 = np.eye(3)
    l1 = lb / np.cos(beta / 2)
    X = jnp.array(
        [
            [0 * e1, l1 * e1, lb * e2],
            [l3 * L * (np.sin(beta / 2) * e1 + np.cos(beta / 2) * e3),
             l1 * (np.cos(beta) * e1 - np.sin(beta) * e3), lb * e2],
        ]
    )
    e3p = np.sin(beta / 2) * e1 + np.cos(beta / 2) * e3
    expected = np.zeros((2, 3, 3))
    expected[0, 1] = M / lb * e3p  # (94)
    expected[1, 1] = -M / lb * e3p
    f = np.asarray(forces(rod, X))
    assert np.max(np.abs(f - expected)) < 1e-9 * max(M, float(MAT.young) * H * W * 1e-3)


def torsion_closed_form(gamma, H, L, K, mu):
    k3 = mu * H * H * float(cj.torsion_function(1.0)) / (3 * L**2)
    t = np.tan(gamma / 2)

    def eqs(z):
        lb, l3 = z
        J = lb * lb * l3
        return [
            K * (J - 1) + J ** (-2 / 3) * mu * (lb**2 - l3**2) / 3 - 2 * k3 * t**2,
            K * (J - 1) - 2 / 3 * J ** (-2 / 3) * mu * (lb**2 - l3**2),
        ]

    lb, l3 = fsolve(eqs, [1.0, 1.0], xtol=1e-13)
    return lb, l3, 2 * L * H * H * k3 * t  # (112)


@pytest.mark.parametrize("gamma", [0.05, 0.4, 1.0])
def test_pure_torsion_state_is_in_equilibrium(gamma):
    """(106)-(112): the twisted element with the closed-form stretches balances (110)."""
    H = L = 0.1
    ref, rod = _one_element(H=H, W=H, L=L)
    K, mu = float(MAT.bulk), float(MAT.mu)
    lb, l3, T = torsion_closed_form(gamma, H, L, K, mu)
    e1, e2, e3 = np.eye(3)
    l1 = lb / np.cos(gamma / 2)
    X = jnp.array(
        [
            [0 * e1, l1 * e1, l1 * e2],
            [l3 * L * e3, l1 * (np.cos(gamma) * e1 + np.sin(gamma) * e2),
             l1 * (-np.sin(gamma) * e1 + np.cos(gamma) * e2)],
        ]
    )
    e1p = np.cos(gamma / 2) * e1 + np.sin(gamma / 2) * e2
    e2p = -np.sin(gamma / 2) * e1 + np.cos(gamma / 2) * e2
    expected = np.zeros((2, 3, 3))
    expected[0, 1], expected[0, 2] = -T / (2 * lb) * e2p, T / (2 * lb) * e1p  # (110)
    expected[1, 1], expected[1, 2] = T / (2 * lb) * e2p, -T / (2 * lb) * e1p
    f = np.asarray(forces(rod, X))
    assert np.max(np.abs(f - expected)) < 1e-9 * max(T, float(MAT.young) * H * H * 1e-3)


# ----------------------------------------------------------------------------- constants


def test_torsion_function_series_and_symmetry():
    # g(1) = 0.42173... (Saint-Venant square: I_p = 0.1406 H^4)
    assert abs(float(cj.torsion_function(1.0)) - 0.4217310448654611) < 1e-13
    for eta in [0.1, 0.25, 0.5, 0.8]:
        # evaluate the raw series on both sides of 1: (115) holds to round-off only with
        # the corrected leading factor eta (see torsion_function's docstring).
        k = 2.0 * np.arange(1, 20001) - 1
        raw = lambda e: e * (1 - 192 * e / np.pi**5 * np.sum(np.tanh(k * np.pi / (2 * e)) / k**5))
        assert abs(raw(eta) - raw(1 / eta)) < 1e-12
        assert abs(float(cj.torsion_function(eta)) - raw(eta)) < 1e-13
        assert float(cj.torsion_function(1 / eta)) == float(cj.torsion_function(eta))
    # thin strip limit: I_p -> (1/3) W H^3, i.e. g -> eta (1 - 0.630 eta)
    assert abs(float(cj.torsion_function(0.01)) - 0.01 * (1 - 0.6302 * 0.01)) < 1e-6


def test_paper_and_galerkin_constants():
    ref = cj.straight_rod(4, 1.0, 0.1, 0.05)
    psi = cj.paper_constants(ref, MAT, 0.001)
    L = 0.25
    E, mu = float(MAT.young), float(MAT.mu)
    g = float(cj.torsion_function(2.0))
    expected = [E * 0.01 / (12 * L**2), E * 0.0025 / (12 * L**2), mu * 0.005 * g / (3 * L**2),
                0.001 * mu * 0.01 / L**2, 0.001 * mu * 0.0025 / L**2, 0.001 * mu * 0.005 / L**2, 0, 0]
    np.testing.assert_allclose(psi.k[0], expected, rtol=1e-14)
    gal = cj.galerkin_constants(ref, MAT)
    K = float(MAT.bulk)
    np.testing.assert_allclose(gal.k[0, 6], (K - 2 * mu / 3) / 6, rtol=1e-14)  # k7 (D.10)
    np.testing.assert_allclose(gal.k[0, 5], mu * (4 + 0.16 + 0.04) / 12, rtol=1e-14)  # k6


@pytest.mark.parametrize("name", ["straight", "helix"])
def test_quadratic_psi_extension_point_reproduces_eq_65(name):
    """(67): the K^{ab} tensors give the same energy and forces as (65), k7, k8 included."""
    ref = references()[name]
    rng = np.random.default_rng(5)
    ks = jnp.asarray(rng.uniform(1e5, 1e7, size=(ref.n_elements, 8)))
    rod_a = cj.make_rod(ref, MAT, constants=cj.PaperPsi(ks))
    rod_b = cj.make_rod(ref, MAT, constants=rod_a.psi.as_quadratic(ref))
    X = perturbed(ref, rng, 0.05)
    assert relerr(energy(rod_b, X), energy(rod_a, X)) < 1e-12
    assert relerr(forces(rod_b, X), forces(rod_a, X)) < 1e-10


def test_other_materials_plug_in():
    ref = cj.straight_rod(2, 1.0, 0.1, 0.1)
    for mat in (cj.NeoHookean(1e9, 0.3), cj.StVenantKirchhoff(1e9, 0.3)):
        rod = cj.make_rod(ref, mat)
        rng = np.random.default_rng(0)
        F = random_stretch(rng, 0.2)
        X = jnp.einsum("ij,nkj->nki", F, ref.nodes)
        e = float(energy(rod, X))
        assert abs(e - float(mat(jnp.asarray(F.T @ F))) * 0.01) < 1e-12 * abs(e)
        # small strain: all three laws share the linear moduli, hence the same k1
        np.testing.assert_allclose(rod.psi.k[:, 0], cj.make_rod(ref, MAT.__class__(1e9, 0.3)).psi.k[:, 0])


# ----------------------------------------------------------------------------- inertia


def test_free_free_element_bending_frequency_equals_bernoulli_euler():
    """Paper inertia: the single element's symmetric bending frequency is (132) to 1e-8."""
    import scipy.linalg

    H, W, L = 0.1, 0.08, 1.0
    ref, rod = _one_element(H=H, W=W, L=L)
    Kmat = np.asarray(jax.hessian(lambda x: cj.strain_energy(rod, x.reshape(2, 3, 3)))(ref.nodes.reshape(-1)))
    Mmat = np.asarray(cj.mass_operator(rod).as_dense())
    w2, vecs = scipy.linalg.eigh(Kmat, Mmat)
    p = np.zeros((2, 3, 3))
    p[0, 1, 2], p[1, 1, 2] = 1.0, -1.0  # d1*_1 + e3, d1*_2 - e3: symmetric bending (125)
    p = p.reshape(-1)
    overlap = np.abs(vecs.T @ Mmat @ p)
    j = int(np.argmax(overlap))
    assert overlap[j] / np.sqrt(p @ Mmat @ p) > 1 - 1e-10  # p is an eigenvector
    E, rho = float(MAT.young), float(rod.density)
    omega_be2 = E * H**2 / (12 * rho) * (cj.BEAM_FREE_FREE_K / L) ** 4  # (132)
    assert abs(w2[j] / omega_be2 - 1) < 1e-8


def test_beam_constant_K_solves_eq_133():
    K = cj.BEAM_FREE_FREE_K
    assert abs(np.cos(K) * np.cosh(K) - 1) < 1e-12


@pytest.mark.parametrize("preset", cj.INERTIA_PRESETS)
def test_mass_operator_structured_matches_dense_and_solves(preset):
    ref = cj.helix_rod(5, radius=0.2, pitch=0.3, turns=0.6, height=0.05, width=0.03)
    rod = cj.make_rod(ref, MAT, inertia=preset)
    M = cj.mass_operator(rod)
    rng = np.random.default_rng(7)
    A = jnp.asarray(rng.normal(size=(6, 3, 3)))
    dense = np.asarray(M.as_dense())
    assert np.max(np.abs(dense - dense.T)) < 1e-14 * np.max(np.abs(dense))
    assert np.min(np.linalg.eigvalsh(dense)) > 0
    assert relerr(M.mv(A).reshape(-1), dense @ np.asarray(A).reshape(-1)) < 1e-13
    assert relerr(M.solve(M.mv(A)), A) < 1e-10
    # kinetic energy 1/2 Xdot.M Xdot equals the element sum (11a) over w_i of (70)
    d = np.asarray(cj.element_directors(A, ref.elements.length))
    Ke = 0.5 * np.einsum("n,nij,nik,njk->", np.asarray(rod.mass), np.asarray(rod.inertia), d, d)
    assert relerr(0.5 * np.asarray(A).reshape(-1) @ dense @ np.asarray(A).reshape(-1), Ke) < 1e-12
    if preset == "diagonal":
        straight = cj.make_rod(cj.straight_rod(4), MAT, inertia="diagonal")
        np.testing.assert_allclose(cj.mass_operator(straight).upper, 0.0, atol=1e-12)  # (150)


# ----------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    "call, field",
    [
        (lambda: cj.straight_rod(0), "n_elements"),
        (lambda: cj.straight_rod(2, height=0.0), "height"),
        (lambda: cj.straight_rod(2, width=-1.0), "width"),
        (lambda: cj.straight_rod(2, length=0.0), "length"),
        (lambda: cj.MooneyRivlin(nu=0.5), "nu"),
        (lambda: cj.MooneyRivlin(nu=-1.0), "nu"),
        (lambda: cj.MooneyRivlin(mu=0.0), "mu"),
        (lambda: cj.make_rod(cj.straight_rod(2), k=-1.0), "k"),
        (lambda: cj.make_rod(cj.straight_rod(2), inertia="lumped"), "inertia"),
        (lambda: cj.straight_rod(2, node_positions=[0, 0.6, 0.5]), "increasing"),
    ],
)
def test_bad_input_raises_value_error_naming_the_field(call, field):
    with pytest.raises(ValueError, match=field):
        call()


def test_left_handed_reference_is_rejected():
    nodes = np.asarray(cj.straight_rod(2).nodes).copy()
    nodes[:, [1, 2]] = nodes[:, [2, 1]]  # swap d1*, d2*: D^{1/2} = -1
    with pytest.raises(ValueError, match=r"D\^\{1/2\}"):
        cj.ReferenceRod(nodes, 0.1, 0.1)


def test_inverted_element_gives_inf_energy_not_nan():
    ref, rod = _one_element()
    X = ref.nodes.at[1, 0, 2].set(-0.5)  # d3 flips: J < 0
    assert np.isposinf(float(energy(rod, X)))
    g = np.asarray(forces(rod, X))
    assert not np.any(np.isnan(g))


# ----------------------------------------------------------------------------- properties


@settings(max_examples=20, deadline=None)
@given(
    H=st.floats(0.01, 0.5),
    W=st.floats(0.01, 0.5),
    stretch=st.floats(0.0, 0.3),
    seed=st.integers(0, 2**31 - 1),
)
def test_property_invariants_over_sections_stretches_rotations(H, W, stretch, seed):
    ref = cj.straight_rod(3, 1.0, H, W)
    rod = cj.make_rod(ref, MAT)
    rng = np.random.default_rng(seed)
    F = random_stretch(rng, stretch)
    Xh = jnp.einsum("ij,nkj->nki", F, ref.nodes)
    # patch test: homogeneous -> Psi = 0 and energy = 3-D energy
    e_h = float(energy(rod, Xh))
    W3 = float(MAT(jnp.asarray(F.T @ F))) * H * W
    assert abs(e_h - W3) <= 1e-11 * max(abs(W3), 1e-3 * float(MAT.mu) * H * W)
    # SRBM on an inhomogeneous state
    X = Xh + 0.02 * jnp.asarray(rng.normal(size=Xh.shape))
    Q = random_rotation(rng)
    Xq = jnp.einsum("ij,nkj->nki", Q, X)
    assert relerr(energy(rod, Xq), energy(rod, X)) < 1e-10
    t = np.asarray(couples(rod, X))
    d = np.asarray(cj.element_directors(X, ref.elements.length))
    torque = np.sum(np.cross(d[:, 1:], t[:, 1:]), axis=1)
    assert np.max(np.abs(torque)) < 1e-11 * np.max(np.abs(t[:, 1:]))


def test_notebook_element_and_homogeneous_runs():
    # last in this module: it reuses the programs compiled by the tests above
    run_notebook("element_and_homogeneous")
