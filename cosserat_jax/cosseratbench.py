"""cosserat-jax as a solver of the cosseratbench suite (optional extra ``cosserat-jax[bench]``).

Registered under the entry point group ``cosseratbench.solvers`` as ``cosserat-jax``, so
``cosseratbench`` finds it without a fork.  How scenarios map onto the model:

* each rod: a straight stress-free reference of the rod's rest length with a circular
  section of its radius (`Section.circle`); material ``MooneyRivlin.from_moduli(E, G)``
  (the suite's ``G = E/3`` is the incompressible limit: penalty bulk modulus
  ``1000 G``, Young's modulus 3.3e-4 low); hour-glass control ``k = 0.1``;
* the initial state: the scenario's nodes, nodal section vectors from its element
  directors (``d1*`` their mean projected normal to the nodal tangent, ``d2* = t x d1*``);
* ends: ``pinned`` holds ``d0*``, ``clamped`` holds ``d0*, d1*, d2*`` (a full clamp: the
  section, not a rigid end element); point loads are dead forces on ``d0*``; gravity
  through (B.2);
* driven ends: a motion whose displacement and rotation follow one common time profile
  (``profile(t) * (D, Omega)``, e.g. the twist experiment's turning clamp) is the
  boundary's motion factor; ``slides_along`` frees ``d0*`` along that axis;
* ``quasi_static`` scenarios: the static solver (exact-tangent Newton).  Frame 0 is the
  initial state; the others follow the load path from the straight stress-free shape
  (ends moved to their initial places and loads applied together, the load factor
  0 -> 1: equilibria at `PATH_POINTS` factors, interpolated between), and the last two
  frames are the equilibrium at the full load.  With a driven end every frame is the
  equilibrium at that time's end position (Newton from the previous frame).  Without a
  clamp, one component of the first section is held to remove the free spin of an
  isotropic rod about its centre line (a zero eigenvalue);
* other scenarios: `simulate` (Tsit5, adaptive), no damping added;
* output directors: each element's ``(d1*_I + d1*_{I+1})/2`` projected normal to the
  element and normalized (the suite's ``d1``).

Not modelled, raising `NotImplementedError` (reported "unsupported"): obstacles
(cylinders, planes), friction, motions that do not follow one time profile.  Rod-rod and
self-contact are not modelled either: rods are solved independently (capability
``rod_contact`` is not claimed, so the suite does not run experiments that need it).
A numerical breakdown raises the suite's `Diverged` with the time.
"""

import importlib.metadata
import itertools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._boundary import Boundary
from ._constants import HOURGLASS_CONTROL_K
from ._dynamics import simulate
from ._energy import make_rod
from ._geometry import ReferenceRod
from ._material import MooneyRivlin
from ._section import Section
from ._static import solve_equilibrium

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

    def __init__(self, spec, n_elements: int, gravity, k: float):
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
        self.rod = make_rod(ref, MooneyRivlin.from_moduli(m.youngs_modulus, m.shear_modulus), k=k,
                            density=m.density)
        self.gravity = np.asarray(gravity, float)
        self.drive = None  # (node, times, profile, D, Omega) of a driven end
        for end, node in ((End.START, 0), (End.END, n_elements)):
            motion = spec.motion(end)
            if motion is not None:
                if self.drive is not None:
                    raise NotImplementedError("cosserat-jax drives one end of a rod at a time")
                self.drive = (node, np.asarray(motion.times, float)) + _profile(motion)

    def boundary(self, *, ramp: bool, drive=None) -> Boundary:
        """The boundary: held values reached at load factor 1, from the stress-free shape
        (``ramp``, statics) or held from the start (dynamics); ``drive``: the motion factor
        of a driven end (statics, one frame; None: the motion factor is the load factor)."""
        b = Boundary.free(self.rod.reference)
        for end, node in ((End.START, 0), (End.END, self.n)):
            b = self._end(b, end, node, ramp, drive)
        if ramp and EndCondition.CLAMPED not in (self.spec.start, self.spec.end):
            # Without a clamp, an isotropic rod's sections may all spin about the centre
            # line at no cost: a zero eigenvalue that leaves the static state undetermined.
            # Holding the first section's d1* component along its reference d2* removes
            # that spin and nothing else (the reaction vanishes by the symmetry).
            D1, D2 = (np.asarray(self.rod.reference.nodes[0, j]) for j in (1, 2))
            b = b.with_frame(0, "d1", np.stack([np.cross(D1, D2), D1, D2]))
            b = b.fix(0, "d1", [2], value=0.0, ramp=False)
        for load in self.spec.loads:
            b = b.load(0 if load.at is End.START else self.n, "d0", np.asarray(load.force, float))
        return b.gravity(self.gravity)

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


def _start_at(b: Boundary, node: int, director: int, value) -> Boundary:
    """``b`` with the load-factor-0 value of a held director set to ``value``."""
    return eqx.tree_at(lambda q: q.start, b, b.start.at[node, director].set(jnp.asarray(value)))


# A slack cable between pins swings about their line with a stiffness of order its weight
# times its sag, far below the section's: 1e-11 of the largest eigenvalue (the default of
# `solve_equilibrium`) would call that mode singular.
_SOFT = 1e-15
# equilibria solved along a quasi-static load path (the frames between are interpolated)
PATH_POINTS = 10


class CosseratJaxSolver:
    """The cosseratbench `Solver` for cosserat-jax (see the module docstring).

    Arguments:
        time_step_scale: the suite's solver option; scales the integrator's relative
            tolerance (steps are adaptive: Tsit5 with a PID controller).
        k: hour-glass constant (default `HOURGLASS_CONTROL_K`).
        rtol: relative tolerance of the dynamics at ``time_step_scale = 1``.
    """

    name = "cosserat-jax"
    capabilities = frozenset({Capability.STRETCH, Capability.SHEAR})

    def __init__(self, time_step_scale: float = 1.0, *, k: float = HOURGLASS_CONTROL_K, rtol: float = 1e-6):
        if not time_step_scale > 0:
            raise ValueError(f"time_step_scale must be > 0, got {time_step_scale!r}")
        self.time_step_scale = float(time_step_scale)
        self.k = float(k)
        self.rtol = float(rtol) * self.time_step_scale

    @property
    def backend_version(self) -> str:
        return f"cosserat-jax {importlib.metadata.version('cosserat-jax')}, jax {jax.__version__}"

    def settings(self, scenario, *, n_elements: int, n_frames: int) -> dict:
        return {"model": "Rubin Cosserat points, full clamp, circular section",
                "hourglass_k": self.k, "material": "Mooney-Rivlin from (E, G), penalty bulk 1000 G at G = E/3",
                "method": "static Newton, exact tangent" if scenario.quasi_static else "Tsit5, PID",
                "rtol": None if scenario.quasi_static else self.rtol, "self_contact": "not modelled"}

    def run(self, scenario, *, n_elements: int, n_frames: int) -> Trajectory:
        """Simulate ``scenario`` with ``n_elements`` elements per rod; ``n_frames`` frames
        from t = 0 to ``scenario.duration``."""
        if scenario.obstacles:
            raise NotImplementedError("cosserat-jax does not model contact with obstacles (cylinders, planes)")
        if any(r.friction > 0 for r in scenario.rods):
            raise NotImplementedError("cosserat-jax does not model friction")
        times = np.linspace(0.0, scenario.duration, n_frames)
        states = [self._rod(_RodProblem(r, n_elements, scenario.gravity, self.k), scenario, times)
                  for r in scenario.rods]
        return Trajectory(times, tuple(X[:, :, 0] for X in states), tuple(element_d1(X) for X in states))

    def _rod(self, p: _RodProblem, scenario, times) -> np.ndarray:
        if scenario.quasi_static:
            return self._static(p, times)
        factor = None
        if p.drive is not None:
            _, mt, prof = p.drive[:3]
            factor = lambda t: jnp.interp(t, jnp.asarray(mt), jnp.asarray(prof))
        traj = simulate(p.rod, p.boundary(ramp=False), t1=float(times[-1]), X0=jnp.asarray(p.X0),
                        ts=jnp.asarray(times), motion=factor, rtol=self.rtol, atol=1e-6 * self.rtol,
                        throw=False)
        if not bool(traj.completed):
            raise Diverged(f"cosserat-jax: {traj.reason or 'the step budget was exhausted'}", float(traj.t_reached))
        return np.asarray(traj.X)[: len(times)]  # (simulate appends the time reached)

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
        f0 = float(np.interp(0.0, mt, prof))
        X = self._solve(p, p.boundary(ramp=True, drive=f0), 1.0, X, 0.0, 0.0)
        for i in range(1, n):
            b = p.boundary(ramp=True, drive=float(np.interp(times[i], mt, prof)))
            X = self._solve(p, b, 1.0, X, None, times[i])
            frames[i] = X
        return frames

    def _solve(self, p, b, lam, X, lam0, t):
        """Equilibrium at ``lam`` continued from ``X`` at ``lam0`` (None: Newton from ``X``)."""
        if lam0 is None:
            sol = solve_equilibrium(p.rod, b, load=lam, X0=X, continuation=False, max_newton=50,
                                    singular_tol=_SOFT, throw=False)
        else:
            sol = solve_equilibrium(p.rod, b, load=lam, X0=X, load_start=lam0, load_steps=8,
                                    singular_tol=_SOFT, throw=False)
        if not bool(sol.converged):
            raise Diverged(f"cosserat-jax: the static solve did not converge: {sol.reason}", float(t))
        return np.asarray(sol.X)

