"""Post-processing of equilibria: section forces and couples, moments, curvature, strains.

The functions are jitted: they are mostly called outside any jit, on solutions and along
load paths, where each would dispatch -- and on first use compile -- dozens of single
operations per rod size; called so, their traced programs are also kept between processes
(`exported_jit`).  Under an outer `jit`, `grad` or `vmap` they trace inline."""

import jax
import jax.numpy as jnp
import numpy as np

from ._boundary import Boundary
from ._contact import Contact, contact_energy, contact_gaps
from ._custom_types import Directors
from ._misc.exported import exported_jit
from ._model.energy import element_energy, strain_energy
from ._model.kinematics import element_directors, rod_kinematics
from ._model.material import material_axis
from ._model.rod import Rod
from ._potential import external_work


def _element_node_gradients(rod: Rod, X: Directors, g=None):
    """d(m Sigma - body-force work)/d(X_I, X_{I+1}) of every element: (N, 2, 3, 3)."""
    g = jnp.zeros(3) if g is None else g

    def energy_of_pair(pair, eref, material, psi_e, m, y0):
        d = element_directors(pair, eref.length[None])[0]
        return element_energy(d, eref, material, psi_e) - m * jnp.einsum("i,ik,k->", y0, d, g)

    pairs = jnp.stack([X[:-1], X[1:]], axis=1)
    return jax.vmap(jax.grad(energy_of_pair), in_axes=(0, 0, material_axis(rod.material), 0, 0, 0))(
        pairs, rod.reference.elements, rod.material, rod.psi, rod.mass, rod.inertia[:, 0, :]
    )


@exported_jit
def section_couples(rod: Rod, X: Directors, body_force=None) -> Directors:
    """Forces and director couples ``m^{0*}, m^{1*}, m^{2*}`` on every section (143, 148).

    ``m^{j*}_I`` acts on the element side whose outward normal makes an acute angle with
    ``d_3`` of element I: at node 1 it is ``-d E_1/d X_1``, at node I >= 2 it is
    ``d E_{I-1}/d X_I`` (static form of (148), body force included when given).

    Returns:
        (N+1, 3, 3): ``[node, j, xyz]``; [N] for ``j = 0``, [N m] for ``j = 1, 2``.
    """
    grads = _element_node_gradients(rod, X, body_force)
    return jnp.concatenate([-grads[:1, 0], grads[:, 1]], axis=0)


@exported_jit
def section_moments(X: Directors, couples: Directors) -> jax.Array:
    """Moments ``m*_I = d1*_I x m^{1*}_I + d2*_I x m^{2*}_I`` (144), (N+1, 3) [N m]."""
    return jnp.cross(X[:, 1], couples[:, 1]) + jnp.cross(X[:, 2], couples[:, 2])


def nodal_reactions(rod: Rod, boundary: Boundary, X: Directors, lam=1.0) -> Directors:
    """The forces and director couples the supports exert on the rod at an equilibrium
    ``X`` under `boundary` at load factor `lam`: ``dE/dX + dE_contact/dX - dW_ext/dX`` (N+1, 3, 3) [N for
    ``d0*``, N m for ``d1*, d2*``], global components.

    At free components it is the residual (zero to the solver's tolerance); at prescribed
    ones it is the reaction.  Reactions and applied loads balance: the strain energy is
    invariant under rigid motions, so its forces sum to zero and so do their moments.
    """
    return _nodal_reactions(rod, boundary, jnp.asarray(X, jnp.float64), jnp.asarray(lam, jnp.float64))


@exported_jit
def _nodal_reactions(rod, boundary, X, lam):
    # the obstacles' and self-contact's barrier forces act on the rod like the loads
    f_int = jax.grad(lambda Y: strain_energy(rod, Y) + contact_energy(rod, boundary.contact, Y))(X)
    f_ext = jax.grad(lambda Y: external_work(rod, boundary, Y, lam))(X)
    return f_int - f_ext


def end_reactions(rod: Rod, boundary: Boundary, X: Directors, lam=1.0) -> list:
    """The reaction at every node with a prescribed component (the held ends): a list of
    ``{"node", "force" [N], "moment" [N m]}`` in global components, the moment about the
    section's centroid, ``d1* x r^1 + d2* x r^2`` of the reaction couples (144)."""
    r = np.asarray(nodal_reactions(rod, boundary, jnp.asarray(X), lam))
    Xn = np.asarray(X)
    held = np.flatnonzero(boundary.fixed.reshape(boundary.n_nodes, -1).any(axis=1))
    return [{"node": int(i), "force": r[i, 0].tolist(),
             "moment": (np.cross(Xn[i, 1], r[i, 1]) + np.cross(Xn[i, 2], r[i, 2])).tolist()} for i in held]


def section_forces(rod: Rod, X: Directors, body_force=None) -> dict:
    """The resultant force ``m^{0*}`` (143) [N] and moment ``m*`` (144) [N m] on every
    section (N+1), on the side whose outward normal makes an acute angle with ``d_3`` of
    the element it bounds: ``{"force": (N+1, 3), "moment": (N+1, 3)}`` as lists."""
    c = section_couples(rod, jnp.asarray(X), body_force)
    return {"force": np.asarray(c[:, 0]).tolist(), "moment": np.asarray(section_moments(jnp.asarray(X), c)).tolist()}


def bending_stiffness(rod: Rod):
    """``E* I*`` [N m^2] with ``I* = I1`` of the section (``H^3 W / 12`` for the rectangle, (E.3))."""
    return rod.material.young * rod.reference.section.I1


@exported_jit
def clamp_curvature(rod: Rod, X: Directors, body_force=None) -> jax.Array:
    """``kappa(0) = m*_1 . e2 / (E* I*)`` (163) [1/m]."""
    m = section_moments(X, section_couples(rod, X, body_force))
    return m[0, 1] / bending_stiffness(rod)


@exported_jit
def nodal_stretches(X: Directors) -> jax.Array:
    """Section stretches ``(lambda_1, lambda_2) = (|d1*|, |d2*|)`` per node (N+1, 2)."""
    return jnp.linalg.norm(X[:, 1:], axis=-1)


@exported_jit
def axial_stretches(rod: Rod, X: Directors) -> jax.Array:
    """Axial stretch ``lambda_3 = |d_3|`` of every element (N,)."""
    d = element_directors(X, rod.reference.elements.length)
    return jnp.linalg.norm(d[:, 3], axis=-1)


@exported_jit
def strains(rod: Rod, X: Directors) -> dict:
    """Engineering strains (84): ``eps1, eps2`` per node, ``eps3`` and ``epsv = J - 1`` per element."""
    lam = nodal_stretches(X)
    kin = rod_kinematics(X, rod.reference)
    return {
        "eps1": lam[:, 0] - 1,
        "eps2": lam[:, 1] - 1,
        "eps3": axial_stretches(rod, X) - 1,
        "epsv": kin.J - 1,
    }


@exported_jit
def section_angle(X: Directors) -> jax.Array:
    """In-plane rotation ``theta`` of every section, ``d1* ~ cos t e1 - sin t e3`` (154) [rad]."""
    return jnp.arctan2(-X[:, 1, 2], X[:, 1, 0])


@exported_jit
def hourglass_indicator(X: Directors) -> jax.Array:
    """Alternation of the nodal section stretches ``|d1*|``, ``|d2*|``.

    The max over both families of ``max_I |lambda_{I+1} - 2 lambda_I + lambda_{I-1}| / 4``
    restricted to sign-alternating second differences: 0 for smooth fields, the hour-glass
    amplitude for the checkerboard modes ``kappa^1_1``/``kappa^2_2``.
    """
    lam = nodal_stretches(X)
    if lam.shape[0] < 4:  # alternation needs two second differences
        return jnp.array(0.0)
    second = lam[2:] - 2 * lam[1:-1] + lam[:-2]
    alternating = second[1:] * second[:-1] < 0
    amp = jnp.where(alternating, jnp.minimum(jnp.abs(second[1:]), jnp.abs(second[:-1])), 0.0)
    return jnp.max(amp) / 4


@exported_jit
def self_contact(rod: Rod, X: Directors, *, thickness=None, exclude=None):
    """Self-contact check of the deformed lateral surface (no contact forces), on the
    geometry of contact (`cosserat_jax.Contact`): each element a segment between its end
    centroids with the tube radius `contact_radius` (half the larger section extent of a
    rectangle, ``H/2`` for the paper's square).

    The tube has diameter `thickness` (default ``2 contact_radius``); two elements at least
    `exclude` apart in reference arclength between their nearest ends (default ``4
    contact_radius``, ``2 H`` for a square, so that neighbours, which always touch, are
    ignored) are in contact when their segments are closer than `thickness` -- the pairs
    and the exact segment distance that `Contact(self_contact=True)` checks.

    Returns:
        ``(touching, gap)``: a bool and the smallest ``distance - thickness`` [m] over the
        checked pairs (negative: the surfaces overlap).
    """
    # each element's own tube (`ElementReference.radius`: the rods of a system differ)
    r = None if thickness is None else 0.5 * jnp.asarray(thickness)
    ex = 4.0 * jnp.max(rod.reference.elements.radius) if exclude is None else exclude
    gaps = contact_gaps(rod, Contact(self_contact=True, radius=r, exclude=ex), jnp.asarray(X)[:, 0], exact=True)
    gap = jnp.min(gaps.pairs[0]) if gaps.pairs[0].size else jnp.array(jnp.inf)
    return gap < 0, gap
