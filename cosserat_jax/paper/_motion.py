"""Dynamic problems: vibration of cantilevers and free rods, a released cantilever and a
free rod thrown with spin (the dynamics issue's worked cases; CLI ``vibrate`` and
``release``).  SI units; the paper's rod by default (`paper_rod`: ``L0 = 1 m``,
``mu* = 10 GPa``, ``nu* = 0.25``, density 7800 kg/m^3).
"""

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .._boundary import Boundary
from .._dynamics import Trajectory, default_dynamics_solver, simulate
from .._mass import mass_operator
from .._misc.validate import check_int_at_least, check_positive
from .._model.paper_values import BEAM_FREE_FREE_K, DEFAULT_DENSITY, PAPER_K, PAPER_SLENDERNESS
from .._model.rod import Rod
from .._static import solve_equilibrium
from .._vibration import natural_frequencies
from ._rod import cantilever_boundary, load_unit, paper_rod

__all__ = [
    "CLAMPED_FREE_ROOTS",
    "FREE_FREE_ROOTS",
    "KINDS",
    "ReleaseResult",
    "beam_root",
    "bernoulli_euler_hz",
    "mode_kind",
    "released_cantilever",
    "rigid_velocity",
    "signal_frequency",
    "support_boundary",
    "thrown_rod",
    "vibration",
]

# Roots of the Bernoulli-Euler frequency equations: cos(b) cosh(b) = -1 (clamped-free)
# and cos(b) cosh(b) = 1 (free-free); higher ones tend to (2n-1) pi/2 and (2n+1) pi/2.
CLAMPED_FREE_ROOTS = (1.8751040687119611, 4.6940911329741745, 7.8547574382376126, 10.995540734875467)
"""The first roots of ``cos b cosh b = -1`` (a clamped-free Bernoulli-Euler beam)."""
FREE_FREE_ROOTS = (BEAM_FREE_FREE_K, 7.8532046240958376, 10.995607838001671, 14.137165491257464)
"""The first roots of ``cos b cosh b = 1`` (a free-free Bernoulli-Euler beam)."""


def beam_root(support: str, n: int) -> float:
    """n-th (1-based) root ``beta_n L`` of the Bernoulli-Euler frequency equation."""
    roots = CLAMPED_FREE_ROOTS if support == "cantilever" else FREE_FREE_ROOTS
    if n <= len(roots):
        return roots[n - 1]
    return (2 * n - 1) * np.pi / 2 if support == "cantilever" else (2 * n + 1) * np.pi / 2


def bernoulli_euler_hz(rod: Rod, support: str, n: int, plane: int = 1) -> float:
    """``(beta_n L)^2 / (2 pi L^2) sqrt(E I / (rho A))`` [Hz] of a straight rectangular rod.

    ``plane = 1``: displacement along ``D1*`` (``I = W H^3 / 12``); ``2``: along ``D2*``.
    """
    ref = rod.reference
    H, W, L = float(ref.height), float(ref.width), float(ref.total_length)
    I = W * H**3 / 12 if plane == 1 else H * W**3 / 12
    E, rho = float(rod.material.young), float(rod.density)
    return beam_root(support, n) ** 2 / (2 * np.pi * L**2) * np.sqrt(E * I / (rho * H * W))


KINDS = ("bending-1", "bending-2", "axial", "torsion", "section-shear", "section-extension")
"""The mode kinds `mode_kind` tells apart."""


# one program per rod size for the eager calls of `mode_kind` (not each small operation)
_mass_operator = eqx.filter_jit(mass_operator)


def mode_kind(rod: Rod, mode) -> str:
    """Label a mode shape (N+1, 3, 3) of a straight rod along ``e3`` by where its kinetic
    energy sits (lumped by the diagonal of the mass operator).

    ``bending-1``: ``d0*`` along ``e1`` with ``d1*`` tilting (bending in the e1-e3 plane);
    ``bending-2``: the same in the e2-e3 plane; ``axial``: ``d0* . e3``; ``torsion``: the
    antisymmetric part of ``(d1* . e2, d2* . e1)``; ``section-shear``: its symmetric part;
    ``section-extension``: ``d1* . e1``, ``d2* . e2``.
    """
    m = np.asarray(_mass_operator(rod).diag)
    w = np.stack([m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]], axis=1)  # (n, 3) per director family
    P = np.asarray(mode)
    tors = 0.5 * (P[:, 1, 1] - P[:, 2, 0])
    shear = 0.5 * (P[:, 1, 1] + P[:, 2, 0])
    scores = [
        np.sum(w[:, 0] * P[:, 0, 0] ** 2 + w[:, 1] * P[:, 1, 2] ** 2),
        np.sum(w[:, 0] * P[:, 0, 1] ** 2 + w[:, 2] * P[:, 2, 2] ** 2),
        np.sum(w[:, 0] * P[:, 0, 2] ** 2),
        np.sum((w[:, 1] + w[:, 2]) * tors**2),
        np.sum((w[:, 1] + w[:, 2]) * shear**2),
        np.sum(w[:, 1] * P[:, 1, 0] ** 2 + w[:, 2] * P[:, 2, 1] ** 2),
    ]
    return KINDS[int(np.argmax(scores))]


def support_boundary(rod: Rod, support: str) -> Boundary:
    """``"cantilever"``: the partial clamp of (156) at node 1; ``"free"``: no constraint."""
    if support == "cantilever":
        return cantilever_boundary(rod.reference, 0.0, 90.0)
    if support == "free":
        return Boundary.free(rod.reference)
    raise ValueError(f"support must be 'cantilever' or 'free', got {support!r}")


def vibration(n_elements=32, slenderness=PAPER_SLENDERNESS, *, support="cantilever", inertia="paper",
              modes=6, k=PAPER_K, density=DEFAULT_DENSITY) -> dict:
    """The lowest `modes` elastic natural frequencies about the reference (CLI ``vibrate``).

    Rigid-body modes of a free rod (frequencies below 1e-4 of the first Bernoulli-Euler
    value) are left out.  Each mode is labelled by `mode_kind`; ``bernoulli_euler_hz`` holds,
    for a bending mode, the Bernoulli-Euler frequency of the same order in the same plane
    (``None`` for other kinds).

    Returns:
        ``{"frequencies_hz", "bernoulli_euler_hz", "mode_kinds", "ratio_to_bernoulli_euler"}``.
    """
    check_int_at_least("modes", modes, 1)
    rod = paper_rod(n_elements, slenderness, k=k, inertia=inertia, density=density)
    b = support_boundary(rod, support)
    # the lowest pairs only (O(N) above EIGEN_THRESHOLD free unknowns): the wanted modes,
    # a free rod's six rigid ones and two to spare
    wanted = min(modes + (6 if support == "free" else 0) + 2, b.n_free)
    vib = natural_frequencies(rod, b, rod.reference.nodes, 0.0, modes=wanted)
    f = np.asarray(vib.frequencies_hz)
    w2 = np.asarray(vib.omega2)
    floor = 1e-4 * bernoulli_euler_hz(rod, support, 1)
    elastic = [i for i in range(len(f)) if f[i] > floor and w2[i] > 0][: modes + 2]
    kind_of = {i: mode_kind(rod, vib.modes[i]) for i in elastic}
    # a square section's bending pairs are degenerate (equal frequencies to round-off):
    # within such a cluster the order of the eigensolver is arbitrary, so the modes are
    # listed by their label, the same whichever solver found them
    cluster, c = {}, 0
    for j, i in enumerate(elastic):
        c += int(j > 0 and f[i] > f[elastic[j - 1]] * (1.0 + 1e-6))
        cluster[i] = c
    keep = sorted(elastic, key=lambda i: (cluster[i], kind_of[i]))[:modes]
    kinds, be, counts = [], [], {1: 0, 2: 0}
    for i in keep:
        kind = kind_of[i]
        kinds.append(kind)
        if kind.startswith("bending"):
            plane = int(kind[-1])
            counts[plane] += 1
            be.append(bernoulli_euler_hz(rod, support, counts[plane], plane))
        else:
            be.append(None)
    freqs = [float(f[i]) for i in keep]
    return {
        "frequencies_hz": freqs,
        "bernoulli_euler_hz": be,
        "mode_kinds": kinds,
        "ratio_to_bernoulli_euler": [None if b_ is None else fi / b_ for fi, b_ in zip(freqs, be)],
    }


def signal_frequency(ts, x) -> float:
    """Frequency [Hz] of an oscillating signal from its mean-level crossings (linear
    interpolation between samples); NaN when fewer than three crossings."""
    ts, x = np.asarray(ts), np.asarray(x)
    y = x - 0.5 * (x.max() + x.min())
    i = np.where(np.sign(y[:-1]) * np.sign(y[1:]) < 0)[0]
    if len(i) < 3:
        return float("nan")
    tc = ts[i] - y[i] * (ts[i + 1] - ts[i]) / (y[i + 1] - y[i])
    return float((len(tc) - 1) / (2 * (tc[-1] - tc[0])))


class ReleaseResult(eqx.Module):
    """A cantilever released from its statically deflected state (SI units).

    Attributes:
        rod, boundary: the problem (the deflecting force removed at ``t = 0``).
        trajectory: the motion (`Trajectory`; its ``result`` is this result's).
        eigen_frequency_hz: the first natural frequency about the reference [Hz].
        frequency_hz: the frequency of the history's first-mode coordinate [Hz].
        tip_frequency_hz: that of the tip's ``d0* . e1`` [Hz].
    """

    rod: Rod
    boundary: Boundary
    trajectory: Trajectory
    eigen_frequency_hz: float
    frequency_hz: float
    tip_frequency_hz: float

    @property
    def result(self):
        return self.trajectory.result

    @property
    def reason(self) -> str:
        return self.trajectory.reason

    @property
    def tip(self):
        """(n, 3) tip positions ``d0*`` of the last node."""
        return np.asarray(self.trajectory.X[:, -1, 0])

    @property
    def energy_drift(self) -> float:
        """``max |E(t) - E(0)| / E(0)`` of the total energy (no damping: conserved)."""
        E = np.asarray(self.trajectory.total)[np.asarray(self.trajectory.saved)]
        return float(np.max(np.abs(E - E[0])) / abs(E[0]))

    def to_json(self) -> dict:
        return {"frequency_hz": self.frequency_hz, "energy_drift": self.energy_drift,
                "steps": int(self.trajectory.steps), "eigen_frequency_hz": self.eigen_frequency_hz,
                "tip_frequency_hz": self.tip_frequency_hz,
                "completed": bool(self.trajectory.completed)}


def released_cantilever(n_elements=32, load=0.001, periods=5.0, *, slenderness=PAPER_SLENDERNESS, k=PAPER_K,
                        inertia="paper", density=DEFAULT_DENSITY, solver=None, dt0=None, rtol=1e-8,
                        atol=1e-12, samples_per_period=100, damping=None,
                        progress=False) -> ReleaseResult:
    """Deflect the cantilever statically by ``P/(mu* A) = load`` (vertical tip force), remove
    the force at ``t = 0`` and integrate `periods` periods of the first bending mode.

    ``frequency_hz`` is `signal_frequency` of the first-mode coordinate of the history,
    ``tip_frequency_hz`` that of the tip's ``d0* . e1``; the eigen-analysis about the
    reference gives `eigen_frequency_hz` to compare with.  ``solver``: default
    `diffrax.Tsit5` (the `release` command's contract: its tolerances are Tsit5's), or any
    solver `simulate` takes (e.g. `GeneralizedAlpha()` with ``dt0``).
    """
    check_positive("load", load)
    check_positive("periods", periods)
    check_int_at_least("samples_per_period", samples_per_period, 1)
    rod = paper_rod(n_elements, slenderness, k=k, inertia=inertia, density=density)
    P = load_unit(rod, load)
    b = cantilever_boundary(rod.reference, P, 90.0)
    static = solve_equilibrium(rod, b, load=1.0)
    vib = natural_frequencies(rod, b, rod.reference.nodes, 0.0)
    f0 = float(vib.frequencies_hz[0])
    t1 = periods / f0
    n_save = int(np.ceil(periods * samples_per_period)) + 1
    # Tsit5 unless asked: the `release` command's contract (its --rtol/--atol are Tsit5's)
    solver = default_dynamics_solver() if solver is None else solver
    traj = simulate(rod, b, t1=t1, X0=static.X, load=0.0, n_save=n_save, solver=solver,
                    dt0=dt0, rtol=rtol, atol=atol, damping=damping, progress=progress)
    ok = np.asarray(traj.saved)
    ts = np.asarray(traj.ts)[ok]
    # modal coordinate q1 = phi1 . M (X - X_ref): the release excites the higher modes too,
    # which bias the tip's crossings (0.24 % over two periods at N = 8); q1 filters them out
    Mphi = mass_operator(rod).mv(vib.modes[0])
    q1 = jnp.einsum("nij,tnij->t", Mphi, traj.X[ok] - rod.reference.nodes)
    return ReleaseResult(rod, b, traj, f0, signal_frequency(ts, q1),
                         signal_frequency(ts, np.asarray(traj.X[ok][:, -1, 0, 0])))


def rigid_velocity(X, omega, velocity, origin=(0.0, 0.0, 0.0)):
    """Nodal director rates of the rigid motion ``v + omega x (x - origin)`` (N+1, 3, 3):
    ``d0*`` moves with the body, ``d1*, d2*`` rotate with it."""
    X = jnp.asarray(X)
    w = jnp.asarray(omega, jnp.float64)
    rate = jnp.cross(w, X)
    rate = rate.at[:, 0].set(jnp.cross(w, X[:, 0] - jnp.asarray(origin)) + jnp.asarray(velocity))
    return rate


def thrown_rod(n_elements=4, slenderness=PAPER_SLENDERNESS, *, spin=(0.0, 50.0, 5.0), velocity=(1.0, 0.0, 2.0),
               t1=0.05, solver=None, dt0=None, rtol=1e-10, atol=1e-13, n_save=101,
               inertia="paper", k=PAPER_K) -> tuple[Rod, Trajectory]:
    """A free-free rod thrown with spin `spin` [rad/s] about its centre and velocity
    `velocity` [m/s]: the spin strains it (centrifugal stretching), linear and angular
    momentum are conserved.  Returns ``(rod, trajectory)``."""
    rod = paper_rod(n_elements, slenderness, k=k, inertia=inertia)
    X0 = rod.reference.nodes
    centre = 0.5 * (X0[0, 0] + X0[-1, 0])
    V0 = rigid_velocity(X0, spin, velocity, centre)
    solver = default_dynamics_solver() if solver is None else solver
    traj = simulate(rod, Boundary.free(rod.reference), t1=t1, X0=X0, V0=V0, solver=solver,
                    dt0=dt0, rtol=rtol, atol=atol, n_save=n_save)
    return rod, traj
