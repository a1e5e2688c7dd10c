"""The exact tangent of `masked_residual` assembled from element Hessians (issue 27, item 4).

The potential is a sum of element energies, each a function of its two nodes' 18
components, plus the work of the loads, of which only the end moments (`moment_work`, a
function of one node's ``d1*, d2*``) are nonlinear: the dead loads and the body force are
linear in ``X``.  So the Hessian of ``Pi`` is block tridiagonal with

    K[I, I]   = H_e(I)[:9, :9] + H_e(I-1)[9:, 9:] - lam H_moment(I)
    K[I, I+1] = H_e(I)[:9, 9:]

where ``H_e`` is the 18 x 18 Hessian of element ``e``'s energy (`jax.hessian`, vmapped
over elements: `_element_hessians`, by the chain rule through ``Fbar``).  The scaled unknowns enter
through the per-node map ``X[n, j, :] = frames[n, j]^T (s u)[n, j]`` of `masked_state`
(``s`` the component scale where free, 0 where prescribed), so the scaled tangent is
``G_I K[I, J] G_J^T / E_scale`` plus identity rows and columns at the prescribed
components: the tangent the 27 coloured probes recover from `masked_residual`, without the
27 passes over the whole rod.
"""

import jax
import jax.numpy as jnp
import numpy as np

from .._boundary import moment_work
from .._contact import obstacle_hessians, pair_hessians
from .._misc.linalg import block_diagonal
from .._model.kinematics import element_directors, element_kinematics
from .._model.material import material_axis
from .._solver.block_tridiagonal import TangentBlocks, default_probe_batch, tangent_blocks
from .scaling import component_scale, masked_residual, masked_state, masked_unknowns, to_state


def _element_hessians(rod, X):
    """(N, 18, 18) Hessians of the element energies in their nodes' components
    (``[node I (9), node I+1 (9)]``, each ``d0*, d1*, d2*`` in xyz) [J per unit^2].

    The element energy ``D^{1/2} V W(Fbar^T Fbar) + m Psi(beta, kappa)`` (50, 58, 65) is a
    function of the directors ``d_1..d_5`` alone (translation leaves it unchanged), and
    ``Fbar`` is linear in them (16, 47): ``Fbar = A d``.  So its Hessian is
    ``A^T W_FF A + Psi_dd`` -- the material's 9 x 9 Hessian in ``Fbar`` and the inhomogeneous
    energy's 15 x 15 in ``d`` (each by `jax.hessian`) -- carried to the nodes by the linear
    map of (69), ``d = T X_pair``: ``T^T H T``.  Equal to the Hessian of `element_energy` in
    the 18 nodal components to round-off, and cheaper at scale: fewer and cheaper
    forward-over-reverse passes (`benchmarks/bench_hessian.py`: -22% at N = 256, -16% at
    N = 2048; at N = 32 within this machine's run-to-run spread).  Zero where
    the element is inert padding or outside its admissible set (``J <= 0`` or ``det Fbar
    <= 0``), as the gradient of `element_energy`'s ``+inf`` there is."""
    el = rod.reference.elements

    def hessian_d(d15, eref, material, psi_e):
        kin_of = lambda v: element_kinematics(jnp.concatenate([eref.directors[:1], v.reshape(5, 3)]), eref)
        kin = kin_of(d15)
        valid = (kin.J > 0) & (kin.Jbar > 0)
        dV = eref.dhalf * eref.volume
        A = jax.jacfwd(lambda v: kin_of(v).Fbar.reshape(9))(d15)  # (9, 15), constant: (47) is linear
        Fbar = jnp.where(valid, kin.Fbar, jnp.eye(3)).reshape(9)

        def strain_energy_of_fbar(f):
            f = f.reshape(3, 3)
            return dV * material(f.T @ f)  # Cbar = Fbar^T Fbar (47)

        def psi_energy(v):
            k = kin_of(v)
            return psi_e.energy(k.beta, k.kappa, dV)

        H = A.T @ jax.hessian(strain_energy_of_fbar)(Fbar) @ A + jax.hessian(psi_energy)(d15)
        return jnp.where(valid & ~eref.inert, H, 0.0)

    def nodal_map(length):  # (15, 18): d_1..d_5 of (69) from the pair of nodes
        return jax.jacfwd(lambda pair: element_directors(pair.reshape(2, 3, 3), length[None])[0, 1:].reshape(15))(
            jnp.zeros(18, length.dtype))

    d15 = element_directors(X, el.length)[:, 1:].reshape(-1, 15)
    Hd = jax.vmap(hessian_d, in_axes=(0, 0, material_axis(rod.material), 0))(d15, el, rod.material, rod.psi)
    T = jax.vmap(nodal_map)(el.length)
    return jnp.einsum("nki,nkl,nlj->nij", T, Hd, T)


def _moment_hessians(rod, boundary, X):
    """(N+1, 9, 9) Hessians of the end moments' work at each node (zero where none)."""

    def work(D, M, Xn):
        return moment_work(D.reshape(1, 3, 3), M[None], Xn.reshape(1, 3, 3))

    return jax.vmap(jax.hessian(work, argnums=2))(
        rod.reference.nodes.reshape(-1, 9), boundary.moments, X.reshape(-1, 9))


def stiffness_blocks(rod, boundary, X, lam):
    """The Hessian of the potential ``Pi`` at ``(X, lam)`` in global components, every
    component free: ``(diag (N+1, 9, 9), upper (N, 9, 9), lower)`` [J per unit^2], with
    ``lower`` (N, 9, 9) only where friction makes the Jacobian unsymmetric (None: the
    transposes of ``upper``).  Element Hessians plus the end moments' work and the
    obstacles' barrier and friction (`obstacle_hessians`; self-contact is not block tridiagonal:
    `requires_dense_tangent`)."""
    n = boundary.n_nodes
    He = _element_hessians(rod, X)
    Hm = _moment_hessians(rod, boundary, X)
    diag = (jnp.zeros((n, 9, 9)).at[:-1].add(He[:, :9, :9]).at[1:].add(He[:, 9:, 9:])
            - lam * Hm)
    upper = He[:, :9, 9:]
    contact = boundary.contact
    if contact is not None and contact.obstacles:
        H_node, H_elem = obstacle_hessians(rod, contact, X)
        # only the centroids d0* (components 0..2 of a node's 9) touch the obstacles
        diag = (diag.at[:, :3, :3].add(H_node).at[:-1, :3, :3].add(H_elem[:, :3, :3])
                .at[1:, :3, :3].add(H_elem[:, 3:, 3:]))
        if contact.lag is not None and contact.has_friction:
            lower = jnp.swapaxes(upper, 1, 2).at[:, :3, :3].add(H_elem[:, 3:, :3])
            return diag, upper.at[:, :3, :3].add(H_elem[:, :3, 3:]), lower
        upper = upper.at[:, :3, :3].add(H_elem[:, :3, 3:])
    return diag, upper, None


def requires_dense_tangent(boundary) -> bool:
    """Whether the tangent couples nodes that are not neighbours (self-contact, contact
    between rods, joints), so that only the dense path (``tangent="dense"``, the dense
    eigen-check; for contact pairs also ``"hessian"`` with their coupling) is exact."""
    return bool(boundary.ties) or (boundary.contact is not None and boundary.contact.pairs)


def in_local_components(frames, diag, upper, lower=None):
    """Blocks of a Hessian in global components (``diag`` (n, 9, 9), ``upper`` (n-1, 9, 9),
    optionally ``lower``) carried to the per-node components ``w`` with ``X[n, j, b] =
    sum_a frames[n, j, a, b] w[n, j, a]`` (`Boundary.full`; ``frames`` (n, 3, 3, 3) may carry
    a component scale): ``G K G^T`` with ``G[n, (j a), (j b)] = frames[n, j, a, b]``, the
    per-node ``dX/dw``; ``(diag, upper)``, and ``lower`` too where it was given."""
    n = frames.shape[0]
    G = jnp.zeros((n, 3, 3, 3, 3)).at[:, jnp.arange(3), :, jnp.arange(3), :].set(
        jnp.moveaxis(frames, 1, 0)).reshape(n, 9, 9)
    out = (jnp.einsum("nab,nbc,ndc->nad", G, diag, G),
           jnp.einsum("nab,nbc,ndc->nad", G[:-1], upper, G[1:]))
    if lower is None:
        return out
    return out + (jnp.einsum("nab,nbc,ndc->nad", G[1:], lower, G[:-1]),)


def masked_tangent_blocks(u, args) -> TangentBlocks:
    """``d masked_residual / d u`` at ``u`` as `TangentBlocks` (every component, identity
    rows and columns at the prescribed ones), from element Hessians.

    Arguments:
        u: (9 (N+1),) scaled unknowns of `masked_residual`.
        args: ``(rod, all-free boundary, lam, scales, free)`` as for `masked_residual`.
    """
    rod, boundary, lam, scales, free = args
    n = boundary.n_nodes
    X = masked_state(boundary, scales, free, u, lam)
    diag, upper, lower = stiffness_blocks(rod, boundary, X, lam)
    # the scaled unknowns: frames[n, j, a, b] s[n, j, a] (s zero at the prescribed ones)
    s = (component_scale(boundary, scales) * free).reshape(n, 3, 3)
    local = in_local_components(boundary.frames_at(lam) * s[..., None], diag, upper, lower)
    scale = 1.0 / scales.energy
    diag, upper = local[0] * scale, local[1] * scale
    # a Hessian's lower blocks are exactly the upper's transposes (the eigen-checks count
    # zero eigenvalues at round-off); friction's Jacobian has its own
    lower = jnp.swapaxes(upper, 1, 2) if lower is None else local[2] * scale
    fixed = 1.0 - free.reshape(n, 9).astype(diag.dtype)
    diag = diag + jax.vmap(jnp.diag)(fixed)
    return TangentBlocks(diag=diag, upper=upper, lower=lower)


def masked_pair_coupling(u, args):
    """The element pairs' part of ``d masked_residual / d u`` (self-contact, contact between
    rods) as ``(index (m,), H (m, m))``: ``E H E^T`` with ``E`` the columns of the identity at
    the flat components `index` (the centroids of each pair's four nodes, m = 12 k), ``H``
    block diagonal (`pair_hessians` carried to the scaled local components, zero rows and
    columns at the prescribed ones): `BlockNewton`'s ``coupling``."""
    rod, boundary, lam, scales, free = args
    n = boundary.n_nodes
    X = masked_state(boundary, scales, free, u, lam)
    nodes, H = pair_hessians(rod, boundary.contact, X)
    s = (component_scale(boundary, scales) * free).reshape(n, 3, 3)
    G = (boundary.frames_at(lam) * s[..., None])[:, 0]  # (n, 3, 3): X[n, 0, b] = G[n, a, b] w[n, a]
    k = nodes.shape[0]
    Gp = G[nodes]  # (k, 4, 3, 3)
    H = H.reshape(k, 4, 3, 4, 3)
    H = jnp.einsum("kpab,kpbqd,kqcd->kpaqc", Gp, H, Gp).reshape(k, 12, 12) / scales.energy
    index = (nodes[:, :, None] * 9 + jnp.arange(3)).reshape(-1)
    return index, block_diagonal(H)


def coupled_dense_tangent(blocks: TangentBlocks, index, H):
    """The dense matrix of a block-tridiagonal tangent plus its coupling ``E H E^T`` (the
    dense eigen-check of a problem with element-pair contact)."""
    n, b = blocks.diag.shape[0], blocks.diag.shape[1]
    K = jnp.zeros((n, b, n, b))
    idx = jnp.arange(n)
    K = K.at[idx, :, idx, :].set(blocks.diag)
    K = K.at[idx[:-1], :, idx[1:], :].set(blocks.upper).at[idx[1:], :, idx[:-1], :].set(blocks.lower)
    K = K.reshape(n * b, n * b)
    return K.at[index[:, None], index[None, :]].add(H)


def masked_probe_blocks(u, args) -> TangentBlocks:
    """`masked_tangent_blocks` recovered from 27 coloured Jacobian-vector products of
    `masked_residual` instead of element Hessians (the same blocks to round-off; compiles
    faster, runs alike: benchmarks/bench_scale.py)."""
    n = args[1].n_nodes
    jvp = lambda t: jax.jvp(lambda v: masked_residual(v, args), (u,), (t,))[1]
    return tangent_blocks(jvp, n, jnp.arange(u.shape[0]), np.zeros((n, 3, 3), bool), default_probe_batch())


def residual_blocks(u, args):
    """``d residual / d u`` of the free-space `residual` at ``u`` as padded `TangentBlocks`
    (identity rows and columns at the prescribed components) and the mask (N+1, 9) of the
    free components, from element Hessians: the O(N) tangent of the continuations.

    Arguments:
        u: (free,) scaled free unknowns.
        args: ``(rod, boundary, lam, scales)`` as for `residual`.
    """
    u_full, masked = _masked_at(u, args)
    return masked_tangent_blocks(u_full, masked), masked[4].reshape(args[1].n_nodes, 9)


def residual_blocks_coupled(u, args):
    """`residual_blocks` and the element pairs' coupling ``(index, H)`` of ``d residual / d u``
    in the same padded ordering (`masked_pair_coupling`; zero at the prescribed
    components): the O(N) tangent of the continuations of a rod in self-contact or in
    contact with other rods."""
    u_full, masked = _masked_at(u, args)
    return (masked_tangent_blocks(u_full, masked), masked[4].reshape(args[1].n_nodes, 9),
            masked_pair_coupling(u_full, masked))


def _masked_at(u, args):
    """The free-space unknowns `u` of `residual` as the masked problem's: ``(u_full, (rod,
    all-free boundary, lam, scales, free))``."""
    rod, boundary, lam, scales = args
    X = to_state(boundary, scales, u, lam)
    b_all = boundary.all_free()
    free = jnp.asarray(~boundary.fixed.reshape(-1))
    return masked_unknowns(b_all, scales, X, lam), (rod, b_all, lam, scales, free)
