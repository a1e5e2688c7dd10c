"""Rod sizes in buckets: a rod of N elements solved as one of `padded_elements(N)`.

`solve_equilibrium` (and the vibration matrices and post-processing of concrete states)
append inert elements and held nodes to a rod of N elements, up to its size bucket
(`_misc.buckets`), so that every N of a bucket shares one compiled program.

An inert element has ``D^{1/2} V = 0`` (`ElementReference.inert`), which no reference rod
can have (`ReferenceRod` requires it > 0): `element_energy` gives it zero energy whatever
its nodes do, and `min_jacobian` skips it.  The extra nodes copy the last node and are
prescribed at their reference values, so the free unknowns, their residual, Newton iterates and tangent
eigenvalues are those of the rod itself (to round-off: sums over more elements may group
their terms differently).
"""

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._boundary import Boundary
from ._custom_types import Directors
from ._misc.arrays import to_jax, traced
from ._misc.buckets import padded_elements
from ._model.material import material_axis
from ._model.rod import Rod


def _concat(a, tail):
    """``a`` with ``tail`` appended along axis 0: in NumPy for concrete arrays (a new rod
    size then compiles no eager concatenations), in jax.numpy under a transformation."""
    if traced(a, tail):
        return jnp.concatenate([a, jnp.asarray(tail, a.dtype)], axis=0)
    a = np.asarray(a)
    return to_jax(np.concatenate([a, np.asarray(tail, a.dtype)], axis=0))


def _tail(a, start: int):
    """``a[start:]`` (NumPy for a concrete array)."""
    return a[start:] if traced(a) else np.asarray(a)[start:]


def _repeat_last(a, extra: int):
    """``a`` with its last entry along axis 0 repeated ``extra`` times."""
    return _concat(a, _tail(a, a.shape[0] - 1).repeat(extra, axis=0))


def pad_rod(rod: Rod, m: int) -> Rod:
    """`rod` (N elements) with ``m - N`` inert elements appended (copies of the last element
    with zero volume) and its last node repeated: the same energy for every state."""
    n = rod.n_elements
    extra = m - n
    if extra == 0:
        return rod
    per_element = lambda tree: jax.tree_util.tree_map(lambda a: _repeat_last(a, extra), tree)
    el = per_element(rod.reference.elements)
    el = dataclasses.replace(el, volume=_concat(rod.reference.elements.volume, np.zeros(extra)))
    # tree_at, not replace: ReferenceRod's __init__ builds the element constants from nodes
    reference = eqx.tree_at(lambda r: (r.nodes, r.elements), rod.reference,
                            (_repeat_last(rod.reference.nodes, extra), el))
    # every psi leaf has a leading element axis (PaperPsi.k, QuadraticPsi.K)
    # so are an `ElementMaterials`' and a per-element density's (a `RodSystem` of rods of
    # different materials)
    material = per_element(rod.material) if material_axis(rod.material) == 0 else rod.material
    density = _repeat_last(rod.density, extra) if jnp.ndim(rod.density) else rod.density
    return dataclasses.replace(rod, reference=reference, psi=per_element(rod.psi),
                               inertia=_repeat_last(rod.inertia, extra), material=material, density=density)


def pad_boundary(boundary: Boundary, padded_reference_nodes: Directors) -> Boundary:
    """`boundary` with the padded rod's extra nodes held at their reference values (global
    frames, no loads); the free components and their flat indices are unchanged."""
    extra = padded_reference_nodes.shape[0] - boundary.n_nodes
    if extra == 0:
        return boundary
    tail = _tail(padded_reference_nodes, boundary.n_nodes)
    zeros = lambda a: _concat(a, np.zeros((extra,) + a.shape[1:]))
    return dataclasses.replace(
        boundary,
        mask=boundary.mask + (True,) * (9 * extra),
        start=_concat(boundary.start, tail),
        value=_concat(boundary.value, tail),
        frame=_concat(boundary.frame, np.broadcast_to(np.eye(3), (extra, 3, 3, 3))),
        rotation=zeros(boundary.rotation),
        loads=zeros(boundary.loads),
        moments=zeros(boundary.moments),
        held_loads=None if boundary.held_loads is None else zeros(boundary.held_loads),
    )


def pad_state(X: Directors, padded_reference_nodes: Directors) -> Directors:
    """A state of the rod extended by the padded rod's extra (held) nodes."""
    return _concat(X, _tail(padded_reference_nodes, X.shape[0]))


def pad_problem(rod: Rod, X: Directors, boundary: Boundary | None = None):
    """`rod`, a state ``X`` of it and (optionally) its `boundary`, padded to the rod's size
    bucket (`padded_elements`): ``(rod, X, boundary)``, unchanged when the rod fills its
    bucket.  A program of the padded problem is then compiled once per bucket, not per N."""
    m = padded_elements(rod.n_elements)
    if m == rod.n_elements:
        return rod, X, boundary
    rod = pad_rod(rod, m)
    if boundary is not None:
        boundary = pad_boundary(boundary, rod.reference.nodes)
    return rod, pad_state(X, rod.reference.nodes), boundary
