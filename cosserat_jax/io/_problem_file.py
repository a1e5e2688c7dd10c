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
                                                 | {"kind": END, ["motion": [[t, x, y, z, rx, ry, rz], ...]]}
     ["loads": {["end_force": [fx, fy, fz]], ["end_moment": [mx, my, mz]],
                ["gravity": [gx, gy, gz]]}],
     ["load_steps": 10],
     ["obstacles": [OBSTACLE, ...]],
     ["contact": {["self": false], ["d_hat": r/10], ["stiffness": max(E I/L^3, rho A g0)/d_hat],
                  ["radius": contact_radius], ["friction": 0], ["eps_d": r/10], ["eps_v": 1e-4],
                  ["broad_phase": "auto"], ["neighbours": 32]}],
     ["dynamics": DYNAMICS]}                    read by `simulate FILE` only

    OBSTACLE = {"kind": "plane", "point": [x, y, z], "normal": [nx, ny, nz], ["friction": 0]}
             | {"kind": "sphere", "center": [x, y, z], "radius": R, ["friction": 0]}
             | {"kind": "cylinder", "point": [x, y, z], "axis": [ax, ay, az], "radius": R, ["friction": 0],
                ["length": L]}     infinite without a length; with one, centred on point, closed ends

    Several rods: {"rods": [ROD, ...], ["joints": [JOINT, ...]], ["obstacles"], ["contact"],
    ["load_steps"]}, each ROD the keys geometry, section, material, [constants], elements,
    ends, [loads] of one rod (each rod its own section, material and density; one gravity
    for all: `join_rods`); the rods repel each other.  With ``dynamics`` (no joints), a
    rod's entry may also carry ``initial_velocity`` (the form of the dynamics block's,
    which then takes none) and a rod may have both ends free (``solve`` refuses it);
    ``simulate`` reports ``rods: [{"tip", "tip_history"}, ...]``.

    JOINT = {"kind": "welded" | "pinned", "a": [rod, "start" | "end"], "b": [rod, "start" | "end"]}
            welded: centroid and section tied; pinned: centroid tied (rods indexed from 0)

    DYNAMICS = {"t1": T, "dt": h,                final time, the step (first step if adaptive) [s]
                ["method": "auto"],              "auto" | "generalized-alpha" | "energy-conserving"
                                                 | "symplectic-euler" | "tsit5" | "triple-jump"
                ["rho_inf": 0.8],                generalized-alpha (and "auto") only
                ["save_dt": s] | ["save_times": [t, ...]],   default 201 equally spaced times
                ["initial_velocity": {"file": "v0.csv"}      N+1 rows "vx vy vz" (CSV or NPY)
                                   | {"translation": [vx, vy, vz], "rotation": [wx, wy, wz]}],
                ["load_history": [[t, factor], ...]],        linear between rows, constant after
                ["damping": {"eta1", "eta2", "eta4", "eta5"}],
                ["start": "reference" | "equilibrium"]}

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
  A clamped end may move in `simulate_problem` (``motion``: rows of time [s], translation
  of the centroid [m] and rotation vector of the section about its centroid [rad], linear
  between rows and constant after the last; `ClampedMotion`); ``solve`` holds it where
  the geometry puts it.
* ``end_force``: a dead force [N] on ``d0*`` of the last node; ``end_moment``: a moment [N m]
  on its section (`Boundary.moment`: conservative, about the fixed axis ``M/|M|``);
  ``gravity``: body force per unit mass [m/s^2]; all ramped with the load factor from 0 to 1
  in ``load_steps`` nominal (adaptive) increments.

* ``dynamics`` (`simulate_problem`): the run starts at ``t = 0`` from the reference, or from
  the equilibrium under the loads at the history's first factor (``start``).  A per-node
  centroid velocity gives each section the rate of the rigid rotation that follows the centre
  line (angular velocity ``t x dv/ds`` from the velocity's derivative along the rod, no twist
  rate), so a smooth velocity field does not start the section modes ringing;
  ``rotation`` is a rigid rotation about the first node.  Every load is scaled by the
  history's factor (default 1).

* ``obstacles``, ``contact`` (`Contact`, issue 28): rigid obstacles and self-contact by a
  barrier in the potential; lengths in m, ``stiffness`` in N/m^2.  ``friction`` (``mu >= 0``,
  on an obstacle: against it; in ``contact``: between elements) is smoothed Coulomb
  friction, over ``eps_d`` [m] of slip in statics (default r/10; the solve then takes
  ``load_steps`` quasi-static increments, `solve_load_history`) and ``eps_v`` [m/s] of
  velocity in dynamics (default 1e-4).  ``broad_phase`` (``"all"``, ``"sweep"``, ``"auto"``:
  all element pairs up to 128 elements, sweep and prune above) and ``neighbours`` (the
  sweep's candidates per element) choose how element pairs are found.  An obstacle overlapping the file's geometry,
  or a rod interpenetrating itself or another, is an error.  ``solve`` reports
  ``min_gap`` [m], ``active_contacts``, ``contact_force`` [N], ``rod_contact_force``
  [N] and ``active_pairs``; with several rods also ``rods: [{"tip", "centerline"}, ...]``.

Unknown keys are rejected, and every error names its key path (`ProblemFileError`).
"""

import hashlib
import json
import math
import os
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._boundary import Boundary
from .._contact import BROAD_PHASES, Contact, Cylinder, Plane, Sphere, check_feasible, contact_report
from .._damping import Damping
from .._dynamics import METHODS, ClampedMotion, GeneralizedAlpha, PiecewiseLinear, simulate, solver_named
from .._dynamics.simulation import _method_name, resolve_solver
from .._model.energy import element_energies
from .._model.geometry import arc_rod, helix_rod, sampled_rod, straight_rod
from .._model.material import MooneyRivlin
from .._model.paper_values import DEFAULT_DENSITY, PAPER_K
from .._model.rod import Rod, make_rod
from .._model.section import Section
from .._postprocess import end_reactions, section_forces
from .._solution import StaticSolution
from .._solver.load_stepping import LoadStepping
from .._system import JOINT_KINDS, Joint, join_rods
from .._static import frictional_path, solve_equilibrium
from ._record import StreamingRecord

__all__ = [
    "ENDS",
    "Problem",
    "ProblemFileError",
    "load_problem",
    "parse_problem",
    "simulate_problem",
    "solve_problem",
]

ENDS = ("clamped", "pinned", "free")
"""The end conditions a problem file accepts for ``ends.start`` and ``ends.end``."""
_TOP = {"geometry", "section", "material", "constants", "elements", "ends", "loads", "load_steps", "dynamics",
        "obstacles", "contact"}
_DYNAMICS = {"method", "rho_inf", "save_dt", "save_times", "initial_velocity", "load_history", "damping", "start"}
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
    dynamics: dict | None = None  # the parsed ``dynamics`` block (`_dynamics_settings`)
    rods: tuple = eqx.field(static=True, default=())  # several rods: each one's (first, stop) nodes
    floating: tuple = eqx.field(static=True, default=())  # key paths of free-free rods (dynamics only)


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


def _end_kind(end, path):
    """``(kind, motion rows or None)`` of an ``ends`` entry: a name, or an object
    ``{"kind": .., ["motion": [[t, x, y, z, rx, ry, rz], ...]]}``."""
    if not isinstance(end, dict):
        return end, None
    _object(end, path, {"kind"}, {"motion"})
    kind, rows = end["kind"], end.get("motion")
    if rows is None:
        return kind, None
    if kind != "clamped":
        _fail(f"{path}.motion", f"only a clamped end takes a motion, and this end is {kind!r}")
    if not isinstance(rows, list) or not rows or any(not isinstance(r, list) or len(r) != 7 for r in rows):
        _fail(f"{path}.motion", "expected a non-empty list of [t, x, y, z, rx, ry, rz] rows")
    _increasing([r[0] for r in rows], f"{path}.motion (times)", lo=0.0)
    return kind, [[_number(v, f"{path}.motion[{i}][{j}]") for j, v in enumerate(r)] for i, r in enumerate(rows)]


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


def _rod_spec(spec: dict, base, joined: bool = False, dynamics: bool = False):
    """``(rod, boundary, motions, loads)`` of one rod's keys (the top level of a one-rod
    file, or an entry of ``rods``; `joined`: a joint holds it, so both ends may be free;
    `dynamics`: the file has a dynamics block, in which a free rod may fly, so both ends may
    be free, and `solve_problem` refuses it)."""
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
    (start, start_motion), (end, end_motion) = (_end_kind(ends[k], f"ends.{k}") for k in ("start", "end"))
    b = _end(Boundary.free(reference), 0, start, "ends.start")
    b = _end(b, -1, end, "ends.end")
    motions = tuple((node, rows, f"ends.{which}.motion") for node, rows, which in
                    ((0, start_motion, "start"), (n, end_motion, "end")) if rows is not None)
    if start == "free" and end == "free" and not (joined or dynamics):
        _fail("ends", "at least one end must be clamped or pinned (a free-free rod has rigid motions)")
    loads = _object(spec.get("loads", {}), "loads", set(), {"end_force", "end_moment", "gravity"})
    if "end_force" in loads:
        b = b.load(-1, "d0", _vector(loads["end_force"], "loads.end_force"))
    if "end_moment" in loads:
        b = b.moment(-1, _vector(loads["end_moment"], "loads.end_moment"))
    if "gravity" in loads:
        b = b.gravity(_vector(loads["gravity"], "loads.gravity"))
    return rod, b, motions, loads


def _in_rod(k: int, fn, *a):
    """``fn(*a)`` with the key paths of its errors under ``rods[k]``."""
    try:
        return fn(*a)
    except ProblemFileError as e:
        raise ProblemFileError(str(e).replace("problem file: ", f"problem file: rods[{k}].", 1)) from None


_OBSTACLES = {"plane": ({"point", "normal"}, Plane), "sphere": ({"center", "radius"}, Sphere),
              "cylinder": ({"point", "axis", "radius"}, Cylinder)}


def _friction(value, path):
    mu = _number(value, path)
    if mu < 0:
        _fail(path, f"expected a number >= 0, got {value!r}")
    return mu


def _obstacles(items) -> tuple:
    if not isinstance(items, list):
        _fail("obstacles", f"expected a list of objects, got {type(items).__name__}")
    out = []
    for k, ob in enumerate(items):
        path = f"obstacles[{k}]"
        kind = ob.get("kind") if isinstance(ob, dict) else None
        if kind not in _OBSTACLES:
            _fail(f"{path}.kind", f"expected one of {sorted(_OBSTACLES)}, got {kind!r}")
        keys, cls = _OBSTACLES[kind]
        _object(ob, path, keys | {"kind"}, {"friction"} | ({"length"} if kind == "cylinder" else set()))
        args = {key: (_number(ob[key], f"{path}.{key}", positive=True) if key == "radius"
                      else _vector(ob[key], f"{path}.{key}")) for key in sorted(keys)}
        if "friction" in ob:
            args["friction"] = _friction(ob["friction"], f"{path}.friction")
        if "length" in ob:
            args["length"] = _number(ob["length"], f"{path}.length", positive=True)
        try:
            out.append(cls(**args))
        except ValueError as e:
            _fail(path, str(e))
    return tuple(out)


def _contact(spec: dict, several: bool, steps: int):
    """The file's `Contact` (None without ``obstacles``, ``contact`` and several rods);
    friction's quasi-static increments are the file's ``load_steps`` (`steps`)."""
    if "obstacles" not in spec and "contact" not in spec and not several:
        return None
    obstacles = _obstacles(spec.get("obstacles", []))
    block = _object(spec.get("contact", {}), "contact", set(),
                    {"self", "d_hat", "friction", "stiffness", "radius", "eps_d", "eps_v", "broad_phase",
                     "neighbours"})
    self_contact = block.get("self", False)
    if not isinstance(self_contact, bool):
        _fail("contact.self", f"expected true or false, got {self_contact!r}")
    opts = {key: _number(block[key], f"contact.{key}", positive=True)
            for key in ("d_hat", "stiffness", "radius", "eps_d", "eps_v") if key in block}
    if "friction" in block:
        opts["friction"] = _friction(block["friction"], "contact.friction")
    if "broad_phase" in block:
        if block["broad_phase"] not in BROAD_PHASES:
            _fail("contact.broad_phase", f"expected one of {list(BROAD_PHASES)}, got {block['broad_phase']!r}")
        opts["broad_phase"] = block["broad_phase"]
    if "neighbours" in block:
        opts["neighbours"] = _integer(block["neighbours"], "contact.neighbours", 1)
    return Contact(obstacles=obstacles, self_contact=self_contact, increments=steps, **opts)


def parse_problem(spec: dict, base=None) -> Problem:
    """Build a `Problem` from a parsed problem file (a dict); raises `ProblemFileError`.
    ``base``: folder for relative sample-file paths."""
    if isinstance(spec, dict) and "rods" in spec:
        return _parse_system(spec, base)
    _object(spec, "(top level)", _REQUIRED_TOP, _TOP - _REQUIRED_TOP)
    rod, b, motions, loads = _rod_spec(spec, base, dynamics="dynamics" in spec)
    reference = rod.reference
    floating = ("ends",) if not np.any(b.fixed) else ()  # both ends free (dynamics only)
    steps = _integer(spec.get("load_steps", 10), "load_steps", 1)
    contact = _contact(spec, False, steps)
    if contact is not None:
        _check_start(rod, contact)
        b = b.with_contact(contact)
    dyn = _dynamics_settings(spec["dynamics"], reference, base) if "dynamics" in spec else None
    if dyn is not None:
        _check_dynamics(dyn, contact, motions, "loads.end_moment" if "end_moment" in loads else None, floating)
    return Problem(rod=rod, boundary=b, load_steps=steps, spec=spec, dynamics=dyn, floating=floating)


def _check_dynamics(dyn: dict, contact, motions, moment, floating=()):
    """Refuse what the dynamics block's method cannot integrate, and set
    ``dyn["end_motion"]`` from the clamped ends' `motions` ``((node, rows, key path),
    ...)`` (nodes of the joined rod); `moment`: the key path of an end moment; `floating`:
    those of the free-free rods."""
    if floating and dyn["start"] == "equilibrium":
        _fail("dynamics.start", f"'equilibrium' needs every rod held, and {floating[0]} has both ends free "
                                "(start from the reference)")
    if moment is not None and dyn["method"] == "energy-conserving":
        _fail("dynamics.method", f"energy-conserving integrates dead loads only, and {moment} is given "
                                 "(use generalized-alpha or triple-jump)")
    if contact is not None and contact.has_friction and dyn["method"] == "symplectic-euler":
        _fail("dynamics.method", "symplectic-euler integrates undamped runs only, and friction dissipates "
                                 "(use generalized-alpha, energy-conserving, triple-jump or tsit5)")
    if motions:
        if dyn["method"] in ("energy-conserving", "symplectic-euler"):
            _fail("dynamics.method", f"{dyn['method']} integrates fixed ends only, and an end has a motion "
                                     "(use generalized-alpha, triple-jump or tsit5)")
        if dyn["start"] == "equilibrium":
            for _, rows, path in motions:
                at0 = np.array([np.interp(0.0, [r[0] for r in rows], [r[j] for r in rows]) for j in range(1, 7)])
                if np.any(at0 != 0.0):
                    _fail(path, "with dynamics.start 'equilibrium' the motion must be zero at t = 0 (the "
                                "equilibrium holds the end where the file's geometry puts it)")
        dyn["end_motion"] = tuple(ClampedMotion(node=node, ts=jnp.asarray([r[0] for r in rows]),
                                                translation=jnp.asarray([r[1:4] for r in rows]),
                                                rotation=jnp.asarray([r[4:7] for r in rows]))
                                  for node, rows, _ in motions)


def _check_start(rod, contact, what="the file's geometry"):
    try:
        check_feasible(rod, contact, rod.reference.nodes, what)
    except ValueError as e:
        msg = str(e)
        _fail("obstacles" if msg.startswith("obstacles") else
              "contact.neighbours" if msg.startswith("contact neighbours") else "contact", msg)


def _parse_system(spec: dict, base) -> Problem:
    """A file with ``rods``: every rod's keys in its entry, solved together (`join_rods`);
    with ``dynamics``, each entry may carry its own ``initial_velocity``."""
    _object(spec, "(top level)", {"rods"}, {"obstacles", "contact", "load_steps", "joints", "dynamics"})
    items = spec["rods"]
    if not isinstance(items, list) or not items:
        _fail("rods", "expected a non-empty list of rod objects")
    dynamics = "dynamics" in spec
    joints = _joints(spec.get("joints", []), len(items))
    if dynamics and joints:
        _fail("joints", "dynamics with joints is not supported yet (the integrators' mass and tangent do not tie "
                        "ends): solve only, or leave the joints out")
    joined = {end[0] for joint in joints for end in (joint.a, joint.b)}
    rods, boundaries, motions, velocities, floating = [], [], [], [], []
    first = 0
    for k, item in enumerate(items):
        _in_rod(k, _object, item, "(rod)", _REQUIRED_TOP, {"constants", "loads", "initial_velocity"})
        rod, b, rod_motions, _ = _in_rod(k, _rod_spec, item, base, k in joined, dynamics)
        if "initial_velocity" in item and not dynamics:
            _fail(f"rods[{k}].initial_velocity", "applies to dynamics, and the file has no dynamics block")
        velocities.append(None if "initial_velocity" not in item else
                          _in_rod(k, _initial_velocity, item["initial_velocity"], rod.reference, base,
                                  "initial_velocity"))
        motions += [(first + node, rows, f"rods[{k}].{path}") for node, rows, path in rod_motions]
        if not np.any(b.fixed) and k not in joined:  # both ends free (dynamics only)
            floating.append(f"rods[{k}].ends")
        rods.append(rod)
        boundaries.append(b)
        first += rod.n_elements + 1
    if motions and not dynamics:
        _fail(motions[0][2], "a motion applies to dynamics, and the file has no dynamics block")
    steps = _integer(spec.get("load_steps", 10), "load_steps", 1)
    contact = _contact(spec, len(rods) > 1, steps)
    try:
        system = join_rods(rods, boundaries, contact, joints)
    except ValueError as e:
        _fail("joints" if "joint" in str(e) else "rods", str(e))
    if system.boundary.contact is not None:
        _check_start(system.rod, system.boundary.contact)
    dyn = None
    if dynamics:
        if isinstance(spec["dynamics"], dict) and "initial_velocity" in spec["dynamics"]:
            _fail("dynamics.initial_velocity", "with several rods, give each rod's as rods[k].initial_velocity")
        dyn = _dynamics_settings(spec["dynamics"], system.rod.reference, base)
        if any(v is not None for v in velocities):
            dyn["velocity"] = np.concatenate([np.zeros(np.shape(r.reference.nodes)) if v is None else v
                                              for r, v in zip(rods, velocities)])
        moments = [f"rods[{k}].loads.end_moment" for k, item in enumerate(items) if "end_moment" in item.get("loads", {})]
        _check_dynamics(dyn, system.boundary.contact, motions, moments[0] if moments else None, tuple(floating))
    return Problem(rod=system.rod, boundary=system.boundary, load_steps=steps, spec=spec, rods=system.nodes,
                   dynamics=dyn, floating=tuple(floating))


def _stable(sol):
    """Whether a solution is stable: its lowest eigenvalue positive, or, where the check
    reported no eigenvalue but a count, no negative eigenvalue; None where it was not
    checked."""
    w = float(np.asarray(sol.min_eigenvalues)[0])
    if np.isfinite(w):
        return w > 0
    negative = int(sol.negative_eigenvalues)  # -1 where unchecked
    return negative == 0 if negative >= 0 else None


def _joints(items, n_rods: int) -> list:
    """The file's ``joints``: ``{"kind", "a": [rod, end], "b": [rod, end]}`` -> `Joint`."""
    if not isinstance(items, list):
        _fail("joints", "expected a list of joint objects")
    out = []
    for k, item in enumerate(items):
        path = f"joints[{k}]"
        _object(item, path, {"kind", "a", "b"}, set())
        if item["kind"] not in JOINT_KINDS:
            _fail(f"{path}.kind", f"expected one of {list(JOINT_KINDS)}, got {item['kind']!r}")
        ends = []
        for name in ("a", "b"):
            end = item[name]
            if (not isinstance(end, list) or len(end) != 2 or isinstance(end[0], bool) or not isinstance(end[0], int)
                    or not 0 <= end[0] < n_rods or end[1] not in ("start", "end")):
                _fail(f"{path}.{name}", f"expected [rod, \"start\" or \"end\"] with rod from 0 to {n_rods - 1}, "
                                        f"got {end!r}")
            ends.append((end[0], end[1]))
        if ends[0] == ends[1]:
            _fail(path, f"a and b are the same end {list(ends[0])}")
        out.append(Joint(item["kind"], ends[0], ends[1]))
    return out


def _increasing(values, path, lo=None, hi=None):
    if not isinstance(values, list) or not values:
        _fail(path, "expected a non-empty list of times")
    ts = [_number(t, f"{path}[{i}]") for i, t in enumerate(values)]
    if any(b <= a for a, b in zip(ts, ts[1:])):
        _fail(path, "times must be strictly increasing")
    if (lo is not None and ts[0] < lo) or (hi is not None and ts[-1] > hi):
        _fail(path, f"times must lie in [{lo}, {hi}]")
    return ts


def _dynamics_settings(dyn, reference, base) -> dict:
    """The ``dynamics`` block, checked: t1, dt, method, rho_inf, save times, initial
    velocity (N+1, 3, 3) or None, load history ``(ts, factors)`` or None, damping, start."""
    _object(dyn, "dynamics", {"t1", "dt"}, _DYNAMICS)
    t1 = _number(dyn["t1"], "dynamics.t1", positive=True)
    dt = _number(dyn["dt"], "dynamics.dt", positive=True)
    method = dyn.get("method", "auto")
    if method not in METHODS:
        _fail("dynamics.method", f"expected one of {list(METHODS)}, got {method!r}")
    rho = _number(dyn.get("rho_inf", 0.8), "dynamics.rho_inf")
    if not 0.0 <= rho <= 1.0:
        _fail("dynamics.rho_inf", f"expected a number in [0, 1], got {rho!r}")
    if "rho_inf" in dyn and method not in ("auto", "generalized-alpha"):
        _fail("dynamics.rho_inf", f"applies to generalized-alpha only, not {method!r}")
    if "save_dt" in dyn and "save_times" in dyn:
        _fail("dynamics", "give save_dt or save_times, not both")
    if "save_times" in dyn:
        save = _increasing(dyn["save_times"], "dynamics.save_times", 0.0, t1)
    elif "save_dt" in dyn:
        s = _number(dyn["save_dt"], "dynamics.save_dt", positive=True)
        save = list(np.arange(0.0, t1 * (1 + 1e-12), s)) + ([] if abs(t1 / s - round(t1 / s)) < 1e-9 else [t1])
    else:
        save = list(np.linspace(0.0, t1, 201))
    history = None
    if "load_history" in dyn:
        rows = dyn["load_history"]
        if not isinstance(rows, list) or not rows or any(not isinstance(r, list) or len(r) != 2 for r in rows):
            _fail("dynamics.load_history", "expected a list of [t, factor] rows")
        ts = _increasing([r[0] for r in rows], "dynamics.load_history (times)")
        history = (ts, [_number(r[1], f"dynamics.load_history[{i}][1]") for i, r in enumerate(rows)])
    damping = _object(dyn.get("damping", {}), "dynamics.damping", set(), {"eta1", "eta2", "eta4", "eta5"})
    damping = {k: _number(v, f"dynamics.damping.{k}") for k, v in damping.items()}
    for k, v in damping.items():
        if v < 0:
            _fail(f"dynamics.damping.{k}", f"expected a number >= 0 (42), got {v!r}")
    start = dyn.get("start", "reference")
    if start not in ("reference", "equilibrium"):
        _fail("dynamics.start", f"expected 'reference' or 'equilibrium', got {start!r}")
    velocity = None
    if "initial_velocity" in dyn:
        velocity = _initial_velocity(dyn["initial_velocity"], reference, base)
    return dict(t1=t1, dt=dt, method=method, rho_inf=rho, save_times=save, history=history, damping=damping,
                start=start, velocity=velocity)


def _initial_velocity(iv, reference, base, path="dynamics.initial_velocity"):
    """Nodal director rates (N+1, 3, 3) of an ``initial_velocity`` entry (at key `path`)."""
    X = np.asarray(reference.nodes)
    if not isinstance(iv, dict):
        _fail(path, f"expected an object, got {type(iv).__name__}")
    if "file" in iv:
        _object(iv, path, {"file"})
        name = iv["file"]
        full = name if os.path.isabs(name) or base is None else os.path.join(base, name)
        try:
            v = np.load(full) if full.endswith(".npy") else np.loadtxt(full, comments="#", delimiter=None,
                                                                        ndmin=2)
        except (OSError, ValueError) as e:
            _fail(f"{path}.file", f"cannot read {name!r}: {e}")
        if v.shape != (X.shape[0], 3) or not np.all(np.isfinite(v)):
            _fail(f"{path}.file", f"expected {X.shape[0]} finite rows 'vx vy vz', got shape {v.shape}")
        # the rigid rotation that follows the centre line: w = t x dv/ds (no twist rate)
        x = X[:, 0]
        t = np.gradient(x, axis=0)
        ds = np.linalg.norm(t, axis=1, keepdims=True)
        t = t / ds
        dv = np.gradient(v, axis=0) / ds
        w = np.cross(t, dv)
        V = np.zeros_like(X)
        V[:, 0] = v
        V[:, 1:] = np.cross(w[:, None, :], X[:, 1:])
        return V
    _object(iv, path, set(), {"translation", "rotation"})
    vt = np.asarray(_vector(iv.get("translation", [0.0, 0.0, 0.0]), f"{path}.translation"))
    w = np.asarray(_vector(iv.get("rotation", [0.0, 0.0, 0.0]), f"{path}.rotation"))
    V = np.zeros_like(X)
    V[:, 0] = vt + np.cross(w, X[:, 0] - X[0, 0])
    V[:, 1:] = np.cross(w, X[:, 1:])
    return V


def load_problem(path) -> Problem:
    """Read and parse a JSON problem file (see the module docstring for the format)."""
    try:
        with open(path) as fh:
            spec = json.load(fh)
    except json.JSONDecodeError as e:
        raise ProblemFileError(f"problem file: {path}: not valid JSON: {e}") from None
    except OSError as e:
        raise ProblemFileError(f"problem file: {path}: {e.strerror}") from None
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
    if problem.floating:
        raise ProblemFileError(f"problem file: {problem.floating[0]}: a rod with both ends free has rigid motions and "
                               "no equilibrium to solve for (simulate runs it)")
    contact = problem.boundary.contact
    start = None
    if contact is not None and contact.has_friction:
        # friction depends on the path: `load_steps` quasi-static increments, and the last
        # one's start, from which the obstacles' friction forces are measured
        sol, start = frictional_path(problem.rod, problem.boundary, 1.0, problem.rod.reference.nodes, 0.0, {})
    else:
        sol = solve_equilibrium(problem.rod, problem.boundary, load=1.0,
                                stepping=LoadStepping(steps=problem.load_steps), throw=False)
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
        "stable": _stable(sol),
        "negative_eigenvalues": int(sol.negative_eigenvalues) if int(sol.negative_eigenvalues) >= 0 else None,
        "reactions": end_reactions(problem.rod, problem.boundary, X, 1.0),
        "section_forces": section_forces(problem.rod, X, problem.boundary.body_force),
    }
    if contact is not None:
        report.update(contact_report(problem.rod, contact, sol.X, start).to_json())
    if problem.rods:
        report["rods"] = [{"tip": X[b - 1, 0].tolist(), "centerline": X[a:b, 0].tolist()} for a, b in problem.rods]
    return sol, report


def _report_rows(traj, n_save):
    """Indices of the rows to report: the saved times reached, and the time reached when
    the run stopped between them (`simulate` appends it as a last row)."""
    saved = np.asarray(traj.saved)
    rows = [i for i in range(n_save) if saved[i]]
    last = len(saved) - 1
    if saved[last] and (not rows or np.asarray(traj.ts)[last] > np.asarray(traj.ts)[rows[-1]]):
        rows.append(last)
    return np.asarray(rows, int)


def problem_sha256(problem: Problem) -> str:
    """A hash of the problem file without the integrator's settings (``dynamics.dt``,
    ``method``, ``rho_inf``), which a resumed run may change; a record belongs to it."""
    spec = json.loads(json.dumps(problem.spec))
    for key in ("dt", "method", "rho_inf"):
        spec.get("dynamics", {}).pop(key, None)
    return hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()


def _start(problem: Problem):
    """``(X0, V0, load history)`` of the dynamics block (the equilibrium start solved)."""
    d, rod, b = problem.dynamics, problem.rod, problem.boundary
    load = _load_history(d)
    first = 1.0 if d["history"] is None else float(d["history"][1][0])
    X0 = None
    if d["start"] == "equilibrium":
        sol = solve_equilibrium(rod, b, load=first, stepping=LoadStepping(steps=problem.load_steps), throw=False)
        if not bool(sol.converged):
            raise RuntimeError(f"the starting equilibrium did not converge: {sol.reason}")
        X0 = sol.X
    V0 = None if d["velocity"] is None else jnp.asarray(d["velocity"])
    return X0, V0, load


def _solver_of(d, method=None):
    method = d["method"] if method is None else method
    if method == "auto":
        return "auto"
    if method == "generalized-alpha":
        return GeneralizedAlpha(rho_inf=d["rho_inf"])
    return solver_named(method)


def _resolved(problem: Problem, X0):
    """The integrator and step of the dynamics block: ``"auto"`` decided once for the whole
    span (`resolve_solver`), its generalized-alpha taking the file's ``rho_inf``."""
    d = problem.dynamics
    X0 = problem.rod.reference.nodes if X0 is None else X0
    solver, dt = resolve_solver(problem.rod, problem.boundary, t1=d["t1"], solver=_solver_of(d),
                                ts=np.asarray(d["save_times"], float), dt0=d["dt"], X0=X0,
                                end_motion=d.get("end_motion"))
    if isinstance(solver, GeneralizedAlpha):
        solver = GeneralizedAlpha(rho_inf=d["rho_inf"])
    return solver, dt


def _tip_nodes(problem: Problem):
    """The last node of every rod of a system (None for one rod)."""
    return np.asarray([b - 1 for _, b in problem.rods], int) if problem.rods else None


def _report(traj, keep, wall, rows=None, tip_nodes=None, **totals):
    """The CLI contract's report of saved rows ``keep`` of ``traj`` (or the whole record's
    ``rows`` with the run's ``totals``); with several rods (`tip_nodes`, their last nodes)
    also ``rods: [{"tip", "tip_history"}, ...]``."""
    if rows is None:
        rows = {"t": np.asarray(traj.ts)[keep], "tip": np.asarray(traj.X)[keep, -1, 0]}
        if tip_nodes is not None:
            rows["tips"] = np.asarray(traj.X)[keep][:, tip_nodes, 0]
        for key in ("kinetic", "strain", "load_potential", "dissipated", "total"):
            rows[key] = np.asarray(getattr(traj, key))[keep]
        totals = {"completed": bool(traj.completed), "t_reached": float(traj.t_reached), "reason": traj.reason,
                  "steps": int(traj.steps), "newton_iterations": int(traj.newton_iterations),
                  "method": traj.method, "dt": float(traj.dt)}
    energy = {"t": rows["t"].tolist()}
    for key in ("kinetic", "strain", "load_potential", "dissipated", "total"):
        energy[key] = rows[key].tolist()
    history = lambda tips: [[float(a), *map(float, x)] for a, x in zip(rows["t"], tips)]
    out = {**totals, "wall_s": wall, "tip_history": history(rows["tip"]), "energy": energy}
    if tip_nodes is not None:
        tips = np.asarray(rows["tips"]).reshape(-1, len(tip_nodes), 3)
        out["rods"] = [{"tip": tips[-1, r].tolist() if tips.shape[0] else None, "tip_history": history(tips[:, r])}
                       for r in range(len(tip_nodes))]
    return out


def simulate_problem(problem: Problem, *, progress: bool = False, record=None, resume: bool = False,
                     chunk: int | None = None, on_chunk=None):
    """Run the ``dynamics`` block of a `Problem` (`simulate`).

    Arguments:
        problem: a parsed problem file with a ``dynamics`` block.
        progress: show diffrax's progress meter.
        record: a ``.npz`` path: the saved states are streamed there in chunks of `chunk`
            saved times (memory does not grow with the record; see `StreamingRecord` for
            the arrays).
        resume: continue the record at `record` from its last saved state (a run stopped
            or killed); a completed record is reported as it is.
        chunk: saved times per `simulate` call (default 100 when streaming).
        on_chunk: called as ``on_chunk(first_row, ts, X)`` with each chunk's saved rows
            (e.g. to write ParaView pieces).

    Without `record`, `resume`, `chunk` and `on_chunk` it is one `simulate` call over the
    whole span.  A streamed run is the same run cut at the chunks' last saved times: each
    piece restarts the integrator from that state (for generalized-alpha with
    ``rho_inf < 1`` its acceleration variable restarts at the physical acceleration, a
    difference of the order of the scheme's error), with the integrator and step that
    ``"auto"`` chose for the whole span.

    Returns:
        ``(trajectory, report)``: the `Trajectory` (of the last chunk when streaming) and
        the report of the CLI contract: ``{"completed", "t_reached", "reason", "steps",
        "newton_iterations", "method", "dt", "wall_s", "tip_history": [[t, x1, x2, x3],
        ...], "energy": {"t", "kinetic", "strain", "load_potential", "dissipated", "total"}}``
        (saved rows up to the time reached; with `record`, those of the whole record); with
        contact also ``min_gap`` [m, the smallest over the saved states], and
        ``active_contacts``, ``contact_force`` [N], ``rod_contact_force`` [N], ``active_pairs`` at
        the last.
    """
    d = problem.dynamics
    if d is None:
        raise ProblemFileError("problem file: dynamics: missing (simulate needs a dynamics block)")
    if resume and record is None:
        raise ValueError("resume needs the record (.npz path) to continue")
    if record is None and chunk is None and on_chunk is None:
        X0, V0, load = _start(problem)
        t = time.perf_counter()
        solver, dt = _resolved(problem, X0)
        traj = simulate(problem.rod, problem.boundary, t1=d["t1"], X0=X0, V0=V0, ts=jnp.asarray(d["save_times"]),
                        dt0=dt, solver=solver, damping=Damping(**d["damping"]), load=load,
                        end_motion=d.get("end_motion"), progress=progress, throw=False)
        wall = time.perf_counter() - t
        keep = _report_rows(traj, len(d["save_times"]))
        report = _report(traj, keep, wall, tip_nodes=_tip_nodes(problem))
        if problem.boundary.contact is not None and keep.size:
            report.update(_contact_summary(problem, np.asarray(traj.X)[keep]))
        return traj, report
    return _simulate_in_chunks(problem, progress, record, resume, 100 if chunk is None else chunk, on_chunk)


def _contact_summary(problem: Problem, states, earlier_min=np.inf) -> dict:
    """The contact keys of ``simulate --json``: ``min_gap`` over the saved `states` (and
    `earlier_min`, that of earlier chunks), the rest at the last state."""
    rod, contact = problem.rod, problem.boundary.contact
    gaps = jax.vmap(lambda X: contact_report(rod, contact, X).min_gap)(jnp.asarray(states))
    out = contact_report(rod, contact, jnp.asarray(states[-1])).to_json()
    low = min(earlier_min, float(jnp.min(gaps)))
    out["min_gap"] = low if np.isfinite(low) else None
    return out


_ROWS = ("t", "tip", "kinetic", "strain", "load_potential", "dissipated", "total")


def _simulate_in_chunks(problem, progress, record, resume, chunk, on_chunk):
    if not (isinstance(chunk, int) and chunk >= 1):
        raise ValueError(f"chunk must be an integer >= 1, got {chunk!r}")
    d, rod, b = problem.dynamics, problem.rod, problem.boundary
    ref = rod.reference
    tip_nodes = _tip_nodes(problem)
    rows_kept = _ROWS + (("tips",) if tip_nodes is not None else ())  # several rods: each one's tip
    t_start = time.perf_counter()
    contact_keys = {}  # the contact keys of the report (a resumed run's cover its new rows)
    store = None if record is None else StreamingRecord(record, float(ref.height), float(ref.width),
                                                         problem_sha256(problem))
    save, t1 = np.asarray(d["save_times"], float), float(d["t1"])
    last = store.resume() if resume else None
    if last is None:
        X0, V0, load = _start(problem)
        X0 = ref.nodes if X0 is None else X0
        t0, rows_done, dissipated, first = 0.0, 0, 0.0, True
        solver, dt = _resolved(problem, X0)
        method = _method_name(solver)
        totals = {"steps": 0, "newton_iterations": 0}
        state = {"completed": False, "t_reached": 0.0, "reason": ""}
        table = {key: [] for key in rows_kept}
        if store is not None:
            store.start()
    else:
        meta = last["meta"]
        X0, V0, t0 = jnp.asarray(last["X"]), jnp.asarray(last["V"]), last["t"]
        rows_done, dissipated, first, load = last["rows"], last["dissipated"], False, _load_history(d)
        # "auto" keeps the choice the record was started with; a named method may change
        method = meta["method"] if d["method"] == "auto" else d["method"]
        solver, dt = _solver_of(d, method), d["dt"]
        totals = {"steps": int(meta["steps"]), "newton_iterations": int(meta["newton_iterations"])}
        state = {"completed": bool(meta["completed"]), "t_reached": t0, "reason": meta["reason"]}
        table = {key: [v] for key, v in store.rows(rows_kept, tip_nodes).items()}
    state.update(method=method, dt=float(dt))
    ahead = save if first else save[save > t0 + 1e-12 * t1]
    traj = None
    while ahead.size:
        piece, ahead = ahead[:chunk], ahead[chunk:]
        ts = np.concatenate([piece, np.full(chunk - piece.size, piece[-1])])  # one compiled shape
        traj = simulate(rod, b, t0=t0, t1=float(piece[-1]), X0=X0, V0=V0, ts=jnp.asarray(ts), dt0=dt,
                        solver=solver, damping=Damping(**d["damping"]), load=load,
                        end_motion=d.get("end_motion"), progress=progress, throw=False)
        keep = np.asarray([i for i in _report_rows(traj, chunk) if i < piece.size or i == len(traj.ts) - 1], int)
        if not first:  # (a later chunk starts at the previous one's last saved row)
            keep = keep[np.asarray(traj.ts)[keep] > t0]
        rows = {key: np.asarray(getattr(traj, key))[keep] for key in
                ("ts", "X", "V", "kinetic", "strain", "load_potential", "dissipated", "total")}
        rows["dissipated"] = rows["dissipated"] + dissipated  # each piece counts from its start
        rows["total"] = rows["total"] + dissipated
        totals["steps"] += int(traj.steps)
        totals["newton_iterations"] += int(traj.newton_iterations)
        state.update(completed=bool(traj.completed) and ahead.size == 0, t_reached=float(traj.t_reached),
                     reason=traj.reason)
        if keep.size:
            if problem.boundary.contact is not None:
                contact_keys = _contact_summary(problem, rows["X"], contact_keys.get("min_gap") or np.inf)
            for key in rows_kept:
                table[key].append(rows["ts"] if key == "t" else rows["X"][:, -1, 0] if key == "tip"
                                  else rows["X"][:, tip_nodes, 0] if key == "tips" else rows[key])
            if on_chunk is not None:
                on_chunk(rows_done, rows["ts"], rows["X"])
            if store is not None:
                store.append(rows["X"], t=rows["ts"], V=rows["V"], kinetic=rows["kinetic"], strain=rows["strain"],
                             load_potential=rows["load_potential"], dissipated=rows["dissipated"],
                             total=rows["total"], steps=int(traj.steps),
                             newton_iterations=int(traj.newton_iterations), **state)
            rows_done += keep.size
            X0, V0, t0 = traj.X[keep[-1]], traj.V[keep[-1]], float(rows["ts"][-1])
            dissipated = float(rows["dissipated"][-1])
        first = False
        if not bool(traj.completed):
            break
    if store is not None:
        store.meta.update(state)
        store.finish()
    table = {key: np.concatenate(v) if v else np.zeros((0, 3) if key == "tip" else (0, len(tip_nodes), 3)
                                                          if key == "tips" else 0) for key, v in table.items()}
    report = _report(None, None, time.perf_counter() - t_start, rows=table, tip_nodes=tip_nodes, **state, **totals)
    return traj, {**report, **contact_keys}


def _load_history(d):
    if d["history"] is None:
        return None
    hts, hfs = (jnp.asarray(a, jnp.float64) for a in d["history"])
    return PiecewiseLinear(ts=hts, values=hfs)
