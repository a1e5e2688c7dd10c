"""Issue 10 (part): cross-sections beyond the rectangle, and materials given by (E, G)."""

import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import minimize_scalar

import cosserat_jax as cj
from cosserat_jax.io import ProblemFileError, parse_problem

E, G = 2.5e10, 1.0e10


class _DenseRule(cj.Section):
    """A section integrated by a dense rule instead of its four-point moment rule."""

    def quadrature(self):
        x, w = np.polynomial.legendre.leggauss(8)
        if self.shape == "rectangle":  # 8 x 8 Gauss over the rectangle
            a, b = 0.5 * float(self.height) * x, 0.5 * float(self.width) * x
            pts = np.stack(np.meshgrid(a, b, indexing="ij"), -1).reshape(-1, 2)
            wts = np.outer(0.5 * float(self.height) * w, 0.5 * float(self.width) * w).reshape(-1)
        else:  # ellipse: polar, Gauss in the radius, 24 equal angles (exact to degree 23)
            a1, a2 = 0.5 * float(self.height), 0.5 * float(self.width)
            r, wr = 0.5 * (x + 1), 0.5 * w
            phi = 2 * np.pi * np.arange(24) / 24
            R, P = np.meshgrid(r, phi, indexing="ij")
            pts = np.stack([a1 * R * np.cos(P), a2 * R * np.sin(P)], -1).reshape(-1, 2)
            wts = (np.outer(wr * r, np.full(24, 2 * np.pi / 24)) * a1 * a2).reshape(-1)
        return jnp.asarray(pts), jnp.asarray(wts)


def _dense(sec):
    return _DenseRule(sec.area, sec.I1, sec.I2, sec.J, sec.height, sec.width, sec.shape)


@pytest.mark.parametrize("section", [cj.Section.rectangle(0.1, 0.06), cj.Section.ellipse(0.05, 0.02)],
                         ids=["rectangle", "ellipse"])
@pytest.mark.parametrize("geometry", ["arc", "helix"])
def test_four_point_section_rule_is_exact(section, geometry):
    # The element integrals (C.9), (C.12), (B.1) of curved elements (where V^alpha and the
    # inertia couplings are non-zero) by the four-point moment rule equal those of a dense
    # rule over the true section (degree <= 3 integrands: exact to round-off).  For the
    # rectangle this is the paper's H x W region, so rectangle results are unchanged.
    build = {"arc": lambda s: cj.arc_rod(3, 0.5, np.pi / 2, section=s),
             "helix": lambda s: cj.helix_rod(3, radius=0.3, pitch=0.4, turns=0.5, section=s)}[geometry]
    fast, dense = build(section).elements, build(_dense(section)).elements
    L = float(fast.length[0])
    # round-off floors: V^alpha [m] can vanish by symmetry, so compare it on the element length
    for name, scale in (("volume", None), ("v_alpha", L), ("inertia", None)):
        a, b = np.asarray(getattr(fast, name)), np.asarray(getattr(dense, name))
        floor = 1e-14 * (np.max(np.abs(b)) if scale is None else scale)
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=floor, err_msg=name)


def test_section_presets_closed_forms():
    r, L = 0.03, 0.25
    rod = cj.make_rod(cj.straight_rod(4, 1.0, section=cj.Section.circle(r)), cj.MooneyRivlin.from_moduli(E, G))
    k = np.asarray(rod.psi.k[0])
    # (100) with I/A = r^2/4, (116) with J/A = r^2/2, (121) with 12 I/A = 3 r^2
    np.testing.assert_allclose(k[:6], [E * r**2 / 4 / L**2, E * r**2 / 4 / L**2, G * r**2 / 2 / L**2,
                                       1e-3 * G * 3 * r**2 / L**2, 1e-3 * G * 3 * r**2 / L**2,
                                       1e-3 * G * 3 * r**2 / L**2], rtol=1e-13)
    el = rod.reference.elements
    np.testing.assert_allclose(el.dhalf * el.volume, np.pi * r**2 * L, rtol=1e-14)
    y = np.asarray(rod.inertia[0])
    np.testing.assert_allclose(np.diag(y)[1:3], 12 * r**2 / 4 / np.pi**2, rtol=1e-14)  # (124) generalized
    np.testing.assert_allclose(y[4, 4], (L / cj.BEAM_FREE_FREE_K) ** 4, rtol=1e-14)  # (134)
    # the rectangle's constants are the paper's formulas
    H, W = 0.1, 0.06
    rect = cj.make_rod(cj.straight_rod(4, 1.0, H, W), cj.MooneyRivlin(G, 0.25)).psi.k[0]
    g = float(cj.torsion_function(H / W))
    np.testing.assert_allclose(rect[:6], [E * H**2 / 12 / L**2, E * W**2 / 12 / L**2, G * H * W * g / 3 / L**2,
                                          1e-3 * G * H**2 / L**2, 1e-3 * G * W**2 / L**2,
                                          1e-3 * G * H * W / L**2], rtol=1e-13)
    e = cj.Section.ellipse(0.04, 0.02)
    assert float(e.J) == pytest.approx(np.pi * 0.04**3 * 0.02**3 / (0.04**2 + 0.02**2), rel=1e-15)


@pytest.fixture(scope="module")
def responses():
    """Small-load tip deflections (loads along d1* and d2*) and the end twist under a
    torque, fully clamped straight rods, L = 1 m."""
    mat = cj.MooneyRivlin.from_moduli(E, G)
    out = {}
    for name, sec, ns in (("circle", cj.Section.circle(0.03), (8, 16)),
                          ("general", cj.Section.general(2.0e-3, 1.0e-6, 3.0e-7, 2.0e-7), (8,))):
        A, I1, I2, J = (float(getattr(sec, q)) for q in ("area", "I1", "I2", "J"))
        for n in ns:
            ref = cj.straight_rod(n, 1.0, section=sec)
            rod = cj.make_rod(ref, mat)
            row = []
            for d, I in ((0, I1), (1, I2)):
                P = 1e-6 * G * A  # linear regime: geometric nonlinearity ~ 1e-9
                b = cj.Boundary.free(ref).clamp(0).load(-1, "d0", P * np.eye(3)[d])
                X = cj.solve_equilibrium(rod, b, stepping=cj.LoadStepping(steps=1)).X
                row.append(float(X[-1, 0, d]) / (P / (3 * E * I) + P / (G * A)) - 1)
            T = 1e-6 * G * J
            b = cj.Boundary.free(ref).clamp(0).moment(-1, [0.0, 0.0, T])
            X = cj.solve_equilibrium(rod, b, stepping=cj.LoadStepping(steps=1)).X
            row.append(float(jnp.arctan2(X[-1, 1, 1], X[-1, 1, 0])) / (T / (G * J)) - 1)
            out[name, n] = row
    return out


def test_circle_and_general_sections_match_beam_theory(responses):
    # Timoshenko P L^3/(3 E I) + P L/(G A) (shear coefficient 1, as the paper's rectangle)
    # and Saint-Venant T L/(G J).  Measured: the tip error is -1/(4 N^2) times the bending
    # share (-3.9e-3 at N = 8, -9.75e-4 at 16, for every section: second order); the twist
    # is exact to round-off (uniform torsion is a homogeneous-curvature state).
    c8, c16 = responses["circle", 8], responses["circle", 16]
    for e8, e16 in zip(c8[:2], c16[:2]):
        assert -1.1e-3 < e16 < 0 and 3.8 < e8 / e16 < 4.2
    assert abs(c8[2]) < 1e-12 and abs(c16[2]) < 1e-12
    g = responses["general", 8]
    # I1 != I2: each direction bends with its own stiffness, to the same N = 8 error
    assert all(-4.2e-3 < e < -3.6e-3 for e in g[:2]) and abs(g[2]) < 1e-12


def test_materials_from_young_and_shear():
    m = cj.MooneyRivlin.from_moduli(E, G)
    assert float(m.nu) == pytest.approx(0.25, rel=1e-15) and float(m.young) == pytest.approx(E, rel=1e-15)
    assert isinstance(cj.NeoHookean.from_moduli(E, G), cj.NeoHookean)
    # incompressible G = E/3: penalty K = 1000 G, small-strain Young's modulus
    # 9 K G/(3 K + G) = E (1 - 1/3001); checked on the energy itself: uniaxial stress by
    # minimizing W over the lateral stretch, E_eff = d^2 W / d eps^2 (central differences
    # at eps = 1e-4: truncation ~1e-8 relative)
    inc = cj.MooneyRivlin.from_moduli(3 * G, G)

    def W_uniaxial(eps):
        f = lambda lat: float(inc(jnp.diag(jnp.array([lat**2, lat**2, (1 + eps) ** 2]))))
        return minimize_scalar(f, bracket=(1 - 0.6 * eps, 1.0), tol=1e-14).fun

    h = 1e-4
    E_eff = (W_uniaxial(h) - 2 * W_uniaxial(0.0) + W_uniaxial(-h)) / h**2
    assert E_eff == pytest.approx(3 * G * (1 - 1 / 3001), rel=1e-6)
    assert float(inc.young) == pytest.approx(3 * G * (1 - 1 / 3001), rel=1e-14)
    with pytest.raises(ValueError, match=r"young/shear must be in \(0, 3\]"):
        cj.MooneyRivlin.from_moduli(3.5 * G, G)
    with pytest.raises(ValueError, match="shear must be > 0"):
        cj.MooneyRivlin.from_moduli(E, -1.0)


def test_bad_sections_are_rejected():
    with pytest.raises(ValueError, match="radius"):
        cj.Section.circle(-1.0)
    with pytest.raises(ValueError, match="J must be <= I1 \\+ I2"):
        cj.Section.general(1e-3, 1e-7, 1e-7, 3e-7)
    with pytest.raises(ValueError, match="either height and width or section"):
        cj.ReferenceRod(cj.straight_rod(2).nodes, 0.1, 0.1, section=cj.Section.circle(0.05))


def test_problem_file_sections_and_moduli():
    spec = {"geometry": {"kind": "straight", "length": 1.0},
            "section": {"shape": "circle", "radius": 0.02},
            "material": {"E": E, "G": G}, "elements": 4, "ends": {"start": "clamped", "end": "free"}}
    p = parse_problem(spec)
    assert p.rod.reference.section.shape == "circle"
    assert float(p.rod.reference.area) == pytest.approx(np.pi * 0.02**2, rel=1e-15)
    assert float(p.rod.material.nu) == pytest.approx(0.25, rel=1e-15)
    bad = [({"shape": "circle", "diameter": 0.02}, "section: unknown key"),
           ({"shape": "ellipse", "semi_axes": [0.02]}, "section.semi_axes: expected"),
           ({"shape": "hexagon"}, "section.shape: expected one of")]
    for sec, msg in bad:
        with pytest.raises(ProblemFileError, match=msg):
            parse_problem({**spec, "section": sec})
    with pytest.raises(ProblemFileError, match="material: young/shear"):
        parse_problem({**spec, "material": {"E": 4 * G, "G": G}})
