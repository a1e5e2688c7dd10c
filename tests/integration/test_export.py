"""Issue 7: export of deformed shapes (npz, VTK PolyData) and the 3-D plot."""

import xml.etree.ElementTree as ET

import numpy as np
import pytest

import cosserat_jax as cj
from cosserat_jax import io as export
from cosserat_jax.figures.plotting import plot_rod_3d


@pytest.fixture(scope="module")
def helix():
    ref = cj.helix_rod(6, radius=0.1, pitch=0.05, turns=1.0, height=0.02, width=0.01)
    return ref, np.asarray(ref.nodes)


def test_section_corners_are_the_section_rectangle(helix):
    _, X = helix
    c = export.section_corners(X, 0.02, 0.01)
    assert c.shape == (7, 4, 3)
    np.testing.assert_allclose(c.mean(axis=1), X[:, 0], atol=1e-15)  # centred on d0*
    # sides H and W along the (orthonormal) d1*, d2*: the rectangle's edges and diagonal
    np.testing.assert_allclose(np.linalg.norm(c[:, 0] - c[:, 1], axis=1), 0.02, rtol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(c[:, 1] - c[:, 2], axis=1), 0.01, rtol=1e-12)
    # counter-clockwise about the tangent d1* x d2*
    n = np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 1])
    assert np.all(np.einsum("ni,ni->n", n, np.cross(X[:, 1], X[:, 2])) > 0)
    with pytest.raises(ValueError, match="X must have shape"):
        export.section_corners(np.zeros((3, 3)), 1, 1)


def test_npz_round_trip_with_a_batch(tmp_path, helix):
    _, X = helix
    Xs = np.stack([X, 2 * X])
    p = export.save_npz(tmp_path / "shape.npz", Xs, 0.02, 0.01, lam=np.array([0.0, 1.0]))
    z = np.load(p)
    np.testing.assert_array_equal(z["centroids"], Xs[:, :, 0])
    np.testing.assert_array_equal(z["directors"], Xs[:, :, 1:])
    assert z["corners"].shape == (2, 7, 4, 3) and z["faces"].shape == (2 + 4 * 6, 4)
    assert float(z["height"]) == 0.02 and list(z["lam"]) == [0.0, 1.0]


def _volume(pts, quads):
    """Enclosed volume by the divergence theorem over the quads split into triangles."""
    tri = lambda a, b, c: np.dot(pts[a], np.cross(pts[b], pts[c])) / 6
    return sum(tri(f[0], f[1], f[2]) + tri(f[0], f[2], f[3]) for f in quads)


def test_vtp_is_a_closed_outward_surface(tmp_path, helix):
    _, X = helix
    p = export.save_vtp(tmp_path / "shape.vtp", X, 0.02, 0.01)
    root = ET.parse(p).getroot()
    assert root.get("type") == "PolyData"
    piece = root.find("PolyData/Piece")
    n_pts, n_polys = int(piece.get("NumberOfPoints")), int(piece.get("NumberOfPolys"))
    arrays = {a.get("Name"): np.array(a.text.split(), float) for a in root.iter("DataArray")}
    pts = arrays["Points"].reshape(-1, 3)
    conn = arrays["connectivity"].astype(int).reshape(-1, 4)
    assert (n_pts, n_polys) == (28, 26) and len(pts) == n_pts and len(conn) == n_polys
    np.testing.assert_allclose(pts, export.section_corners(X, 0.02, 0.01).reshape(-1, 3), rtol=1e-15)
    # closed: every edge is shared by exactly two faces, traversed in opposite directions
    edges = [(a, b) for f in conn for a, b in zip(f, np.roll(f, -1))]
    assert sorted(edges) == sorted((b, a) for a, b in edges)
    # outward: the divergence theorem gives a positive enclosed volume only for outward
    # normals; for a straight rod it is exactly L H W
    assert _volume(pts, conn) > 0
    straight = np.asarray(cj.straight_rod(3, 0.7, 0.02, 0.01).nodes)
    p2 = export.save_vtp(tmp_path / "straight.vtp", straight, 0.02, 0.01)
    a2 = {a.get("Name"): np.array(a.text.split(), float) for a in ET.parse(p2).getroot().iter("DataArray")}
    vol = _volume(a2["Points"].reshape(-1, 3), a2["connectivity"].astype(int).reshape(-1, 4))
    assert vol == pytest.approx(0.7 * 0.02 * 0.01, rel=1e-12)
    assert arrays["element"].shape == (26,) and arrays["node"].shape == (28,)
    with pytest.raises(ValueError, match="one state"):
        export.save_vtp(tmp_path / "x.vtp", np.stack([X, X]), 0.02, 0.01)


def test_plot_rod_3d_draws_centerline_sections_and_frames(tmp_path, helix):
    _, X = helix
    ax = plot_rod_3d(X, 0.02, 0.01)
    assert len(ax.lines) == 1 + 7  # centroid line and the seven section outlines
    assert len(ax.collections) == 2  # the d1*, d2* arrows
    np.testing.assert_allclose(ax.lines[0].get_data_3d()[2], X[:, 0, 2])
    out = tmp_path / "rod.png"
    plot_rod_3d(X, 0.02, 0.01, path=out)
    assert out.stat().st_size > 1000


def test_importing_the_drawings_keeps_the_callers_backend():
    # a notebook's inline backend must survive `from cosserat_jax.figures.plotting import ...`
    # (it once forced Agg at import, and the 3-D tutorial's plots went missing)
    import subprocess
    import sys

    code = ("import matplotlib; matplotlib.use('svg'); import cosserat_jax.figures.plotting; "
            "print(matplotlib.get_backend())")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0 and out.stdout.strip() == "svg", out.stderr[-1000:]
