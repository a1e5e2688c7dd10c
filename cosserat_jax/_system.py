"""Several rods in one problem: a `RodSystem` joins them into one chain of elements.

`join_rods` appends the rods' elements one after the other with an inert *link* element
between consecutive rods (zero volume, zero mass, zero energy whatever its nodes do: the
padding elements of `pad_rod`), so the joined rod's potential is the sum of the rods' and
every solver -- statics, continuation, stability, vibration, dynamics -- treats the system
as it treats one rod.  The tangent stays block tridiagonal (a link couples nothing); only
contact between the rods (`Contact.between_rods`, set here) and self-contact couple distant
nodes, and then the dense tangent is used (`requires_dense_tangent`).  The element pairs of
different rods are told apart by the links (`self_pairs`).

Each rod keeps its own geometry, section, material, density, constitutive constants
(``k``), element count and boundary: the joined rod's per-element arrays carry them (the
reference constants, `Rod.psi`, `Rod.inertia`; the contact tube `ElementReference.radius`),
rods of different materials an `ElementMaterials` and of different densities a density per
element.  The joined `ReferenceRod.section` is the first rod's (the joined rod's plots and
records draw every rod with it).  The materials must be of one class (e.g. all
`MooneyRivlin`), and the rods share one body force.

Joints (`Joint`) tie rod ends by elimination: a *pinned* joint makes one end's centroid the
other's, a *welded* one its section directors too (`Boundary.tied`); the follower's tied
components are no unknowns, so the equilibrium satisfies the joint exactly and its forces
are the Lagrange multipliers' without any being introduced.  A joint couples nodes that are
not neighbours in the joined chain, so a problem with joints takes the dense tangent
(`requires_dense_tangent`): statics, stability, continuation and the implicit gradients;
vibration the dense problem in the reduced coordinates (`free_matrices`: the mass
``J^T M J``); dynamics refuses joints for now.
"""

import dataclasses
import itertools

import equinox as eqx
import jax
import numpy as np

from ._boundary import Boundary
from ._contact import Contact, default_stiffness
from ._misc.arrays import to_jax
from ._model.material import ElementMaterials, material_axis
from ._model.rod import Rod


JOINT_KINDS = ("welded", "pinned")
ENDS = ("start", "end")


class Joint(eqx.Module):
    """A rigid joint between two rod ends of a `RodSystem`.

    Attributes:
        kind: ``"welded"`` (centroid and section tied: the ends move as one rigid section)
            or ``"pinned"`` (centroid tied, the sections free to turn).
        a: ``(rod, end)``: the rod's index (from 0) and ``"start"`` or ``"end"``.
        b: the other end, the same way.
    """

    kind: str = eqx.field(static=True)
    a: tuple = eqx.field(static=True)
    b: tuple = eqx.field(static=True)

    def __check_init__(self):
        if self.kind not in JOINT_KINDS:
            raise ValueError(f"joint kind must be one of {JOINT_KINDS}, got {self.kind!r}")
        for name in ("a", "b"):
            end = getattr(self, name)
            if (not isinstance(end, tuple) or len(end) != 2 or isinstance(end[0], bool)
                    or not isinstance(end[0], (int, np.integer)) or end[1] not in ENDS):
                raise ValueError(f"joint {name} must be (rod index, 'start' or 'end'), got {end!r}")
        if self.a == self.b:
            raise ValueError(f"a joint ties two different ends, got a = b = {self.a!r}")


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


def _equal(values) -> bool:
    """Whether the pytrees `values` are all alike (structure and leaves)."""
    first = jax.tree_util.tree_leaves(values[0])
    return all(jax.tree_util.tree_structure(v) == jax.tree_util.tree_structure(values[0])
               and all(np.array_equal(np.asarray(a), np.asarray(b)) for a, b in zip(first, jax.tree_util.tree_leaves(v)))
               for v in values[1:])


def _same(name, values):
    for k in range(1, len(values)):
        if not _equal([values[0], values[k]]):
            raise ValueError(f"the rods of a system share one {name}; rod {k}'s differs from rod 0's")


def _system_stiffness(rods, joined: Rod, contact: Contact):
    """The barrier stiffness of a system whose rods differ in section, material or
    density: the largest of the rods' defaults (`default_stiffness`, with the system's
    ``d_hat`` and length); `contact`'s own, or None (the default of the joined rod), else."""
    if contact.stiffness is not None or _equal([(r.reference.section, r.material, r.density) for r in rods]):
        return contact.stiffness
    d_hat = contact.settings(joined)[1]
    el = joined.reference.elements
    L = np.sum(np.where(np.asarray(el.inert), 0.0, np.asarray(el.length)))
    load = max(float(default_stiffness(r.material.young, r.reference.section, r.density, L)) for r in rods)
    return to_jax(np.asarray(load / float(d_hat)))


def _concat(arrays):
    return to_jax(np.concatenate([np.asarray(a) for a in arrays], axis=0))


def join_rods(rods, boundaries, contact: Contact | None = None, joints=()) -> RodSystem:
    """Join rods and their boundaries into one `RodSystem`.

    Arguments:
        rods: a sequence of `Rod` (concrete, not traced; materials of one class).
        boundaries: one `Boundary` per rod (its ends, loads; one body force for all).
        contact: obstacles and contact settings for the system (`Contact`); the rods
            repel each other (``between_rods``) and, with ``self_contact``, themselves.
            None: the rods do not interact at all (except through `joints`).
        joints: a sequence of `Joint` between rod ends (a rod's end may also be joined to
            its own start: a ring).  Ends that joints tie together form one joint; at most
            one of them may have the tied components prescribed, and it then leads.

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
    for k, r in enumerate(rods):
        if material_axis(r.material) is not None or np.ndim(r.density):
            raise ValueError(f"rods[{k}] has a material or density per element (a joined system's rod?): "
                             "join the rods it was made of instead")
    _same("body force (gravity)", [b.body_force for b in boundaries])
    joints = tuple(joints)
    for k, joint in enumerate(joints):
        if not isinstance(joint, Joint):
            raise TypeError(f"joints[{k}] must be a Joint, got {type(joint).__name__}")
        for end in (joint.a, joint.b):
            if not 0 <= end[0] < len(rods):
                raise ValueError(f"joints[{k}] names rod {end[0]}, and the system has rods 0 to {len(rods) - 1}")
    if len(rods) == 1 and not joints:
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
    # the link before rod k takes rod k-1's material and density (it is inert)
    counts = [r.n_elements + (k < len(rods) - 1) for k, r in enumerate(rods)]
    material = rods[0].material if _equal([r.material for r in rods]) else \
        ElementMaterials.of([r.material for r in rods], counts)
    density = rods[0].density if _equal([r.density for r in rods]) else \
        to_jax(np.repeat([float(r.density) for r in rods], counts))
    rod = dataclasses.replace(rods[0], reference=reference, psi=_joined_psi(rods, with_links),
                              inertia=with_links(lambda r: r.inertia), material=material, density=density)
    b0 = boundaries[0]
    mask = sum((tuple(b.mask) for b in boundaries), ())
    joined = dataclasses.replace(
        b0,
        mask=mask,
        **{name: _concat([getattr(b, name) for b in boundaries])
           for name in ("start", "value", "frame", "rotation", "loads", "moments")},
        free_index=to_jax(np.flatnonzero(~np.array(mask, bool))),
        held_loads=None if all(b.held_loads is None for b in boundaries) else _concat(
            [np.zeros(b.start.shape) if b.held_loads is None else b.held_loads for b in boundaries]),
    )
    nodes = tuple((int(a), int(b)) for a, b in itertools.pairwise(ends))
    joined, pinned = _with_joints(joined, np.asarray(reference.nodes), nodes, joints)
    if contact is not None:
        contact = dataclasses.replace(contact, between_rods=len(rods) > 1, joined=pinned,
                                      stiffness=_system_stiffness(rods, rod, contact))
    return RodSystem(rod=rod, boundary=joined.with_contact(contact), nodes=nodes)


def _with_joints(boundary: Boundary, X0: np.ndarray, nodes, joints):
    """`boundary` with the joints' ties (`Boundary.ties`) and the node pairs whose centroids
    they tie (for contact's exclusion)."""
    if not joints:
        return boundary, ()
    node = lambda end: nodes[end[0]][0] if end[1] == "start" else nodes[end[0]][1] - 1
    fixed = np.array(boundary.fixed)
    ties, maps, pinned = [], [], []
    # the ends a joint ties form sets: by centroid (every joint) and by section (welded)
    for kind, which, comps in (("centroid", JOINT_KINDS, (0,)), ("directors", ("welded",), (1, 2))):
        parent = {}

        def root(v):
            while parent.get(v, v) != v:
                v = parent[v]
            return v

        for k, joint in enumerate(joints):
            if joint.kind not in which:
                continue
            a, b = root(node(joint.a)), root(node(joint.b))
            if a == b:
                raise ValueError(f"joints[{k}] ties ends that other joints already tie (a loop of joints)")
            parent[max(a, b)] = min(a, b)
        groups = {}
        for v in parent:
            groups.setdefault(root(v), []).append(v)
        for r, members in groups.items():
            members = sorted(set(members) | {r})
            held = [m for m in members if fixed[m, list(comps)].any()]
            if len(held) > 1:
                names = ", ".join(f"rod {k} {end}" for m in held for k, (a, b) in enumerate(nodes)
                                  for end, v in (("start", a), ("end", b - 1)) if v == m)
                raise ValueError(f"a joint ties {names}, and more than one of them has prescribed "
                                 f"{'centroid' if kind == 'centroid' else 'section director'} components: "
                                 "prescribe one end of a joint only")
            leader = held[0] if held else members[0]
            for m in members:
                if m == leader:
                    continue
                fixed[m, list(comps)] = True
                ties.append((int(m), int(leader), kind))
                if kind == "centroid":
                    pinned.append((int(leader), int(m)))
                else:
                    # the follower's reference section in the leader's reference frame
                    d1, d2 = X0[leader, 1], X0[leader, 2]
                    n = np.cross(d1, d2)
                    frame = np.stack([d1, d2, n / np.linalg.norm(n)], axis=1)
                    maps.append(np.linalg.solve(frame, X0[m, 1:].T))
    # centroid ties first: a welded follower's section follows a leader whose centroid may
    # itself follow another node (`Boundary.tied` applies them in order)
    return dataclasses.replace(boundary, mask=tuple(bool(v) for v in fixed.reshape(-1)),
                               free_index=to_jax(np.flatnonzero(~fixed)), ties=tuple(ties),
                               tie_maps=to_jax(np.array(maps).reshape(-1, 3, 2))), tuple(pinned)


def _joined_psi(rods, with_links):
    """The rods' constitutive constants (every leaf has a leading element axis) joined,
    the links taking a copy of the previous rod's last element's."""
    leaves0, tree = jax.tree_util.tree_flatten(rods[0].psi)
    joined = []
    for i in range(len(leaves0)):
        joined.append(with_links(lambda r, i=i: jax.tree_util.tree_leaves(r.psi)[i]))
    return jax.tree_util.tree_unflatten(tree, joined)
