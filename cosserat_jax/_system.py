"""Several rods in one problem: a `RodSystem` joins them into one chain of elements.

`join_rods` appends the rods' elements one after the other with an inert *link* element
between consecutive rods (zero volume, zero mass, zero energy whatever its nodes do: the
padding elements of `pad_rod`), so the joined rod's potential is the sum of the rods' and
every solver -- statics, continuation, stability, vibration, dynamics -- treats the system
as it treats one rod.  The tangent stays block tridiagonal (a link couples nothing); only
contact between the rods (`Contact.between_rods`, set here) and self-contact couple distant
nodes, and then the dense tangent is used (`requires_dense_tangent`).  The element pairs of
different rods are told apart by the links (`self_pairs`).

The rods of one system share the material, the density and the section (the joined rod
has one of each: `Rod.material`, `ReferenceRod.section`); their geometry, constitutive
constants (``k``), element counts and boundaries are their own.  Joints between rod ends
are not modelled yet.
"""

import dataclasses
import itertools

import equinox as eqx
import jax
import numpy as np

from ._boundary import Boundary
from ._contact import Contact
from ._misc.arrays import to_jax
from ._model.rod import Rod


class RodSystem(eqx.Module):
    """Rods solved together.

    Attributes:
        rod: the joined rod (`join_rods`): the rods' elements with an inert link between
            consecutive rods.
        boundary: the joined boundary, with the system's `Contact` (``between_rods``).
        nodes: per rod, its ``(first, stop)`` node indices in the joined arrays (static).
    """

    rod: Rod
    boundary: Boundary
    nodes: tuple = eqx.field(static=True)

    @property
    def n_rods(self) -> int:
        return len(self.nodes)

    def split(self, X):
        """The joined state ``X`` (N+1, 3, 3) (or any array with the nodes first) as a list
        with one array per rod."""
        return [X[a:b] for a, b in self.nodes]


def _same(name, values):
    first = jax.tree_util.tree_leaves(values[0])
    for k, v in enumerate(values[1:], 1):
        leaves = jax.tree_util.tree_leaves(v)
        if (jax.tree_util.tree_structure(v) != jax.tree_util.tree_structure(values[0])
                or not all(np.array_equal(np.asarray(a), np.asarray(b)) for a, b in zip(first, leaves))):
            raise ValueError(f"the rods of a system share one {name}; rod {k}'s differs from rod 0's")


def _concat(arrays):
    return to_jax(np.concatenate([np.asarray(a) for a in arrays], axis=0))


def join_rods(rods, boundaries, contact: Contact | None = None) -> RodSystem:
    """Join rods and their boundaries into one `RodSystem`.

    Arguments:
        rods: a sequence of `Rod` (concrete, not traced; one material, density and
            section).
        boundaries: one `Boundary` per rod (its ends, loads; one body force for all).
        contact: obstacles and contact settings for the system (`Contact`); the rods
            repel each other (``between_rods``) and, with ``self_contact``, themselves.
            None: the rods do not interact at all.

    Returns:
        A `RodSystem`; solve it as one rod: ``solve_equilibrium(system.rod,
        system.boundary)``, and take each rod's part with ``system.split(X)``.
    """
    rods, boundaries = list(rods), list(boundaries)
    if len(rods) < 1 or len(rods) != len(boundaries):
        raise ValueError(f"give one boundary per rod: {len(rods)} rods, {len(boundaries)} boundaries")
    for k, (rod, b) in enumerate(zip(rods, boundaries)):
        if not isinstance(rod, Rod) or not isinstance(b, Boundary):
            raise TypeError(f"rods[{k}] must be a Rod and boundaries[{k}] a Boundary")
        b.check(rod.reference)
        if b.contact is not None:
            raise ValueError(f"boundaries[{k}] has its own contact: give the system's as contact=")
    _same("material", [r.material for r in rods])
    _same("density", [r.density for r in rods])
    _same("section", [r.reference.section for r in rods])
    _same("body force (gravity)", [b.body_force for b in boundaries])
    if len(rods) == 1:
        b = boundaries[0] if contact is None else boundaries[0].with_contact(contact)
        return RodSystem(rod=rods[0], boundary=b, nodes=((0, rods[0].n_elements + 1),))

    def with_links(get):
        # per-element arrays of every rod, a copy of the previous rod's last element between
        parts = []
        for k, r in enumerate(rods):
            a = np.asarray(get(r))
            if k:
                parts.append(np.asarray(get(rods[k - 1]))[-1:])
            parts.append(a)
        return _concat(parts)

    el0 = rods[0].reference.elements
    names = [f.name for f in dataclasses.fields(el0)]
    values = {n: with_links(lambda r, n=n: getattr(r.reference.elements, n)) for n in names}
    # the links: zero volume, so inert (`ElementReference.inert`); rod k's nodes start at
    # ends[k], and the link before it is element ends[k] - 1
    ends = np.cumsum([0] + [r.n_elements + 1 for r in rods])
    link_index = ends[1:-1] - 1
    volume = np.asarray(values["volume"]).copy()
    volume[link_index] = 0.0
    values["volume"] = to_jax(volume)
    elements = dataclasses.replace(el0, **values)
    reference = eqx.tree_at(lambda r: (r.nodes, r.elements), rods[0].reference,
                            (_concat([r.reference.nodes for r in rods]), elements))
    rod = dataclasses.replace(rods[0], reference=reference, psi=_joined_psi(rods, with_links),
                              inertia=with_links(lambda r: r.inertia))
    b0 = boundaries[0]
    mask = sum((tuple(b.mask) for b in boundaries), ())
    joined = dataclasses.replace(
        b0,
        mask=mask,
        **{name: _concat([getattr(b, name) for b in boundaries])
           for name in ("start", "value", "frame", "rotation", "loads", "moments")},
        free_index=to_jax(np.flatnonzero(~np.array(mask, bool))),
    )
    if contact is not None:
        contact = dataclasses.replace(contact, between_rods=True)
    return RodSystem(rod=rod, boundary=joined.with_contact(contact),
                     nodes=tuple((int(a), int(b)) for a, b in itertools.pairwise(ends)))


def _joined_psi(rods, with_links):
    """The rods' constitutive constants (every leaf has a leading element axis) joined,
    the links taking a copy of the previous rod's last element's."""
    leaves0, tree = jax.tree_util.tree_flatten(rods[0].psi)
    joined = []
    for i in range(len(leaves0)):
        joined.append(with_links(lambda r, i=i: jax.tree_util.tree_leaves(r.psi)[i]))
    return jax.tree_util.tree_unflatten(tree, joined)
