"""Declarative problem files (JSON): geometry, section, material, constants, ends, loads.

A problem file is a JSON object with these keys (SI units; ``[..]`` optional, with defaults)::

    {"geometry": {"kind": "straight", "length": L}
               | {"kind": "arc", "radius": R, "angle_deg": A, ["plane": "xy"]}
               | {"kind": "helix", "radius": R, "pitch": p, "turns": n}
               | {"kind": "points", "points": [[x, y, z], ...], "d1": [[..], ...]}
               | {"kind": "points", "file": "samples.csv" | "samples.npy"},
     "section": {"height": H, "width": W}                       (rectangle)
              | {"shape": "circle", "radius": r}
              | {"shape": "ellipse", "semi_axes": [a1, a2]}
              | {"shape": "general", "area": A, "I1": I1, "I2": I2, "J": J, ["height"], ["width"]},
     "material": {"mu": mu, "nu": nu, ["density": 7800.0]} | {"E": E, "G": G, ["density"]},
     ["constants": {"k": 0.001}],
     "elements": N,
     "ends": {"start": END, "end": END},        END: "clamped" | "pinned" | "free"
     ["loads": {["end_force": [fx, fy, fz]], ["end_moment": [mx, my, mz]],
                ["gravity": [gx, gy, gz]]}],
     ["load_steps": 10]}

* ``straight``: along ``e3`` from the origin (`straight_rod`); ``arc``: starts at the
  origin with tangent along the plane's second axis and curves towards its first (for
  ``"xy"``: tangent ``+y``, centre ``(R, 0, 0)``; `arc_rod`); ``helix``: `helix_rod`;
  ``points``: sampled centroids and section directions ``d1*`` (`sampled_rod`; one node per
  sample, so ``elements`` must be the number of samples minus one), inline or from a file
  with six columns ``x y z d1x d1y d1z`` (CSV, ``#`` comments allowed, or ``.npy``; a
  relative path is taken from the problem file's folder).
* ``section``: the axes ``1``, ``2`` are ``d1*``, ``d2*``; ``I1 = int (theta^1)^2 dA``
  (`cosserat_jax.Section`); ``material``: ``E, G`` gives ``nu = E/(2G) - 1`` (``G = E/3``:
  the incompressible limit with a penalty bulk modulus, `AbstractMaterial.from_moduli`).
* ``clamped``: ``d0*, d1*, d2*`` all held (a full clamp, unlike the partial clamp (156) of
  Section 10); ``pinned``: ``d0*`` held, the section free to turn and deform; ``free``.
* ``end_force``: a dead force [N] on ``d0*`` of the last node; ``end_moment``: a moment [N m]
  on its section (`Boundary.moment`: conservative, about the fixed axis ``M/|M|``);
  ``gravity``: body force per unit mass [m/s^2]; all ramped with the load factor from 0 to 1
  in ``load_steps`` nominal (adaptive) increments.

Unknown keys are rejected, and every error names its key path (`ProblemFileError`).
"""

import json
import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .._boundary import Boundary
from .._model.energy import element_energies
from .._model.geometry import arc_rod, helix_rod, sampled_rod, straight_rod
from .._model.material import MooneyRivlin
from .._model.paper_values import DEFAULT_DENSITY, PAPER_K
from .._model.rod import Rod, make_rod
from .._model.section import Section
from .._postprocess import end_reactions, section_forces
from .._solution import StaticSolution
from .._solver.load_stepping import LoadStepping
from .._static import solve_equilibrium

__all__ = [
    "ENDS",
    "Problem",
    "ProblemFileError",
    "load_problem",
    "parse_problem",
    "solve_problem",
]

ENDS = ("clamped", "pinned", "free")
_TOP = {"geometry", "section", "material", "constants", "elements", "ends", "loads", "load_steps"}
_REQUIRED_TOP = {"geometry", "section", "material", "elements", "ends"}
_GEOMETRY = {"straight": ({"length"}, set()), "arc": ({"radius", "angle_deg"}, {"plane"}),
             "helix": ({"radius", "pitch", "turns"}, set()), "points": (set(), {"points", "d1", "file"})}


class ProblemFileError(ValueError):
    """A malformed problem file; the message names the key path and what was expected."""


def _fail(path, msg):
    raise ProblemFileError(f"problem file: {path}: {msg}")


def _object(value, path, required, optional=frozenset()):
    if not isinstance(value, dict):
        _fail(path, f"expected an object, got {type(value).__name__}")
    allowed = set(required) | set(optional)
    unknown = sorted(set(value) - allowed)
    if unknown:
        _fail(path, f"unknown key(s) {unknown} (allowed: {sorted(allowed)})")
    missing = sorted(set(required) - set(value))
    if missing:
        _fail(path, f"missing key(s) {missing}")
    return value


def _number(value, path, *, positive=False, low=None, high=None):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        _fail(path, f"expected a finite number, got {value!r}")
    if positive and not value > 0:
        _fail(path, f"expected a number > 0, got {value!r}")
    if low is not None and not value > low:
        _fail(path, f"expected a number > {low}, got {value!r}")
    if high is not None and not value < high:
        _fail(path, f"expected a number < {high}, got {value!r}")
    return float(value)


def _vector(value, path):
    if not isinstance(value, list) or len(value) != 3:
        _fail(path, f"expected a list of 3 numbers, got {value!r}")
    return [_number(v, f"{path}[{i}]") for i, v in enumerate(value)]


def _integer(value, path, low):
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        _fail(path, f"expected an integer >= {low}, got {value!r}")
    return int(value)


class Problem(eqx.Module):
    """A parsed problem file: the rod, its boundary (loads at load factor 1), the number of
    nominal load increments, and the parsed file itself (``spec``)."""

    rod: Rod
    boundary: Boundary
    load_steps: int
    spec: dict


def _samples(geo, base):
    if "file" in geo:
        if set(geo) & {"points", "d1"}:
            _fail("geometry", "give either 'file' or 'points' and 'd1', not both")
        path = geo["file"]
        if not isinstance(path, str):
            _fail("geometry.file", f"expected a path string, got {path!r}")
        import os

        full = path if os.path.isabs(path) or base is None else os.path.join(base, path)
        try:
            data = np.load(full) if full.endswith(".npy") else np.loadtxt(full, delimiter=",", ndmin=2)
        except (OSError, ValueError) as e:
            _fail("geometry.file", f"could not read {full!r}: {e}")
        if data.ndim != 2 or data.shape[1] != 6:
            _fail("geometry.file", f"expected 6 columns x, y, z, d1x, d1y, d1z, got shape {data.shape}")
        return data[:, :3], data[:, 3:]
    if not {"points", "d1"} <= set(geo):
        _fail("geometry", "kind 'points' needs 'points' and 'd1' (lists of [x, y, z]) or 'file'")
    pts = [_vector(v, f"geometry.points[{i}]") for i, v in enumerate(geo["points"])] \
        if isinstance(geo["points"], list) else _fail("geometry.points", "expected a list of [x, y, z]")
    d1 = [_vector(v, f"geometry.d1[{i}]") for i, v in enumerate(geo["d1"])] \
        if isinstance(geo["d1"], list) else _fail("geometry.d1", "expected a list of [x, y, z]")
    return np.asarray(pts), np.asarray(d1)


def _reference(geo, section, n, base=None):
    kind = geo.get("kind") if isinstance(geo, dict) else None
    if kind not in _GEOMETRY:
        _fail("geometry.kind", f"expected one of {sorted(_GEOMETRY)}, got {kind!r}")
    req, opt = _GEOMETRY[kind]
    _object(geo, "geometry", req | {"kind"}, opt)
    if kind == "points":
        pts, d1 = _samples(geo, base)
        if pts.shape[0] != n + 1:
            _fail("elements", f"kind 'points' has {pts.shape[0]} samples, so elements must be "
                              f"{pts.shape[0] - 1}, got {n}")
        try:
            return sampled_rod(pts, d1, section=section)
        except ValueError as e:
            _fail("geometry", str(e))
    if kind == "straight":
        return straight_rod(n, _number(geo["length"], "geometry.length", positive=True), section=section)
    if kind == "arc":
        R = _number(geo["radius"], "geometry.radius", positive=True)
        angle = _number(geo["angle_deg"], "geometry.angle_deg", positive=True)
        if angle > 360.0:
            _fail("geometry.angle_deg", f"expected a number in (0, 360], got {angle!r}")
        plane = geo.get("plane", "xy")
        if plane not in ("xy", "yz", "zx", "xz"):
            _fail("geometry.plane", f"expected one of ['xy', 'xz', 'yz', 'zx'], got {plane!r}")
        return arc_rod(n, R, np.deg2rad(angle), plane=plane, section=section)
    return helix_rod(n, _number(geo["radius"], "geometry.radius", positive=True),
                     _number(geo["pitch"], "geometry.pitch", positive=True),
                     _number(geo["turns"], "geometry.turns", positive=True), section=section)


def _end(boundary, node, kind, path):
    if kind not in ENDS:
        _fail(path, f"expected one of {list(ENDS)}, got {kind!r}")
    if kind == "clamped":
        return boundary.clamp(node)
    if kind == "pinned":
        return boundary.fix(node, "d0")
    return boundary


_SECTIONS = {"rectangle": ({"height", "width"}, set()), "circle": ({"radius"}, set()),
             "ellipse": ({"semi_axes"}, set()), "general": ({"area", "I1", "I2", "J"}, {"height", "width"})}


def _section(sec) -> Section:
    if not isinstance(sec, dict):
        _fail("section", f"expected an object, got {type(sec).__name__}")
    shape = sec.get("shape", "rectangle")
    if shape not in _SECTIONS:
        _fail("section.shape", f"expected one of {sorted(_SECTIONS)}, got {shape!r}")
    req, opt = _SECTIONS[shape]
    _object(sec, "section", req, opt | {"shape"})
    num = lambda key: _number(sec[key], f"section.{key}", positive=True)
    try:
        if shape == "rectangle":
            return Section.rectangle(num("height"), num("width"))
        if shape == "circle":
            return Section.circle(num("radius"))
        if shape == "ellipse":
            a = sec["semi_axes"]
            if not (isinstance(a, list) and len(a) == 2):
                _fail("section.semi_axes", f"expected [a1, a2], got {a!r}")
            return Section.ellipse(*(_number(v, f"section.semi_axes[{i}]", positive=True) for i, v in enumerate(a)))
        return Section.general(num("area"), num("I1"), num("I2"), num("J"),
                               *(num(k) if k in sec else None for k in ("height", "width")))
    except ValueError as e:
        _fail("section", str(e))


def _material(mat):
    if isinstance(mat, dict) and ("E" in mat or "G" in mat):
        _object(mat, "material", {"E", "G"}, {"density"})
        try:
            return MooneyRivlin.from_moduli(_number(mat["E"], "material.E", positive=True),
                                            _number(mat["G"], "material.G", positive=True))
        except ValueError as e:
            _fail("material", str(e))
    _object(mat, "material", {"mu", "nu"}, {"density"})
    return MooneyRivlin(_number(mat["mu"], "material.mu", positive=True),
                        _number(mat["nu"], "material.nu", low=-1.0, high=0.5))


def parse_problem(spec: dict, base=None) -> Problem:
    """Build a `Problem` from a parsed problem file (a dict); raises `ProblemFileError`.
    ``base``: folder for relative sample-file paths."""
    _object(spec, "(top level)", _REQUIRED_TOP, _TOP - _REQUIRED_TOP)
    section = _section(spec["section"])
    n = _integer(spec["elements"], "elements", 1)
    reference = _reference(spec["geometry"], section, n, base)
    material = _material(spec["material"])
    mat = spec["material"]
    density = _number(mat.get("density", DEFAULT_DENSITY), "material.density", positive=True)
    const = _object(spec.get("constants", {}), "constants", set(), {"k"})
    k = const.get("k", PAPER_K)
    if _number(k, "constants.k") < 0:
        _fail("constants.k", f"expected a number >= 0, got {k!r}")
    rod = make_rod(reference, material, k=float(k), density=density)
    ends = _object(spec["ends"], "ends", {"start", "end"})
    b = _end(Boundary.free(reference), 0, ends["start"], "ends.start")
    b = _end(b, -1, ends["end"], "ends.end")
    if ends["start"] == "free" and ends["end"] == "free":
        _fail("ends", "at least one end must be clamped or pinned (a free-free rod has rigid motions)")
    loads = _object(spec.get("loads", {}), "loads", set(), {"end_force", "end_moment", "gravity"})
    if "end_force" in loads:
        b = b.load(-1, "d0", _vector(loads["end_force"], "loads.end_force"))
    if "end_moment" in loads:
        b = b.moment(-1, _vector(loads["end_moment"], "loads.end_moment"))
    if "gravity" in loads:
        b = b.gravity(_vector(loads["gravity"], "loads.gravity"))
    steps = _integer(spec.get("load_steps", 10), "load_steps", 1)
    return Problem(rod=rod, boundary=b, load_steps=steps, spec=spec)


def load_problem(path) -> Problem:
    """Read and parse a JSON problem file (see the module docstring for the format)."""
    try:
        with open(path) as fh:
            spec = json.load(fh)
    except json.JSONDecodeError as e:
        raise ProblemFileError(f"problem file: {path}: not valid JSON: {e}") from None
    except OSError as e:
        raise ProblemFileError(f"problem file: {path}: {e.strerror}") from None
    import os

    return parse_problem(spec, os.path.dirname(os.path.abspath(path)))


def solve_problem(problem: Problem) -> tuple[StaticSolution, dict]:
    """Solve a `Problem` from its reference state up to load factor 1.

    Returns:
        ``(solution, report)`` with the report of the CLI contract: ``{"tip": d0* of the
        last node [m], "tip_directors": [d1*, d2*] there, "converged", "iterations",
        "energy": strain energy [J], "centerline": every d0* [m]}`` (plus ``reason``,
        ``residual``, ``stable``, ``negative_eigenvalues``, ``reactions``: the force [N]
        and moment [N m] at each held node, and ``section_forces``: the resultant force and
        moment on every section, (143), (144)).
    """
    sol = solve_equilibrium(problem.rod, problem.boundary, load=1.0, stepping=LoadStepping(steps=problem.load_steps),
                            throw=False)
    X = np.asarray(sol.X)
    energy = float(jnp.sum(element_energies(problem.rod, sol.X)))
    report = {
        "tip": X[-1, 0].tolist(),
        "tip_directors": [X[-1, 1].tolist(), X[-1, 2].tolist()],
        "converged": bool(sol.converged),
        "iterations": int(sol.iterations),
        "energy": energy,
        "centerline": X[:, 0].tolist(),
        "reason": sol.reason,
        "residual": float(sol.residual),
        "stable": bool(np.asarray(sol.min_eigenvalues)[0] > 0)
        if np.isfinite(np.asarray(sol.min_eigenvalues)[0]) else None,
        "negative_eigenvalues": int(sol.negative_eigenvalues) if int(sol.negative_eigenvalues) >= 0 else None,
        "reactions": end_reactions(problem.rod, problem.boundary, X, 1.0),
        "section_forces": section_forces(problem.rod, X, problem.boundary.body_force),
    }
    return sol, report
