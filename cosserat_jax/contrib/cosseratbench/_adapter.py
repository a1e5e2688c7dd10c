"""cosserat-jax as a solver of the cosseratbench suite (optional extra ``cosserat-jax[bench]``).

Registered under the entry point group ``cosseratbench.solvers`` as ``cosserat-jax``, so
``cosseratbench`` finds it without a fork.  How scenarios map onto the model:

* each rod: a straight stress-free reference of the rod's rest length with a circular
  section of its radius (`Section.circle`); material ``MooneyRivlin.from_moduli(E, G)``
  (the suite's ``G = E/3`` is the incompressible limit: penalty bulk modulus
  ``bulk_ratio G``, default 1000, Young's modulus ``1/(3 bulk_ratio + 1)`` low: 3.3e-4);
  hour-glass control ``k = 0.1``;
* the initial state: the scenario's nodes, nodal section vectors from its element
  directors (``d1*`` their mean projected normal to the nodal tangent, ``d2* = t x d1*``);
  for dynamics the section vectors are then relaxed to equilibrium at those centroids
  (option ``relax_sections``), since the suite's initial shapes are equilibria of the centre
  line (the hanging pendulum is stretched) that a section at rest size is not;
* ends: ``pinned`` holds ``d0*``, ``clamped`` holds ``d0*, d1*, d2*`` (a full clamp: the
  section, not a rigid end element); point loads are dead forces on ``d0*``; gravity
  through (B.2);
* driven ends: a motion whose displacement and rotation follow one common time profile
  (``profile(t) * (D, Omega)``, e.g. the twist experiment's turning clamp) is the
  boundary's motion factor; ``slides_along`` frees ``d0*`` along that axis;
* ``quasi_static`` scenarios with a driven end (the twist experiment): by default
  (option ``driven_quasi_static="dynamics"``) what the peers do -- damped dynamics, with
  mass-proportional damping critical for the scenario's slowest mode
  (``2 scenario.slowest_frequency()``, `Rayleigh`), so that the suite's measurement (the
  growth of a disturbance on held rods) applies; ``"static"``: the per-frame equilibria
  below;
* other ``quasi_static`` scenarios: the static solver (exact-tangent Newton).  Frame 0 is the
  initial state; the others follow the load path from the straight stress-free shape
  (ends moved to their initial places and loads applied together, the load factor
  0 -> 1: equilibria at `PATH_POINTS` factors, interpolated between), and the last two
  frames are the equilibrium at the full load.  With a driven end every frame is the
  equilibrium at that time's end position (Newton from the previous frame).  Without a
  clamp, one component of the first section is held to remove the free spin of an
  isotropic rod about its centre line (a zero eigenvalue);
* other scenarios: `simulate`, no damping added.  With fixed ends (option
  ``integrator``): ``"implicit"`` (default) -- the trapezoidal rule (`GeneralizedAlpha`,
  ``rho_inf = 1``: no numerical dissipation, period error ``(w h)^2 / 12``) at
  ``STEPS_PER_PERIOD / time_step_scale`` steps per period of the lowest elastic mode at the
  initial state (the pendulum's swing: period error 1.6e-5 from the steps); ``"triple-jump"``
  -- `TripleJump`, fourth order, at ``TRIPLE_JUMP_STEPS_PER_PERIOD``; or ``"symplectic"`` --
  symplectic Euler (`diffrax.SemiImplicitEuler`) at ``time_step_scale`` times 0.8 of its
  stability limit ``2 / omega_max``, which the section's own modes set (with the penalty
  bulk modulus ~2e6 rad/s for the pendulum's 2 mm cable), far above any mode that swings.
  With a driven end: generalized-alpha (``rho_inf = 0``: it damps the section modes that
  the sudden load starts, and keeps the energy of a buckled, whirling rod from growing) at ``DRIVEN_STEPS_PER_PERIOD / time_step_scale`` steps per lowest
  period.  The implicit runs save at the frame times padded to a
  bucket (`_save_times`), so the suite's short warm-up compiles the program of the timed run;
* output directors: each element's ``(d1*_I + d1*_{I+1})/2`` projected normal to the
  element and normalized (the suite's ``d1``).

* contact (capabilities ``rod_contact``, ``plane_contact``): scenarios with several rods,
  self-contact or planes are solved together (`join_rods`) with the barrier of `Contact`,
  in statics (`CosseratJaxSolver._in_contact`); the crossing experiment.
* friction and cylinders (``rod_friction``, ``cylinder_contact``): one rod on frictional
  obstacles or cylinders, in quasi-static increments from the scenario's initial state
  (`CosseratJaxSolver._on_obstacles`); the capstan experiment.  A rope that friction cannot
  hold has no equilibrium: `Diverged`, with the reason.

* dynamics in contact (a driven end, or a scenario that is not quasi-static, with obstacles,
  several rods or self-contact): `CosseratJaxSolver._dynamic_contact`, frictionless.

Not modelled, raising `NotImplementedError` (reported "unsupported"): frictional contact in
dynamics (the pile experiment: its implicit steps fail to converge where the rope meets
the floor), friction between rods in statics, motions that do not follow one time profile.
A numerical breakdown raises the suite's `Diverged` with the time.
"""

import importlib.metadata
import itertools

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..._boundary import Boundary
from ..._contact import Contact, Cylinder, Plane, contact_gaps
from ..._dynamics.simulation import RIGID_MODE_RATIO
from ..._damping import Rayleigh
from ..._dynamics import GeneralizedAlpha, PiecewiseLinear, TripleJump, simulate
from ..._misc.search import illinois
from ..._model.geometry import ReferenceRod
from ..._model.material import INCOMPRESSIBLE_BULK_RATIO, MooneyRivlin
from ..._model.paper_values import HOURGLASS_CONTROL_K
from ..._model.rod import make_rod
from ..._model.section import Section
from ..._solver.load_stepping import DirectSolve, LoadStepping
from ..._solver.tangent_check import TangentCheck
from ..._static import solve_equilibrium, solve_load_history
from ..._system import join_rods
from ..._vibration import free_matrices, natural_frequencies

try:
    from cosseratbench.scenario import End, EndCondition
    from cosseratbench.solver import Capability, Diverged
    from cosseratbench.trajectory import Trajectory
except ImportError as e:  # pragma: no cover - exercised only without the extra
    raise ImportError("cosserat_jax.cosseratbench needs the suite: pip install 'cosserat-jax[bench]'") from e


def _unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def nodal_frames(nodes: np.ndarray, element_d1: np.ndarray) -> np.ndarray:
    """Nodal directors (N+1, 3, 3) from node positions (N+1, 3) and element directors (N, 3).

    ``d1*`` at a node is the mean of its elements' directors projected normal to the nodal
    tangent (central difference; one-sided at the ends), ``d2* = t x d1*``.
    """
    t = np.empty_like(nodes)
    t[1:-1] = nodes[2:] - nodes[:-2]
    t[0], t[-1] = nodes[1] - nodes[0], nodes[-1] - nodes[-2]
    t = _unit(t)
    d1 = np.empty_like(nodes)
    d1[1:-1] = element_d1[:-1] + element_d1[1:]
    d1[0], d1[-1] = element_d1[0], element_d1[-1]
    d1 = _unit(d1 - np.einsum("ni,ni->n", d1, t)[:, None] * t)
    return np.stack([nodes, d1, np.cross(t, d1)], axis=1)


def element_d1(X) -> np.ndarray:
    """The suite's element directors (..., N, 3): the mean nodal ``d1*`` of each element,
    projected normal to the element and normalized."""
    X = np.asarray(X)
    t = _unit(np.diff(X[..., 0, :], axis=-2))
    d = 0.5 * (X[..., :-1, 1, :] + X[..., 1:, 1, :])
    return _unit(d - np.einsum("...i,...i->...", d, t)[..., None] * t)


def _profile(motion):
    """``(profile (T,), D (3,), Omega (3,))`` with displacement(t_k) = profile_k D and
    rotation(t_k) = profile_k Omega, profile scaled to a maximum of 1; else NotImplementedError."""
    disp = np.asarray(motion.displacement, float)
    rot = np.asarray(motion.rotation, float)
    both = np.concatenate([disp, rot], axis=1)
    k = int(np.argmax(np.linalg.norm(both, axis=1)))
    peak = both[k]
    if not np.linalg.norm(peak) > 0:
        return np.zeros(len(disp)), np.zeros(3), np.zeros(3)
    profile = both @ peak / (peak @ peak)
    if not np.allclose(np.outer(profile, peak), both, rtol=1e-9, atol=1e-12 * np.linalg.norm(peak)):
        raise NotImplementedError("cosserat-jax drives an end along one fixed displacement and rotation "
                                  "with one time profile; this motion changes direction")
    return profile, peak[:3], peak[3:]


class _RodProblem:
    """One scenario rod as a cosserat-jax rod, its initial state and its boundary."""

    def __init__(self, spec, n_elements: int, gravity, k: float, bulk_ratio: float = INCOMPRESSIBLE_BULK_RATIO):
        self.spec, self.n = spec, n_elements
        nodes = spec.nodes(n_elements)
        self.X0 = nodal_frames(nodes, spec.directors(n_elements))
        # the straight stress-free shape, along the chord, with the start's section vectors
        chord = _unit(nodes[-1] - nodes[0]) if np.linalg.norm(nodes[-1] - nodes[0]) > 1e-9 * spec.length \
            else _unit(nodes[1] - nodes[0])
        d1 = _unit(self.X0[0, 1] - (self.X0[0, 1] @ chord) * chord)
        s = np.linspace(0.0, spec.length, n_elements + 1)
        straight = np.stack([nodes[0] + s[:, None] * chord, np.broadcast_to(d1, (n_elements + 1, 3)),
                             np.broadcast_to(np.cross(chord, d1), (n_elements + 1, 3))], axis=1)
        ref = ReferenceRod(straight, section=Section.circle(spec.radius))
        m = spec.material
        material = MooneyRivlin.from_moduli(m.youngs_modulus, m.shear_modulus, bulk_ratio=bulk_ratio)
        self.rod = make_rod(ref, material, k=k, density=m.density)
        self.gravity = np.asarray(gravity, float)
        self.drive = None  # (node, times, profile, D, Omega) of a driven end
        for end, node in ((End.START, 0), (End.END, n_elements)):
            motion = spec.motion(end)
            if motion is not None:
                if self.drive is not None:
                    raise NotImplementedError("cosserat-jax drives one end of a rod at a time")
                self.drive = (node, np.asarray(motion.times, float)) + _profile(motion)

    def drive_predictor(self, X, df: float) -> np.ndarray:
        """Newton's guess after the drive factor grows by ``df``: each node moved and its
        section turned by its share ``s/L`` of the end's increment (``s`` from the other
        end), the straight rod's uniform response.  From ``X`` alone, the sudden turn of the
        driven end's element failed to converge for increments of 0.3 rad."""
        node, _, _, D, Omega = self.drive
        s = np.linspace(0.0, 1.0, self.n + 1)[:: 1 if node else -1][:, None]
        X = _turned_sections(np.asarray(X), df * s * np.asarray(Omega))
        X[:, 0] += df * s * np.asarray(D)
        return X

    def boundary(self, *, ramp: bool, drive=None) -> Boundary:
        """The boundary: held values reached at load factor 1, from the stress-free shape
        (``ramp``, statics) or held from the start (dynamics); ``drive``: the motion factor
        of a driven end (statics, one frame; None: the motion factor is the load factor)."""
        b = Boundary.free(self.rod.reference)
        for end, node in ((End.START, 0), (End.END, self.n)):
            b = self._end(b, end, node, ramp, drive)
        if ramp:
            b = self._held_spin(b)
        for load in self.spec.loads:
            b = b.load(0 if load.at is End.START else self.n, "d0", np.asarray(load.force, float))
        return b.gravity(self.gravity)

    def _held_spin(self, b):
        """``b`` with the spin of the sections about the centre line held, if no clamp does.

        Without a clamp, an isotropic rod's sections may all spin about the centre line at
        no cost: a zero eigenvalue that leaves a static state undetermined.  Holding the
        first section's d1* component along its reference d2* removes that spin and nothing
        else (the reaction vanishes by the symmetry).
        """
        if EndCondition.CLAMPED in (self.spec.start, self.spec.end):
            return b
        D1, D2 = (np.asarray(self.rod.reference.nodes[0, j]) for j in (1, 2))
        b = b.with_frame(0, "d1", np.stack([np.cross(D1, D2), D1, D2]))
        return b.fix(0, "d1", [2], value=0.0, ramp=False)

    def relaxed_sections(self) -> np.ndarray:
        """The initial state with its section vectors in equilibrium.

        The suite gives centre lines (for the pendulum: stretched, hanging in equilibrium)
        and the direction of ``d1``; the model's sections also stretch and shear under the
        axial force (the Poisson contraction ``nu eps``).  Left at their rest size, they
        start out of equilibrium: the penalty bulk modulus then puts ~330 times the axial
        stress on the section, and its ringing (and the axial force it carries) runs
        through the whole undamped motion.  This solves for the section vectors (``d1*``,
        ``d2*`` of every node) at the scenario's centroids, loads and gravity, a driven end
        held where its motion starts.
        """
        b = self.boundary(ramp=False, drive=0.0)
        frames = np.asarray(b.frames_at(0.0))[:, 0]  # d0*'s local basis (a sliding end's)
        for node in range(self.n + 1):
            b = b.fix(node, "d0", value=frames[node] @ self.X0[node, 0], ramp=False)
        sol = CosseratJaxSolver._newton(self, self._held_spin(b), jnp.asarray(self.X0))
        if not bool(sol.converged):
            raise Diverged(f"cosserat-jax: relaxing the initial sections failed: {sol.reason}", 0.0)
        return np.asarray(sol.X)

    def _end(self, b, end, node, ramp, drive):
        cond = self.spec.condition(end)
        if cond is EndCondition.FREE:
            return b
        motion = self.spec.motion(end)
        disp = rot = np.zeros(3)
        if motion is not None:
            disp, rot = self.drive[3], self.drive[4]
        x = self.X0[node]
        if motion is not None and motion.slides_along is not None:
            a = motion.axis
            e = np.eye(3)[int(np.argmin(np.abs(a)))]
            b1 = _unit(e - (e @ a) * a)
            axes = np.stack([b1, np.cross(a, b1), a])
            b = b.with_frame(node, "d0", axes)
            b = b.fix(node, "d0", [0, 1], value=axes[:2] @ (x[0] + (0 if drive is None else drive) * disp),
                      ramp=ramp)
        elif drive is not None:  # statics, one frame of a driven end
            b = b.fix(node, "d0", value=x[0] + drive * disp, ramp=ramp)
        elif motion is not None and np.any(disp):  # dynamics: from x0 towards x0 + D
            b = _start_at(b.fix(node, "d0", value=x[0] + disp), node, 0, x[0])
        else:
            b = b.fix(node, "d0", value=x[0], ramp=ramp)
        if cond is EndCondition.CLAMPED:
            b = b.fix(node, "d1", value=x[1], ramp=ramp).fix(node, "d2", value=x[2], ramp=ramp)
            if np.any(rot):
                b = b.rotate(node, rot if drive is None else drive * rot)
        return b


# quasi-static increments of a frictional scenario (`CosseratJaxSolver._on_obstacles`)
FRICTION_INCREMENTS = 8


def _obstacle(o):
    """The suite's plane or cylinder (finite, with closed ends) as ours."""
    if o.kind == "plane":
        return Plane(o.point, o.normal, friction=o.friction)
    if o.kind != "cylinder":
        raise NotImplementedError(f"cosserat-jax has no {o.kind!r} obstacle")
    return Cylinder(o.center, o.unit_axis, o.radius, friction=o.friction, length=o.length)


def _lifted(rod, contact: Contact, X0, gap: float, iterations: int = 20) -> np.ndarray:
    """``X0`` with its centroids pushed off the obstacles along the gaps' gradients until
    every gap is at least `gap` [m] (a drape given by points on the surface has chords that
    cut into a cylinder).  Sections move with their centroids."""
    X = np.array(X0)

    def gaps(x):
        return jnp.concatenate([g for g, _ in contact_gaps(rod, contact, x, exact=True).obstacle])

    deficit = jax.jit(lambda x: jnp.sum(jnp.square(jnp.minimum(gaps(x) - gap, 0.0))))
    for _ in range(iterations):
        g = np.asarray(gaps(jnp.asarray(X[:, 0])))
        if np.min(g[np.isfinite(g)]) >= gap * (1.0 - 1e-6):
            break
        # a Gauss-Newton step on the sum D of the squared deficits, D / |grad D|^2 grad D:
        # it removes half of a lone deficit, so the lift converges geometrically
        x = jnp.asarray(X[:, 0])
        grad = np.asarray(jax.grad(deficit)(x))
        X[:, 0] -= float(deficit(x)) / max(float(np.sum(grad**2)), 1e-300) * grad
    return X


def _stacked_references(problems, scenario, k: float, margin: float = 0.05) -> None:
    """Place the straight stress-free references of rods that touch (in place).

    Each is centred between its ends' initial places (so a symmetric scenario has a
    symmetric load path), and where two rods' initial states pass near each other, the later
    rod's reference is moved along gravity so that it lies on the same side of the earlier
    one as it does there, clear of it by ``margin`` [m] plus both radii: on the load path the
    rods then come down onto each other instead of through each other.  A translation of a
    stress-free reference changes no energy; only the path's start moves.
    """
    g = np.asarray(scenario.gravity, float)
    up = -g / np.linalg.norm(g) if np.linalg.norm(g) > 0 else np.array([0.0, 0.0, 1.0])
    refs = []
    for p in problems:
        R = np.asarray(p.rod.reference.nodes).copy()
        R[:, 0] += 0.5 * (p.X0[0, 0] + p.X0[-1, 0]) - 0.5 * (R[0, 0] + R[-1, 0])
        refs.append(R)
    for b in range(1, len(problems)):
        for a in range(b):
            xa, xb = problems[a].X0[:, 0], problems[b].X0[:, 0]
            d = np.linalg.norm(xa[:, None] - xb[None], axis=-1)
            ia, ib = np.unravel_index(np.argmin(d), d.shape)
            side = 1.0 if (xb[ib] - xa[ia]) @ up >= 0 else -1.0
            clear = margin + problems[a].spec.radius + problems[b].spec.radius
            deficit = clear - side * (refs[b][ib, 0] - refs[a][ia, 0]) @ up
            if deficit > 0:
                refs[b][:, 0] += side * deficit * up
    for p, R in zip(problems, refs):
        p.rod = make_rod(ReferenceRod(R, section=p.rod.reference.section), p.rod.material, k=k,
                         density=float(p.rod.density))


def highest_frequency(rod, boundary: Boundary, X) -> float:
    """The highest natural frequency [rad/s] of small motions about ``X`` (dense
    generalized eigenproblem of the free tangent and mass; ``|omega^2|``, so a prestressed
    initial state's negative eigenvalues do not hide a fast mode)."""
    w2 = np.asarray(natural_frequencies(rod, boundary, X).omega2)
    return float(np.sqrt(np.abs(w2).max()))


def _start_at(b: Boundary, node: int, director: int, value) -> Boundary:
    """``b`` with the load-factor-0 value of a held director set to ``value``."""
    return eqx.tree_at(lambda q: q.start, b, b.start.at[node, director].set(jnp.asarray(value)))


# A slack cable between pins swings about their line with a stiffness of order its weight
# times its sag, far below the section's: 1e-11 of the largest eigenvalue (the default of
# `TangentCheck`) would call that mode singular.
_SOFT_CHECK = TangentCheck(singular_tol=1e-15)
# equilibria solved along a quasi-static load path (the frames between are interpolated)
PATH_POINTS = 10
# fraction of symplectic Euler's stability limit 2 / omega_max taken as the step
STABILITY_FRACTION = 0.8
# implicit steps per period of the lowest elastic mode: the trapezoidal rule's period
# error (w h)^2 / 12 is then 1.6e-5, which with the suite's own nonlinear offset of the
# pendulum (2.0e-5) stays under its 5e-5 (300 steps gave 6.1e-5 at N = 50)
STEPS_PER_PERIOD = 450
# the same for the fourth-order `TripleJump`: its period error at 60 steps per period is
# 8e-6 (benchmarks/bench_implicit.py's cantilever), for 3 x 60 Newton solves against 450
TRIPLE_JUMP_STEPS_PER_PERIOD = 60
# a driven end (the twist experiment): generalized-alpha with rho_inf = 0, whose numerical
# damping of the section modes (amplification rho_inf at w h >> 1) stops their ringing from
# the sudden load; the mass-proportional damping of the quasi-static runs does not reach them
# (damping ratio c / (2 w) ~ 1e-5 there).  rho_inf = 0.8 was tried first: after the most
# twisted rod (1.06 of the critical twist) buckled, its total energy grew from 0.66 J to
# 246 J by 14.8 s (sections spinning at ~900 rad/s), where Newton failed at the smallest
# step; at T1/80 it still grew to 18 J; rho_inf = 0.5: to 1.17 J; rho_inf = 0: 0.657 J (N = 50,
# `benchmarks/README.md`).  The growth measurement is insensitive to the added damping of
# the slow modes (the suite fits s^2 + c s = a (twist - critical) for any c).
DRIVEN_STEPS_PER_PERIOD = 40
DRIVEN_RHO_INF = 0.0
# contact: the barrier's activation distance over the thinnest rod's radius (the crossing's
# gap at equilibrium then lies in (0, 5e-4 m) for its 5 mm ropes: 5e-4 rod lengths at most)
CONTACT_D_HAT = 0.1


def lowest_elastic_frequency(rod, boundary: Boundary, X) -> float:
    """The lowest natural frequency [rad/s] about ``X`` that is not a rigid motion
    (``w^2`` above `RIGID_MODE_RATIO` of the highest: a rigid mode's is round-off)."""
    w2 = np.asarray(natural_frequencies(rod, boundary, X).omega2)
    elastic = w2[w2 > RIGID_MODE_RATIO * np.abs(w2).max()]
    if elastic.size == 0:
        raise RuntimeError("no elastic mode at the initial state")
    return float(np.sqrt(elastic[0]))


def _save_times(times) -> np.ndarray:
    """The frame times padded to a bucket of ``max(128, 2^k)`` by repeating the last: the
    number of save times is a shape of the compiled run, so the suite's warm-up (2 frames)
    and its timed run (e.g. 101) then share one compilation (the step and the times are
    traced), and the timing leaves the compilation out as the suite intends."""
    n = max(128, 1 << int(np.ceil(np.log2(len(times)))))
    return np.concatenate([times, np.full(n - len(times), times[-1])])


class CosseratJaxSolver:
    """The cosseratbench `Solver` for cosserat-jax (see the module docstring).

    Arguments:
        time_step_scale: the suite's solver option; scales the symplectic step (fixed
            ends) or the implicit step (driven ends).
        k: hour-glass constant (default `HOURGLASS_CONTROL_K`).
        bulk_ratio: penalty bulk modulus over G where the suite's material is
            incompressible (``G = E/3``); Young's modulus comes out ``1/(3 bulk_ratio + 1)``
            low.  Lower values lower the section's highest frequency as
            ``sqrt(bulk_ratio)`` and with it the symplectic step count (100: 3x fewer steps
            for 0.33 % in E).
        relax_sections: start the dynamics with the section vectors in equilibrium at the
            scenario's centroids (`_RodProblem.relaxed_sections`); False starts them at
            their rest size along the suite's directors.
        integrator: fixed-end dynamics by ``"implicit"`` (default: the trapezoidal rule at
            `STEPS_PER_PERIOD` steps per lowest period), ``"triple-jump"`` (`TripleJump`,
            fourth order, at `TRIPLE_JUMP_STEPS_PER_PERIOD`) or ``"symplectic"`` (symplectic
            Euler at 0.8 of its stability limit).
        driven_quasi_static: a quasi-static scenario with a driven end (the twist
            experiment) by ``"dynamics"`` (default: the peers' damped dynamics, so the suite's
            growth measurement applies) or ``"static"`` (every frame the equilibrium at that
            time's end position).
    """

    name = "cosserat-jax"
    capabilities = frozenset({Capability.STRETCH, Capability.SHEAR, Capability.ROD_CONTACT,
                              Capability.PLANE_CONTACT, Capability.CYLINDER_CONTACT, Capability.ROD_FRICTION})

    def __init__(self, time_step_scale: float = 1.0, *, k: float = HOURGLASS_CONTROL_K,
                 bulk_ratio: float = INCOMPRESSIBLE_BULK_RATIO, relax_sections: bool = True,
                 integrator: str = "implicit", driven_quasi_static: str = "dynamics"):
        for name, value in (("time_step_scale", time_step_scale), ("bulk_ratio", bulk_ratio)):
            if not value > 0:
                raise ValueError(f"{name} must be > 0, got {value!r}")
        self.time_step_scale = float(time_step_scale)
        self.k = float(k)
        self.bulk_ratio = float(bulk_ratio)
        if not isinstance(relax_sections, (bool, np.bool_)):
            raise ValueError(f"relax_sections must be True or False, got {relax_sections!r}")
        self.relax_sections = bool(relax_sections)
        if integrator not in ("implicit", "triple-jump", "symplectic"):
            raise ValueError(f"integrator must be 'implicit', 'triple-jump' or 'symplectic', got {integrator!r}")
        self.integrator = integrator
        if driven_quasi_static not in ("dynamics", "static"):
            raise ValueError(f"driven_quasi_static must be 'dynamics' or 'static', got {driven_quasi_static!r}")
        self.driven_quasi_static = driven_quasi_static

    @property
    def backend_version(self) -> str:
        return f"cosserat-jax {importlib.metadata.version('cosserat-jax')}, jax {jax.__version__}"

    def settings(self, scenario, *, n_elements: int, n_frames: int) -> dict:
        driven = any(r.start_motion is not None or r.end_motion is not None for r in scenario.rods)
        damped = scenario.quasi_static and driven and self.driven_quasi_static == "dynamics"
        method = ("static Newton, exact tangent" if scenario.quasi_static and not damped else
                  f"generalized-alpha (rho_inf {DRIVEN_RHO_INF:g}), "
                  f"{DRIVEN_STEPS_PER_PERIOD / self.time_step_scale:g} steps per lowest period"
                  + (", mass-proportional damping 2 x slowest_frequency" if damped else "") if driven else
                  f"trapezoidal rule (generalized-alpha, rho_inf 1), {STEPS_PER_PERIOD / self.time_step_scale:g} "
                  "steps per lowest period" if self.integrator == "implicit" else
                  f"triple-jump composition of the trapezoidal rule (fourth order), "
                  f"{TRIPLE_JUMP_STEPS_PER_PERIOD / self.time_step_scale:g} steps per lowest period"
                  if self.integrator == "triple-jump" else
                  f"symplectic Euler, step {STABILITY_FRACTION * self.time_step_scale:g} x 2/omega_max")
        return {"model": "Rubin Cosserat points, full clamp, circular section",
                "hourglass_k": self.k,
                "material": f"Mooney-Rivlin from (E, G), penalty bulk {self.bulk_ratio:g} G at G = E/3",
                "bulk_ratio": self.bulk_ratio, "method": method,
                "damping_rate": 2.0 * scenario.slowest_frequency() if damped else 0.0,
                "relax_sections": self.relax_sections and (damped or not scenario.quasi_static),
                "contact": f"IPC barrier, d_hat {CONTACT_D_HAT:g} x radius (statics; dynamics frictionless, "
                           "generalized-alpha with the pairs' coupling); smoothed Coulomb friction over eps_d = "
                           "radius / 10 of slip, quasi-static increments (one rod)"}

    def run(self, scenario, *, n_elements: int, n_frames: int) -> Trajectory:
        """Simulate ``scenario`` with ``n_elements`` elements per rod; ``n_frames`` frames
        from t = 0 to ``scenario.duration``."""
        frictional = any(r.friction > 0 for r in scenario.rods) or any(o.friction > 0 for o in scenario.obstacles)
        times = np.linspace(0.0, scenario.duration, n_frames)
        problems = [_RodProblem(r, n_elements, scenario.gravity, self.k, self.bulk_ratio) for r in scenario.rods]
        touching = bool(scenario.obstacles) or bool(scenario.self_contact) or len(problems) > 1
        driven = any(p.drive is not None for p in problems)
        if touching and (driven or not scenario.quasi_static):
            states = self._dynamic_contact(problems, scenario, times)
        elif frictional or any(o.kind != "plane" for o in scenario.obstacles):
            states = [self._on_obstacles(problems, scenario, times)]
        elif scenario.obstacles or scenario.self_contact or len(problems) > 1:
            states = self._in_contact(problems, scenario, times)
        else:
            states = [self._rod(p, scenario, times) for p in problems]
        return Trajectory(times, tuple(X[:, :, 0] for X in states), tuple(element_d1(X) for X in states))

    def _in_contact(self, problems, scenario, times) -> list:
        """The rods together, with contact between them (and themselves, with the scenario's
        ``self_contact``) and against its planes (`join_rods`, `Contact`, ``d_hat`` =
        `CONTACT_D_HAT` x the thinnest radius), in statics: the load path from the straight
        stress-free shapes (`_stacked_references`), ends moved to their places and loads
        applied together; frame 0 the initial state, the last two the equilibrium, the
        frames between drawn by linear interpolation."""
        radius = min(p.spec.radius for p in problems)
        planes = tuple(Plane(o.point, o.normal) for o in scenario.obstacles)
        contact = Contact(obstacles=planes, self_contact=bool(scenario.self_contact), d_hat=CONTACT_D_HAT * radius)
        _stacked_references(problems, scenario, self.k)
        try:
            system = join_rods([p.rod for p in problems], [p.boundary(ramp=True) for p in problems], contact)
        except ValueError as e:
            raise NotImplementedError(f"cosserat-jax: {e}") from None
        sol = solve_equilibrium(system.rod, system.boundary, stepping=LoadStepping(steps=8, max_increments=2000),
                                check=_SOFT_CHECK, throw=False)
        if not bool(sol.converged):
            raise Diverged(f"cosserat-jax: the static solve in contact did not converge at load factor "
                           f"{float(sol.load_factor):.4g}: {sol.reason}", float(times[-1]))
        X0 = np.concatenate([p.X0 for p in problems])
        n = len(times)
        w = np.minimum(1.0, np.arange(n) / max(n - 2, 1))[:, None, None, None]
        frames = (1.0 - w) * X0 + w * np.asarray(sol.X)
        return [part.swapaxes(0, 1) for part in system.split(frames.swapaxes(0, 1))]  # (frames, nodes, 3, 3)

    def _dynamic_contact(self, problems, scenario, times) -> list:
        """Rods in frictionless contact in dynamics: the rods together (`join_rods`) with
        the barrier against the obstacles, between the rods and, with the scenario's
        ``self_contact``, within each (``d_hat`` `CONTACT_D_HAT` x the thinnest radius), by
        `GeneralizedAlpha` with the pairs' coupling in its tangent.  A driven end as in
        `_driven` (``rho_inf`` `DRIVEN_RHO_INF`, `DRIVEN_STEPS_PER_PERIOD` steps per lowest
        elastic period at the initial state, the rods' common drive profile), and a
        quasi-static scenario with mass-proportional damping critical for its slowest mode,
        as the peers reach the rest state; otherwise undamped, `STEPS_PER_PERIOD` steps per
        period and ``rho_inf = 1``.  The sections start relaxed."""
        if any(r.friction > 0 for r in scenario.rods) or any(o.friction > 0 for o in scenario.obstacles):
            # measured on the pile at N = 30, its first 0.2 s: 240 steps rejected for 253
            # accepted (Newton fails where the rope is fed onto the frictional floor, also
            # with eps_v = 1e-2, 40 iterations or a residual line search), 150 s warm
            raise NotImplementedError("cosserat-jax does not run frictional contact in dynamics through the suite "
                                      "yet: its implicit steps fail to converge where the rope meets the floor")
        drives = [p.drive for p in problems if p.drive is not None]
        if any(not (np.array_equal(d[1], drives[0][1]) and np.array_equal(d[2], drives[0][2])) for d in drives):
            raise NotImplementedError("cosserat-jax drives the ends of several rods with one time profile")
        for p in problems:
            p.X0 = p.relaxed_sections()
        X0 = np.concatenate([p.X0 for p in problems])
        radius = min(p.spec.radius for p in problems)
        contact = Contact(obstacles=tuple(_obstacle(o) for o in scenario.obstacles),
                          self_contact=bool(scenario.self_contact), d_hat=CONTACT_D_HAT * radius)
        bs = [p.boundary(ramp=False) for p in problems]
        try:
            system = join_rods([p.rod for p in problems], bs, contact)
        except ValueError as e:
            raise NotImplementedError(f"cosserat-jax: {e}") from None
        X0 = jnp.asarray(X0)
        # the periods without the barrier (off at the initial state)
        T = 2.0 * np.pi / lowest_elastic_frequency(system.rod, system.boundary.with_contact(None), X0)
        damping = 2.0 * scenario.slowest_frequency() if scenario.quasi_static else 0.0
        kwargs = {}
        if drives:
            _, mt, prof = drives[0][:3]
            kwargs["motion"] = PiecewiseLinear(ts=jnp.asarray(mt, jnp.float64), values=jnp.asarray(prof, jnp.float64))
            per_period, rho = DRIVEN_STEPS_PER_PERIOD, DRIVEN_RHO_INF
        else:
            per_period, rho = STEPS_PER_PERIOD, 1.0
        dt = min(T * self.time_step_scale / per_period, float(times[1] - times[0]))
        traj = simulate(system.rod, system.boundary, t1=float(times[-1]), X0=X0,
                        ts=jnp.asarray(_save_times(times)), dt0=dt, solver=GeneralizedAlpha(rho_inf=rho),
                        rayleigh=Rayleigh(alpha=damping), throw=False, **kwargs)
        if not bool(traj.completed):
            raise Diverged(f"cosserat-jax: stopped at t = {float(traj.t_reached):.6g} s: "
                           f"{traj.reason or 'the step budget was exhausted'}", float(traj.t_reached))
        frames = np.asarray(traj.X)[: len(times)]
        return [part.swapaxes(0, 1) for part in system.split(frames.swapaxes(0, 1))]

    def _on_obstacles(self, problems, scenario, times) -> np.ndarray:
        """One rod on obstacles with friction, or on cylinders (the capstan), in
        quasi-static increments at the full load from the scenario's initial state
        (`solve_load_history`: friction lagged over each, `Contact`'s default smoothing
        ``eps_d = r / 10``, so a held rope creeps by less than ``eps_d`` an increment).  At
        most `FRICTION_INCREMENTS` increments, spread evenly over the frames.  The initial
        state is lifted off the obstacles to a gap of a quarter of ``d_hat`` where its
        chords cut in (`_lifted`) and its sections relaxed.  The suite's finite cylinders are
        ours, closed ends included.  An increment with no equilibrium
        -- friction cannot hold the rod: it slides off -- raises `Diverged` at its frame's
        time."""
        if len(problems) > 1 or scenario.self_contact or not scenario.quasi_static:
            raise NotImplementedError("cosserat-jax models friction for one rod on obstacles in quasi-static "
                                      "scenarios only (not between rods, in self-contact or in dynamics here)")
        p = problems[0]
        if p.drive is not None:
            raise NotImplementedError("cosserat-jax models friction without driven ends here")
        contact = Contact(obstacles=tuple(_obstacle(o) for o in scenario.obstacles),
                          d_hat=CONTACT_D_HAT * p.spec.radius)
        p.X0 = _lifted(p.rod, contact, p.X0, 0.25 * CONTACT_D_HAT * p.spec.radius)
        p.X0 = p.relaxed_sections()
        b = p._held_spin(p.boundary(ramp=False)).with_contact(contact)
        n = min(len(times) - 1, FRICTION_INCREMENTS)
        # frame k shows the state after round(k n / (frames - 1)) increments
        frame_of = np.rint(np.arange(len(times)) * n / max(len(times) - 1, 1)).astype(int)
        path = solve_load_history(p.rod, [b] * n, X0=jnp.asarray(p.X0))
        if not bool(path[-1].converged):
            raise Diverged(f"cosserat-jax: no static equilibrium at increment {len(path)}: friction cannot hold "
                           f"the rod (it slides): {path[-1].reason}",
                           float(times[np.searchsorted(frame_of, len(path))]))
        states = np.stack([p.X0] + [np.asarray(sol.X) for sol in path])
        return states[frame_of]

    def _rod(self, p: _RodProblem, scenario, times) -> np.ndarray:
        if scenario.quasi_static and not (p.drive is not None and self.driven_quasi_static == "dynamics"):
            return self._static(p, times)
        b = p.boundary(ramp=False)
        X0 = jnp.asarray(p.relaxed_sections() if self.relax_sections else p.X0)
        if p.drive is None and self.integrator in ("implicit", "triple-jump"):
            T = 2.0 * np.pi / lowest_elastic_frequency(p.rod, b, X0)
            fourth = self.integrator == "triple-jump"
            per_period = TRIPLE_JUMP_STEPS_PER_PERIOD if fourth else STEPS_PER_PERIOD
            dt = min(T * self.time_step_scale / per_period, float(times[1] - times[0]))
            traj = simulate(p.rod, b, t1=float(times[-1]), X0=X0, ts=jnp.asarray(_save_times(times)), dt0=dt,
                            solver=TripleJump() if fourth else GeneralizedAlpha(rho_inf=1.0), throw=False)
        elif p.drive is not None:
            # the peers' route to the held states: mass-proportional damping, critical for
            # the scenario's slowest mode (the suite's `slowest_frequency`)
            traj = self._driven(p, b, X0, times, damping=2.0 * scenario.slowest_frequency()
                                if scenario.quasi_static else 0.0)
        elif p.drive is None:
            dt = STABILITY_FRACTION * self.time_step_scale * 2.0 / highest_frequency(p.rod, b, X0)
            steps = int(np.ceil(times[-1] / dt))
            traj = simulate(p.rod, b, t1=float(times[-1]), X0=X0, ts=jnp.asarray(times), dt0=dt,
                            solver=diffrax.SemiImplicitEuler(), max_steps=int(2 ** np.ceil(np.log2(steps + 16))),
                            throw=False)
        else:
            traj = self._driven(p, b, X0, times, damping=0.0)
        if not bool(traj.completed):
            raise Diverged(f"cosserat-jax: stopped at t = {float(traj.t_reached):.6g} s: "
                           f"{traj.reason or 'the step budget was exhausted'}", float(traj.t_reached))
        return np.asarray(traj.X)[: len(times)]  # (simulate appends the time reached)

    def _driven(self, p: _RodProblem, b: Boundary, X0, times, *, damping: float):
        """A driven end by `GeneralizedAlpha` (``rho_inf`` `DRIVEN_RHO_INF`) at
        ``time_step_scale`` times ``T1 / DRIVEN_STEPS_PER_PERIOD`` (``T1`` the lowest elastic
        period at ``X0``), with mass-proportional damping ``damping`` [1/s]."""
        _, mt, prof = p.drive[:3]
        # a traced table, so that rods with other motions reuse the compilation
        factor = PiecewiseLinear(ts=jnp.asarray(mt, jnp.float64), values=jnp.asarray(prof, jnp.float64))
        T = 2.0 * np.pi / lowest_elastic_frequency(p.rod, b, X0)
        dt = min(T * self.time_step_scale / DRIVEN_STEPS_PER_PERIOD, float(times[1] - times[0]))
        return simulate(p.rod, b, t1=float(times[-1]), X0=X0, ts=jnp.asarray(_save_times(times)), dt0=dt,
                        motion=factor, solver=GeneralizedAlpha(rho_inf=DRIVEN_RHO_INF),
                        rayleigh=Rayleigh(alpha=damping), throw=False)

    def _static(self, p: _RodProblem, times) -> np.ndarray:
        """Frame 0: the initial state.  Then the load path from the stress-free straight
        shape (ends moved to their initial places, loads ramped), the last two frames at the
        full load; with a driven end, the equilibria passed through as it moves (each by
        Newton from the previous frame)."""
        n = len(times)
        frames = np.empty((n,) + p.X0.shape)
        frames[0] = p.X0
        X = p.rod.reference.nodes
        if p.drive is None:
            # equilibria at PATH_POINTS load factors; the frames between them are drawn by
            # linear interpolation (the path is shown, not a result); the last two frames
            # are the equilibrium at the full load
            b = p.boundary(ramp=True)
            lams = np.linspace(0.0, 1.0, min(PATH_POINTS, n - 1) + 1)
            states = [np.asarray(X)]
            for lam0, lam in itertools.pairwise(lams):
                states.append(self._solve(p, b, float(lam), states[-1], float(lam0), times[-1] * lam))
            states = np.stack(states)
            ramp = np.minimum(1.0, np.arange(1, n) / max(n - 2, 1))
            j = np.clip(np.searchsorted(lams, ramp) - 1, 0, len(lams) - 2)
            w = ((ramp - lams[j]) / (lams[j + 1] - lams[j]))[:, None, None, None]
            frames[1:] = (1 - w) * states[j] + w * states[j + 1]
            frames[-2:] = states[-1]
            return frames
        _, mt, prof = p.drive[:3]
        f_prev = float(np.interp(0.0, mt, prof))
        X = self._solve(p, p.boundary(ramp=True, drive=f_prev), 1.0, X, 0.0, 0.0)
        for i in range(1, n):
            f = float(np.interp(times[i], mt, prof))
            X = self._drive(p, X, f_prev, f, times[i])
            frames[i] = X
            f_prev = f
        return frames

    def _drive(self, p, X, f0, f1, t):
        """The equilibrium at drive factor ``f1`` from the one at ``f0``: Newton from the
        predictor, and where that fails, the same in 4, then 16 sub-increments (measured: the
        twist experiment's rod at 1.04 of the critical twist, N = 50, failed a single 0.19 rad
        increment at 30 % of its ramp that sub-increments pass)."""
        for parts in (1, 4, 16):
            Y, f, ok = X, f0, True
            for g in np.linspace(f0, f1, parts + 1)[1:]:
                sol = self._newton(p, p.boundary(ramp=True, drive=float(g)), p.drive_predictor(Y, g - f))
                if not bool(sol.converged):
                    ok = False
                    break
                Y, f = np.asarray(sol.X), g
            if ok:
                return Y
        raise Diverged(f"cosserat-jax: the static solve did not converge: {sol.reason}", float(t))

    @staticmethod
    def _newton(p, b, X):
        return solve_equilibrium(p.rod, b, load=1.0, X0=X, stepping=DirectSolve(max_newton=50), check=_SOFT_CHECK,
                                 throw=False)

    def _solve(self, p, b, lam, X, lam0, t):
        """Equilibrium at ``lam`` continued from ``X`` at ``lam0``."""
        sol = solve_equilibrium(p.rod, b, load=lam, X0=X, load_start=lam0, stepping=LoadStepping(steps=8),
                                check=_SOFT_CHECK, throw=False)
        if not bool(sol.converged):
            raise Diverged(f"cosserat-jax: the static solve did not converge: {sol.reason}", float(t))
        return np.asarray(sol.X)


@eqx.filter_jit
def _lowest_free(rod, boundary, X):
    """Lowest eigenvalue of the tangent on ``boundary``'s free components at ``X``."""
    return jnp.linalg.eigvalsh(free_matrices(rod, boundary, X)[0])[0]


def _turned_sections(X, rotation_vectors):
    """``X`` (n, 3, 3) with each node's d1*, d2* turned by its rotation vector (n, 3)."""
    theta = np.linalg.norm(rotation_vectors, axis=1, keepdims=True)
    a = rotation_vectors / np.where(theta > 0, theta, 1.0)
    out = X.copy()
    for j in (1, 2):  # Rodrigues
        v = X[:, j]
        out[:, j] = (v * np.cos(theta) + np.cross(a, v) * np.sin(theta)
                     + a * np.sum(a * v, axis=1, keepdims=True) * (1 - np.cos(theta)))
    return out


def critical_drive(spec, n_elements: int, *, k: float = HOURGLASS_CONTROL_K,
                   bulk_ratio: float = INCOMPRESSIBLE_BULK_RATIO, tol: float = 1e-9) -> dict:
    """Where a driven rod of the suite loses stability, from the tangent's lowest eigenvalue.

    The suite measures the twist experiment's critical twist from the damped growth of a
    disturbance, which a static solver has none of.  This is the same quantity from the
    static model: the rod's straight stress-free shape (no imperfection), its loads at full
    value and the driven end at a fraction ``f`` of its motion's peak.  The straight
    equilibrium at each ``f`` is found with the centroids held on the chord (their
    reactions vanish by symmetry), and regula falsi on ``f`` brackets the sign change of
    the lowest eigenvalue of the rod's tangent there, its centroids free.

    Arguments:
        spec: a cosseratbench `Rod` with one driven end.
        n_elements: elements of the rod.
        tol: width of the final bracket on ``f``.

    Returns:
        ``{"fraction": f_c, "converged": bool, "lowest_at_zero": lowest eigenvalue of the
        untwisted rod}``; the critical motion is ``f_c`` times the motion's peak.
    """
    p = _RodProblem(spec, n_elements, np.zeros(3), k, bulk_ratio)
    if p.drive is None:
        raise ValueError("critical_drive needs a rod with a driven end")

    def held_straight(b):
        # the interior centroids held on the chord: the straight equilibrium (whose lateral
        # reactions vanish by symmetry) without the near-null mode that, next to the
        # bifurcation, lets Newton wander onto the nearby subcritical buckled branch
        ref = np.asarray(p.rod.reference.nodes)
        t = _unit(ref[-1, 0] - ref[0, 0])
        axes = np.stack([ref[0, 1], ref[0, 2], t])
        for node in range(1, n_elements):
            b = b.with_frame(node, "d0", axes).fix(node, "d0", [0, 1], value=axes[:2] @ ref[node, 0], ramp=False)
        return b

    sol = solve_equilibrium(p.rod, held_straight(p.boundary(ramp=True, drive=0.0)), load=1.0,
                            stepping=LoadStepping(steps=8), check=_SOFT_CHECK, throw=False)
    if not bool(sol.converged):
        raise RuntimeError(f"critical_drive: the loaded, untwisted rod did not converge: {sol.reason}")
    known = [(0.0, sol.X, float(_lowest_free(p.rod, p.boundary(ramp=True, drive=0.0), sol.X)))]

    def lowest(f):
        # march from the nearest state found in steps of at most 0.05 of the motion
        f0, X, w = min(known, key=lambda q: abs(q[0] - f))
        steps = np.linspace(f0, f, int(np.ceil(abs(f - f0) / 0.05)) + 1)
        for g0, g in itertools.pairwise(steps):
            guess = p.drive_predictor(X, g - g0)
            b = p.boundary(ramp=True, drive=float(g))
            sol = CosseratJaxSolver._newton(p, held_straight(b), guess)
            if not bool(sol.converged):
                return float("nan")
            X, w = sol.X, float(_lowest_free(p.rod, b, sol.X))
            known.append((float(g), X, w))
        return w

    at_zero = known[0][2]
    # bracket the sign change, then regula falsi (Illinois) on it, stopped on its width
    lo, hi = 0.9, 1.1
    flo, fhi = lowest(lo) / at_zero, lowest(hi) / at_zero
    while not (flo > 0 > fhi):
        if not np.isfinite(flo) or flo <= 0:
            lo *= 0.9
            flo = lowest(lo) / at_zero
        if not np.isfinite(fhi) or fhi >= 0:
            hi *= 1.1
            fhi = lowest(hi) / at_zero
        if hi > 4.0 or lo < 0.05:
            return {"fraction": float("nan"), "converged": False, "lowest_at_zero": at_zero}
    if hi - lo > tol:
        lo, _, hi, _, _, _ = illinois(lambda f: (lowest(f) / at_zero, True), lo, flo, hi, fhi,
                                      stop=lambda a, b, x, fx: abs(b - a) <= tol, max_iter=200)
    f, ok = 0.5 * (lo + hi), hi - lo <= tol
    return {"fraction": f, "converged": bool(ok), "lowest_at_zero": at_zero}
