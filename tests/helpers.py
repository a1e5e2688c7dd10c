"""Independent NumPy oracles and small utilities shared by the tests.

The oracles use nothing of the library's kinematics: they recompute ``F``, ``beta``,
``kappa`` and the paper's explicit force formulas from scratch.  The problem builders at the
end (the hairpin) use the public API.
"""

import numpy as np
from scipy.optimize import brentq
from scipy.spatial.transform import Rotation
from scipy.special import ellipe, ellipeinc, ellipk, ellipkinc

import cosserat_jax as cj


def random_rotation(rng):
    return Rotation.random(random_state=rng).as_matrix()


def random_stretch(rng, amount=0.2):
    """A random F with det F > 0: rotation times symmetric positive stretch."""
    A = rng.normal(size=(3, 3)) * amount
    U = np.eye(3) + 0.5 * (A + A.T)
    w, v = np.linalg.eigh(U)
    U = v @ np.diag(np.clip(w, 0.5, None)) @ v.T
    return random_rotation(rng) @ U


def element_directors_np(x1, x2, L):
    """(69) for one element from nodal triples (3, 3)."""
    return np.array(
        [
            0.5 * (x1[0] + x2[0]),
            0.5 * (x1[1] + x2[1]),
            0.5 * (x1[2] + x2[2]),
            (x2[0] - x1[0]) / L,
            (x2[1] - x1[1]) / L,
            (x2[2] - x1[2]) / L,
        ]
    )


def paper_couples_np(d, D, L, dV, Valpha, K, mu, k):
    """t^1..t^5 from the explicit formulas (64) and (37) (with the d^{1/2} T slip fixed).

    d, D: (6, 3) present and reference element directors; dV = D^{1/2} V; k = (k1..k6).
    Returns (t (5, 3) for i = 1..5, T (3, 3)).
    """
    dm = np.stack([d[1], d[2], d[3]], 1)
    Dm = np.stack([D[1], D[2], D[3]], 1)
    Drec = np.linalg.inv(Dm)  # rows D^i
    F = dm @ Drec
    Finv = np.linalg.inv(F)
    drec = np.linalg.inv(dm)  # rows d^i
    beta = np.array([Finv @ d[4] - D[4], Finv @ d[5] - D[5]])
    kap = L * beta @ Drec.T  # kap[a, i] = L D^i . beta_a
    w1 = 0.5 * (kap[0, 1] - kap[1, 0])
    w2 = 0.5 * (kap[0, 1] + kap[1, 0])
    Fb = F @ (np.eye(3) + np.outer(beta[0], Valpha[0]) + np.outer(beta[1], Valpha[1]))
    Jb = np.linalg.det(Fb)
    Cb = Fb.T @ Fb
    Bb = Fb @ Fb.T * Jb ** (-2 / 3)
    dhalf = np.linalg.det(dm)
    dT = dV * K * (Jb - 1) * np.eye(3) + dV * mu * (Bb - np.trace(Bb) / 3 * np.eye(3))
    FbinvT = np.linalg.inv(Fb).T
    hom = lambda Va: dV * K * (Jb - 1) * FbinvT @ Va + dV * mu * Jb ** (-2 / 3) * (
        Fb - np.trace(Cb) / 3 * FbinvT
    ) @ Va
    k1, k2, k3, k4, k5, k6 = k[:6]
    t4 = hom(Valpha[0]) + L * dV * (
        k4 * kap[0, 0] * drec[0] + 0.5 * (k3 * w1 + k6 * w2) * drec[1] + k1 * kap[0, 2] * drec[2]
    )
    t5 = hom(Valpha[1]) + L * dV * (
        0.5 * (-k3 * w1 + k6 * w2) * drec[0] + k5 * kap[1, 1] * drec[1] + k2 * kap[1, 2] * drec[2]
    )
    M = dT - np.outer(t4, d[4]) - np.outer(t5, d[5])
    t123 = np.array([M @ drec[i] for i in range(3)])
    return np.concatenate([t123, [t4, t5]]), dT / dhalf


def mooney_rivlin_kirchhoff(F, K, mu):
    """J T* for the Mooney-Rivlin law (58): K (J-1) I + mu J^{-2/3} dev(B)."""
    J = np.linalg.det(F)
    B = F @ F.T
    return K * (J - 1) * np.eye(3) + mu * J ** (-2 / 3) * (B - np.trace(B) / 3 * np.eye(3))


def relerr(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300)


REPO = __import__("pathlib").Path(__file__).parent.parent
TESTS = REPO / "tests"
NOTEBOOK_DIR = REPO / "notebooks"


def run_notebook(name, **parameters):
    """Run the code cells of ``notebooks/<name>.ipynb`` top to bottom in this process, in one
    namespace (what a kernel does), without touching the stored notebook.  The notebook's
    parameter cell (the code cell tagged ``parameters``, papermill's convention) runs first;
    then `parameters` replace its values (each must be one it defines), so the suite runs the
    notebooks at small sizes.  Each notebook runs at the end of the test module that checks
    the same computations at the same shapes, so it reuses that module's traced and
    compiled programs: a fresh kernel per notebook spent 40-170 s each compiling them again.
    ``python notebooks/execute.py`` runs them at full size in real kernels."""
    import json

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = NOTEBOOK_DIR / f"{name}.ipynb"
    cells = [c for c in json.loads(path.read_text())["cells"] if c["cell_type"] == "code"]
    assert cells, f"{path.name} has no code"
    assert "parameters" in cells[0].get("metadata", {}).get("tags", []), f"{path.name}: no parameter cell first"
    namespace = {"__name__": "__main__"}
    try:
        for i, c in enumerate(cells):
            try:
                exec(compile("".join(c["source"]), f"{path.name}[cell {i}]", "exec"), namespace)  # noqa: S102 (a kernel's job)
            except Exception as e:
                raise AssertionError(f"{path.name}, code cell {i} failed: {type(e).__name__}: {e}") from e
            if i == 0:
                unknown = set(parameters) - set(namespace)
                assert not unknown, f"{path.name} has no parameter(s) {sorted(unknown)}"
                namespace.update(parameters)
    finally:
        plt.close("all")
    return namespace


def figure_summary():
    """``docs/figures/summary.json``, the key numbers of the committed figures
    (`cosserat-jax figures --out docs/figures`).  The tests that check a quantity also
    check that the summary holds the value they computed: one source of truth, and a
    change of the model's numbers fails until the figures are regenerated."""
    import json

    return json.loads((NOTEBOOK_DIR.parent / "docs" / "figures" / "summary.json").read_text())


def uniaxial_closed_form(eps3, K, mu):
    """(87): lambda_1 from the lateral equation, then P/A."""
    l3 = 1 + eps3

    def lateral(l1):
        J = l1**2 * l3
        return K * (J - 1) + J ** (-2 / 3) * mu * (l1**2 - l3**2) / 3

    l1 = brentq(lateral, 0.3, 3.0, xtol=1e-15, rtol=1e-15)
    J = l1**2 * l3
    P_A = (K * (J - 1) + 2 / 3 * J ** (-2 / 3) * mu * (l3**2 - l1**2)) / l3
    return l1, P_A


def exact_vertical_elastica(q):
    """Elliptic-integral solution of theta'' + q cos theta = 0, theta(0)=0, theta'(1)=0."""
    p = np.sqrt(q)

    def length_residual(thL):
        k = np.sqrt((1 + np.sin(thL)) / 2)
        phi0 = np.arcsin(1 / (np.sqrt(2) * k))
        return (ellipk(k**2) - ellipkinc(phi0, k**2)) / p - 1.0

    thL = brentq(length_residual, 1e-9, np.pi / 2 - 1e-12, xtol=1e-15)
    k = np.sqrt((1 + np.sin(thL)) / 2)
    phi0 = np.arcsin(1 / (np.sqrt(2) * k))
    x3 = np.sqrt(2 * np.sin(thL)) / p
    x1 = (p - 2 * (ellipe(k**2) - ellipeinc(phi0, k**2))) / p
    return x1, x3, thL, np.sqrt(2 * np.sin(thL)) * p


def steel_cantilever_spec(rho_inf: float = 0.9) -> dict:
    """The problem file of the dynamics CLI tests: a steel cantilever (N = 4, 1 m, 5 cm
    square) released from its static deflection under a 200 N end force (the load history
    drops the force to zero over the first 0.5 ms step), 20 ms of generalized-alpha."""
    return {
        "geometry": {"kind": "straight", "length": 1.0},
        "section": {"height": 0.05, "width": 0.05},
        "material": {"E": 2e11, "G": 8e10, "density": 7800.0},
        "constants": {"k": 0.1},
        "elements": 4,
        "ends": {"start": "clamped", "end": "free"},
        "loads": {"end_force": [200.0, 0.0, 0.0]},
        "dynamics": {"t1": 0.02, "dt": 5e-4, "method": "generalized-alpha", "rho_inf": rho_inf, "save_dt": 2e-3,
                     "load_history": [[0.0, 1.0], [5e-4, 0.0]], "start": "equilibrium"},
    }


# the square section of the hairpin (test_contact_statics, test_bordered)
HAIRPIN_H = 0.01


def hairpin(nl=12, nc=8, ell=0.3, rho=0.01):
    """Two legs of length ell, 2 rho apart (centre lines), joined over the top by a half
    circle: nodes (2 nl + nc + 1, 3)."""
    z = np.linspace(0, ell, nl + 1)
    phi = np.linspace(np.pi, 0, nc + 1)[1:-1]
    arc = np.stack([rho + rho * np.cos(phi), 0 * phi, ell + rho * np.sin(phi)], 1)
    return np.concatenate([np.stack([0 * z, 0 * z, z], 1), arc, np.stack([0 * z + 2 * rho, 0 * z, z[::-1]], 1)])


def pressed_hairpin(nl=12, nc=8, ell=0.3, rho=0.01, **contact_options):
    """The hairpin's legs pressed together by tip forces (rod, boundary, contact, F)."""
    pts = hairpin(nl, nc, ell, rho)
    d1 = np.tile([0, 1.0, 0], (len(pts), 1))
    rod = cj.make_rod(cj.sampled_rod(pts, d1, HAIRPIN_H, HAIRPIN_H), k=0.1)
    EI = float(cj.bending_stiffness(rod))
    F = 24 * EI * rho / ell**2  # each leg alone would swing 2.4 rho: the tips meet at 0.5 rho
    contact = cj.Contact(self_contact=True, d_hat=1e-4, **contact_options)
    b = cj.Boundary.free(rod.reference)
    for i in range(nl, nl + nc + 1):  # the bend held: two cantilevers 2 rho apart
        b = b.clamp(i)
    # in plane: out of it the pressed tips slip past each other (the tangent has a negative
    # eigenvalue there, which the load stepping stops at)
    for i in range(rod.n_elements + 1):
        b = b.fix(i, "d0", "y")
    return rod, b.load(0, "d0", [F, 0, 0]).load(-1, "d0", [-F, 0, 0]).with_contact(contact), contact, F
