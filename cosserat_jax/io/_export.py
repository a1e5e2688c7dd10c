"""Deformed shapes to files: NumPy ``.npz`` and VTK PolyData ``.vtp`` (ParaView).

Each cross-section is drawn as the quadrilateral ``d0* +- (H/2) d1* +- (W/2) d2*`` (the
element region of (77) at the node); consecutive sections are joined by the four side faces.
The ``.vtp`` writer is plain XML (no VTK installation needed); ParaView opens it directly.
"""

import pathlib

import numpy as np

__all__ = [
    "save_npz",
    "save_vtp",
    "section_corners",
]

# corner order around a section: (+d1, +d2), (-d1, +d2), (-d1, -d2), (+d1, -d2)
_SIGNS = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], float)


def section_corners(X, height, width) -> np.ndarray:
    """Corners of every section quadrilateral.

    Arguments:
        X: nodal directors (..., N+1, 3, 3) [m, -].
        height, width: reference section sizes ``H`` (along ``d1*``), ``W`` (along ``d2*``) [m].

    Returns:
        (..., N+1, 4, 3) corner positions [m], counter-clockwise about ``d1* x d2*``.
    """
    X = np.asarray(X, float)
    if X.ndim < 3 or X.shape[-2:] != (3, 3):
        raise ValueError(f"X must have shape (..., N+1, 3, 3), got {X.shape}")
    half = np.array([float(height), float(width)]) / 2
    offsets = np.einsum("ca,...nak->...nck", _SIGNS * half, X[..., 1:, :])
    return X[..., 0, None, :] + offsets


def _faces(n_nodes: int) -> np.ndarray:
    """(2 + 4 N, 4) corner indices: the two end sections, then the side faces."""
    n = n_nodes - 1
    base = 4 * np.arange(n)[:, None]
    sides = np.stack([np.stack([base[:, 0] + c, base[:, 0] + (c + 1) % 4,
                                base[:, 0] + 4 + (c + 1) % 4, base[:, 0] + 4 + c], -1)
                      for c in range(4)], axis=1).reshape(-1, 4)
    ends = np.array([[3, 2, 1, 0], [4 * n, 4 * n + 1, 4 * n + 2, 4 * n + 3]])
    return np.concatenate([ends, sides])


def save_npz(path, X, height, width, **extra) -> pathlib.Path:
    """Write shapes to ``path`` (``.npz``).

    Arrays: ``centroids`` (..., N+1, 3), ``directors`` (..., N+1, 2, 3) (``d1*, d2*``),
    ``corners`` (..., N+1, 4, 3), ``faces`` (2 + 4N, 4) indices into the flattened corners
    of one state, ``height``, ``width``; plus any ``extra`` arrays (e.g. ``lam``, ``ts``).
    ``X`` may carry leading batch axes (a load path, a trajectory).
    """
    X = np.asarray(X, float)
    corners = section_corners(X, height, width)
    path = pathlib.Path(path)
    np.savez(path, centroids=X[..., 0, :], directors=X[..., 1:, :], corners=corners,
             faces=_faces(X.shape[-3]), height=float(height), width=float(width),
             **{k: np.asarray(v) for k, v in extra.items()})
    return path


def _data_array(name, values, components):
    text = " ".join(repr(float(v)) if values.dtype.kind == "f" else str(int(v)) for v in values.reshape(-1))
    kind = "Float64" if values.dtype.kind == "f" else "Int64"
    return (f'<DataArray type="{kind}" Name="{name}" NumberOfComponents="{components}" '
            f'format="ascii">{text}</DataArray>')


def save_vtp(path, X, height, width) -> pathlib.Path:
    """Write one deformed shape as VTK XML PolyData (``.vtp``): the rod's surface made of
    the section quadrilaterals and side faces, with the cell data ``element`` (side faces:
    their element index; end sections: -1) and the point data ``node``.

    Arguments:
        X: nodal directors (N+1, 3, 3).
        height, width: ``H``, ``W`` [m].
    """
    X = np.asarray(X, float)
    if X.ndim != 3:
        raise ValueError(f"save_vtp writes one state: X must have shape (N+1, 3, 3), got {X.shape}")
    points = section_corners(X, height, width).reshape(-1, 3)
    faces = _faces(X.shape[0])
    n = X.shape[0] - 1
    element = np.concatenate([[-1, -1], np.repeat(np.arange(n), 4)])
    node = np.repeat(np.arange(n + 1), 4)
    xml = "\n".join([
        '<?xml version="1.0"?>',
        '<VTKFile type="PolyData" version="0.1" byte_order="LittleEndian">',
        "<PolyData>",
        (f'<Piece NumberOfPoints="{len(points)}" NumberOfVerts="0" NumberOfLines="0" '
         f'NumberOfStrips="0" NumberOfPolys="{len(faces)}">'),
        "<Points>", _data_array("Points", points, 3), "</Points>",
        "<Polys>", _data_array("connectivity", faces, 1),
        _data_array("offsets", 4 * np.arange(1, len(faces) + 1), 1), "</Polys>",
        '<CellData Scalars="element">', _data_array("element", element, 1), "</CellData>",
        '<PointData Scalars="node">', _data_array("node", node, 1), "</PointData>",
        "</Piece>", "</PolyData>", "</VTKFile>", "",
    ])
    path = pathlib.Path(path)
    path.write_text(xml)
    return path
