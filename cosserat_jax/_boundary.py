"""Boundary conditions as data: a pair of maps between free unknowns and full ``X``.

For every node I and director j in ``(d0*, d1*, d2*)`` each Cartesian component -- taken in
a per-(node, director) orthonormal *frame* (the global basis by default) -- is either
prescribed or free (Eqs. 140, 149, 156: mixed per component).  Free components carry the
applied dead loads (``m^{0*}`` forces [N], ``m^{1*}, m^{2*}`` director couples [N m],
Eq. 143) given in global components.  With load factor ``lam``:

* prescribed local components are ``start + lam (value - start)`` (``start`` = reference);
* frames are rotated by ``exp(lam [omega]_x)`` where ``omega`` is a rotation vector
  (a prescribed end rotation ramped with the load factor);
* loads and the body force are multiplied by ``lam``.

The physics never sees any of this: `Boundary.full` maps the free unknowns to the full
nodal director array, and the energy is assembled over all elements, so the interior
coupling (139) comes from assembly.  Index arrays are built once, so shapes are static.
"""

import dataclasses

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

from ._contact import Contact
from ._misc.arrays import as_float, namespace, set_at, to_jax
from ._model.geometry import ReferenceRod

DIRECTORS = {"d0": 0, "d1": 1, "d2": 2}


def _director_index(director) -> int:
    if isinstance(director, str):
        if director not in DIRECTORS:
            raise ValueError(f"unknown director {director!r}; expected one of {list(DIRECTORS)}")
        return DIRECTORS[director]
    if director not in (0, 1, 2):
        raise ValueError(f"director index must be 0, 1 or 2, got {director!r}")
    return int(director)


def _components(components) -> list[int]:
    names = {"x": 0, "y": 1, "z": 2, "e1": 0, "e2": 1, "e3": 2}
    if components is None:
        return [0, 1, 2]
    if isinstance(components, (int, str)):
        components = [components]
    out = []
    for c in components:
        c = names.get(c, c) if isinstance(c, str) else c
        if c not in (0, 1, 2):
            raise ValueError(f"component must be 0, 1, 2 (or x/y/z, e1/e2/e3), got {c!r}")
        out.append(int(c))
    return out


def moment_work(reference_nodes: Float[Array, "nodes 3 3"], moments: Float[Array, "nodes 3"],
                X: Float[Array, "nodes 3 3"]) -> Float[Array, ""]:
    """Work of conservative nodal moments [J]: ``sum_I |M_I| theta_I``.

    ``theta_I`` is the angle by which node I's section turned about the axis
    ``a = M_I / |M_I|``, measured as the angle of ``sum_alpha (D_alpha' x d_alpha') . a`` over
    ``sum_alpha D_alpha' . d_alpha'`` (``'``: the part normal to ``a``, ``D``: reference
    directors); a rigid turn by ``phi`` about ``a`` gives ``theta = phi`` exactly.  ``theta``
    is taken in ``(-pi, pi]``: past a half turn the work jumps by ``2 pi |M|`` while its
    derivatives (the director couples) stay continuous, so equilibria and tangents are
    unaffected; only the reported potential carries the jump.
    """
    size = jnp.linalg.norm(moments, axis=-1)
    has = size > 0
    a = moments / jnp.where(has, size, 1.0)[:, None]
    def normal_part(v):
        return v - jnp.sum(v * a[:, None, :], -1, keepdims=True) * a[:, None, :]

    D, d = normal_part(reference_nodes[:, 1:]), normal_part(X[:, 1:])
    y = jnp.einsum("nak,nk->n", jnp.cross(D, d), a)
    x = jnp.sum(D * d, axis=(-1, -2))
    # nodes without a moment get arctan2(0, 1): the where would not stop a NaN derivative
    theta = jnp.arctan2(jnp.where(has, y, 0.0), jnp.where(has, x, 1.0))
    return jnp.sum(size * theta)


def rotation_matrix(omega: Float[Array, "... 3"]) -> Float[Array, "... 3 3"]:
    """Rodrigues' formula ``exp([omega]_x)`` for rotation vectors (any leading shape)."""
    theta2 = jnp.sum(omega * omega, axis=-1)[..., None, None]
    small = theta2 < 1e-24
    theta = jnp.sqrt(jnp.where(small, 1.0, theta2))
    a = jnp.where(small, 1.0, jnp.sin(theta) / theta)
    b = jnp.where(small, 0.5, (1 - jnp.cos(theta)) / jnp.where(small, 1.0, theta2))
    wx, wy, wz = omega[..., 0], omega[..., 1], omega[..., 2]
    z = jnp.zeros_like(wx)
    K = jnp.stack(
        [jnp.stack([z, -wz, wy], -1), jnp.stack([wz, z, -wx], -1), jnp.stack([-wy, wx, z], -1)], -2
    )
    eye = jnp.broadcast_to(jnp.eye(3), K.shape)
    return eye + a * K + b * (K @ K)


class Boundary(eqx.Module):
    """Mixed boundary conditions and dead loads for a rod with N+1 nodes.

    Build with `Boundary.free(reference)` and the chaining methods `fix`, `load`,
    `rotate`, `gravity` (each returns a new, immutable `Boundary`).

    Attributes:
        mask: the prescribed local components, a static tuple of bools in the order of
            ``X.reshape(-1)`` (see the `fixed` property for the (N+1, 3, 3) array); static
            so that boundaries can be built and modified inside `jit`/`grad`.
        start: (N+1, 3, 3) local values at load factor 0 (the reference values).
        value: (N+1, 3, 3) local values of prescribed components at load factor 1.
        frame: (N+1, 3, 3, 3) ``frame[I, j, a]`` is the local axis ``a`` (global xyz).
        rotation: (N+1, 3, 3) rotation vectors applied to the frames at load factor 1.
        loads: (N+1, 3, 3) dead loads at load factor 1, global components.
        moments: (N+1, 3) end moments at load factor 1 [N m], global components; each is a
            conservative moment about its own fixed axis (see `moment_work`).
        body_force: (3,) body force per unit mass at load factor 1 [m/s^2].
        free_index: (n_free,) flat indices of the free local components.
        contact: what the rod may touch (`Contact`: obstacles, self-contact) or None.
        ties: joints between nodes (static; `join_rods` sets them): ``(follower, leader,
            kind)`` with kind ``"centroid"`` (the follower's ``d0*`` is the leader's) or
            ``"directors"`` (its ``d1*, d2*`` follow the leader's section: `tied`).  A
            follower's tied components are not unknowns (they count as prescribed in
            `mask`); its loads act through the leader.
        tie_maps: (director ties, 3, 2) per ``"directors"`` tie, in order, the follower's
            reference ``D_1*, D_2*`` in the leader's reference section frame.
        held_loads: (N+1, 3, 3) dead loads applied at every load factor (``load(...,
            ramp=False)``: a tension held while the load factor turns an end), global
            components; None without any.
    """

    mask: tuple = eqx.field(static=True)
    start: Float[Array, "nodes 3 3"]
    value: Float[Array, "nodes 3 3"]
    frame: Float[Array, "nodes 3 3 3"]
    rotation: Float[Array, "nodes 3 3"]
    loads: Float[Array, "nodes 3 3"]
    moments: Float[Array, "nodes 3"]
    body_force: Float[Array, "3"]
    free_index: Int[Array, " free"]
    contact: Contact | None = None
    ties: tuple = eqx.field(static=True, default=())
    tie_maps: Float[Array, "ties 3 2"] | None = None
    held_loads: Float[Array, "nodes 3 3"] | None = None

    @classmethod
    def free(cls, reference: ReferenceRod) -> "Boundary":
        """All components free, no loads."""
        X0 = reference.nodes
        n = X0.shape[0]
        fixed = np.zeros((n, 3, 3), bool)
        # NumPy-built, so that a boundary for a new rod size compiles nothing (`_arrays`)
        return cls(
            mask=tuple(bool(v) for v in fixed.reshape(-1)),
            start=X0,
            value=X0,
            **to_jax({"frame": np.array(np.broadcast_to(np.eye(3), (n, 3, 3, 3))),
                      "rotation": np.zeros((n, 3, 3)), "loads": np.zeros((n, 3, 3)),
                      "moments": np.zeros((n, 3)), "body_force": np.zeros(3),
                      "free_index": np.flatnonzero(~fixed)}),
        )

    @property
    def fixed(self) -> np.ndarray:
        """(N+1, 3, 3) bool mask of the prescribed local components."""
        return np.array(self.mask, dtype=bool).reshape(self.start.shape)

    @property
    def n_nodes(self) -> int:
        return self.start.shape[0]

    @property
    def n_free(self) -> int:
        return self.free_index.shape[0]

    def _node(self, node: int) -> int:
        n = self.n_nodes
        if not isinstance(node, (int, np.integer)) or not -n <= node < n:
            raise ValueError(f"node must be an integer in [-{n}, {n - 1}], got {node!r}")
        return int(node) % n

    def with_frame(self, node: int, director, axes) -> "Boundary":
        """Use the orthonormal rows of ``axes`` (3, 3) as the local basis of a director.

        The local components of the start values are recomputed from the reference.
        """
        i, j = self._node(node), _director_index(director)
        R = np.asarray(axes, float)
        if R.shape != (3, 3) or not np.allclose(R @ R.T, np.eye(3), atol=1e-12):
            raise ValueError("axes must be a (3, 3) matrix with orthonormal rows")
        frame = set_at(self.frame, (i, j), R)
        glob = R @ self._global_start(i, j)
        return eqx.tree_at(
            lambda b: (b.frame, b.start, b.value),
            self,
            (frame, set_at(self.start, (i, j), glob), set_at(self.value, (i, j), glob)),
        )

    def _global_start(self, i, j):
        xp = namespace(self.frame, self.start)
        return as_float(xp, self.frame)[i, j].T @ as_float(xp, self.start)[i, j]

    def fix(self, node: int, director, components=None, value=None, *, ramp=True) -> "Boundary":
        """Prescribe local components of a nodal director.

        Arguments:
            node: node index (negative counts from the end).
            director: ``"d0"``, ``"d1"``, ``"d2"`` (or 0, 1, 2).
            components: local components (0, 1, 2 or ``"x"``...), default all three.
            value: their values at load factor 1 (default: the reference values, i.e. held).
            ramp: interpolate from the reference value at load factor 0 to `value` at 1
                (default); ``False`` imposes `value` at every load factor.
        """
        i, j = self._node(node), _director_index(director)
        comps = _components(components)
        fixed = np.array(self.fixed)
        fixed[i, j, comps] = True
        new_value, new_start = self.value, self.start
        if value is not None:
            xp = namespace(value)
            v = xp.broadcast_to(as_float(xp, value), (len(comps),))
            new_value = set_at(self.value, (i, j, np.asarray(comps)), v)
            if not ramp:
                new_start = set_at(self.start, (i, j, np.asarray(comps)), v)
        return dataclasses.replace(
            self,
            mask=tuple(bool(v) for v in fixed.reshape(-1)),
            value=new_value,
            start=new_start,
            free_index=to_jax(np.flatnonzero(~fixed)),
        )

    def clamp(self, node: int) -> "Boundary":
        """Fully clamp a node: ``d0*, d1*, d2*`` all held at their reference values."""
        b = self
        for j in range(3):
            b = b.fix(node, j)
        return b

    def load(self, node: int, director, vector, *, ramp=True) -> "Boundary":
        """Add a dead load (global components) on a nodal director.

        Arguments:
            node, director: where it acts (as in `fix`).
            vector: (3,) the load [N on ``d0*``, N m on ``d1*, d2*``].
            ramp: scale it by the load factor (default: its value at load factor 1);
                ``False`` applies it at every load factor (`held_loads`), e.g. a tension
                held while the load factor turns an end (`rotate`).  Load stepping does
                not ramp a held load: one the rod cannot take in a single Newton solve
                from its start needs a start state that carries it (``X0``).  Dynamics
                (`simulate`) refuses held loads.
        """
        i, j = self._node(node), _director_index(director)
        v = as_float(namespace(vector), vector)
        if v.shape != (3,):
            raise ValueError(f"load vector must have shape (3,), got {tuple(v.shape)}")
        if not ramp:
            held = to_jax(np.zeros(self.start.shape)) if self.held_loads is None else self.held_loads
            return dataclasses.replace(self, held_loads=set_at(held, (i, j), v, add=True))
        return eqx.tree_at(lambda b: b.loads, self, set_at(self.loads, (i, j), v, add=True))

    def moment(self, node: int, vector) -> "Boundary":
        """Add a moment ``M`` (3,) [N m] on a node's cross-section at load factor 1.

        The moment is conservative: its work is ``|M|`` times the angle by which the
        section turns about the fixed axis ``a = M / |M|`` (`moment_work`), and its director
        couples ``m^{alpha*}`` are the derivatives of that work.  For a section turned
        rigidly about ``a`` with directors normal to ``a`` (the planar case) they are
        ``m^{alpha*} = |M| a x d_alpha* / (|D_1|^2 + |D_2|^2)`` and their moment
        ``d_alpha* x m^{alpha*}`` (75) is exactly ``M``: the classical end moment.  In 3-D
        this is the moment about a fixed axis, not a follower; moments at one node add as
        vectors only when they share an axis.
        """
        i = self._node(node)
        v = as_float(namespace(vector), vector)
        if v.shape != (3,):
            raise ValueError(f"moment vector must have shape (3,), got {tuple(v.shape)}")
        return eqx.tree_at(lambda b: b.moments, self, set_at(self.moments, i, v, add=True))

    def rotate(self, node: int, omega, directors=("d1", "d2")) -> "Boundary":
        """Rotate the local frames of a node's directors by the rotation vector ``omega``
        [rad] at load factor 1 (ramped: ``lam * omega``).  Prescribed components then
        follow the rotation: a fixed ``d1*`` becomes ``exp(lam [omega]_x) D1*``.  Including
        ``"d0"`` rotates a prescribed position about the global origin."""
        i = self._node(node)
        w = as_float(namespace(omega), omega)
        if w.shape != (3,):
            raise ValueError(f"omega must have shape (3,), got {tuple(w.shape)}")
        rot = self.rotation
        for d in directors:
            rot = set_at(rot, (i, _director_index(d)), w)
        return eqx.tree_at(lambda b: b.rotation, self, rot)

    def gravity(self, g) -> "Boundary":
        """Uniform body force per unit mass ``g`` (3,) [m/s^2], enters through ``B^i`` (B.2)."""
        g = as_float(namespace(g), g)
        if g.shape != (3,):
            raise ValueError(f"gravity must have shape (3,), got {tuple(g.shape)}")
        return eqx.tree_at(lambda b: b.body_force, self, to_jax(g))

    def with_contact(self, contact: Contact | None) -> "Boundary":
        """This boundary with `contact` (`Contact`: obstacles and self-contact, a barrier in
        the potential; None: no contact)."""
        if contact is not None and not isinstance(contact, Contact):
            raise TypeError(f"contact must be a Contact or None, got {type(contact).__name__}")
        return dataclasses.replace(self, contact=contact)

    # ------------------------------------------------------------------ the two maps

    def frames_at(self, lam) -> Float[Array, "nodes 3 3 3"]:
        """Local frames at load factor ``lam``."""
        R = rotation_matrix(lam * self.rotation)  # (n, 3, 3, 3)
        return jnp.einsum("njab,njcb->njca", R, self.frame)

    def prescribed_at(self, lam) -> Float[Array, "nodes 3 3"]:
        """Local values of the prescribed components at load factor ``lam`` (ramped from
        `start` to `value`; the free entries hold the same ramp, unused)."""
        return self.start + lam * (self.value - self.start)

    def full(self, u: Float[Array, " free"], lam) -> Float[Array, "nodes 3 3"]:
        """Free local components ``u`` -> full nodal directors ``X`` at load factor ``lam``."""
        local = self.prescribed_at(lam)
        flat = local.reshape(-1).at[self.free_index].set(u)
        local = flat.reshape(self.start.shape)
        return self.tied(jnp.einsum("njab,nja->njb", self.frames_at(lam), local))

    def tied(self, X: Float[Array, "nodes 3 3"]) -> Float[Array, "nodes 3 3"]:
        """``X`` with the `ties` applied: a pinned or welded follower's centroid set to its
        leader's, and a welded follower's ``d1*, d2*`` to ``sum_k C_k^alpha e_k`` with ``e``
        the leader's ``(d1*, d2*, n)``, ``n`` the unit normal of its section and ``C`` the
        tie's map (`tie_maps`): the follower's section is carried as the leader's is, so
        two coincident sections stay one (``d* = d*`` of the leader, stretch and shear
        included) and sections at an angle keep it."""
        k = 0
        for follower, leader, kind in self.ties:
            if kind == "centroid":
                X = X.at[follower, 0].set(X[leader, 0])
                continue
            a1, a2 = X[leader, 1], X[leader, 2]
            n = jnp.cross(a1, a2)
            frame = jnp.stack([a1, a2, n / jnp.linalg.norm(n)])
            X = X.at[follower, 1:].set(self.tie_maps[k].T @ frame)
            k += 1
        return X

    def reduce(self, X: Float[Array, "nodes 3 3"], lam) -> Float[Array, " free"]:
        """Full ``X`` -> its free local components at load factor ``lam``."""
        local = jnp.einsum("njab,njb->nja", self.frames_at(lam), X)
        return local.reshape(-1)[self.free_index]

    def all_free(self) -> "Boundary":
        """This boundary with every component free: the same arrays under a pytree structure
        that every boundary of the rod shares (a solver then passes which components are
        prescribed as a traced mask, so one compiled program serves them all)."""
        size = self.start.size
        return dataclasses.replace(self, mask=(False,) * size, free_index=jnp.arange(size))

    def refuse_joints(self, what: str) -> None:
        """Raise `ValueError` where `what` does not take joints (`ties`) yet."""
        if self.ties:
            raise ValueError(f"{what} does not take joints yet (the boundary ties nodes: join_rods' joints); "
                             "statics, stability, continuation and gradients do")

    def check(self, reference: ReferenceRod) -> None:
        """Raise `ValueError` if the boundary does not fit the reference rod."""
        if self.n_nodes != reference.nodes.shape[0]:
            raise ValueError(
                f"boundary has {self.n_nodes} nodes but the rod has {reference.nodes.shape[0]}"
            )
