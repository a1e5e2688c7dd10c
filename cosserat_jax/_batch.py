"""Batched solves: one equilibrium per load case (and per rod or boundary), in one jitted
call, sharded over the devices.

`solve_batch` maps `solve_equilibrium` over a batch of loads -- and, optionally, of rods or
boundaries with a leading batch axis -- with `jax.vmap` (in `jax.lax.map` chunks on CPU);
with several devices each device solves its slice and the results are global arrays with a
`NamedSharding` on the 1-D mesh ``("batch",)``.
"""

import concurrent.futures

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._boundary import Boundary
from ._misc.arrays import traced
from ._misc.validate import check_int_at_least
from ._model.rod import Rod
from ._static import solve_equilibrium

# Concrete batches up to this size on one CPU device are solved case by case through
# `solve_equilibrium`'s shared program (`solve_batch`, ``batch_size="auto"``): the mapped
# solve is slower than it per case only through its own compilation, while the Python
# loop costs a little more per case (benchmarks/bench_sweep.py measures both).
SMALL_BATCH = 32


def solve_batch(rod: Rod, boundary: Boundary, load, *, X0=None, load_start=0.0,
                batched_rod: bool = False, batched_boundary: bool = False, devices=None,
                batch_size: int | str | None = "auto", **solve_kwargs):
    """Solve one equilibrium per load case: a jitted, mapped solve (small concrete batches
    on CPU: case by case through `solve_equilibrium`'s program, see `batch_size`).

    With several devices the batch is sharded over them: each device solves its slice, and
    the results are global arrays with a `NamedSharding` on the 1-D mesh ``("batch",)``.
    The batch is padded to a multiple of the device count and trimmed after.
    The same call runs on one CPU, several GPUs, or -- after `initialize_distributed` on
    every process, each calling with the same full batch -- several processes or hosts:
    each solves its shard and every process receives the whole result (tested with two
    CPU processes on one machine: ``tests/solvers/test_distributed.py``).

    Arguments:
        rod: one `Rod`, or with ``batched_rod=True`` a batch of rods (every leaf with a
            leading axis B), e.g. ``jax.vmap(lambda k: problems.paper_rod(8, k=k))(ks)``
            for a sweep over the hour-glass constant (any scalar parameter of the model).
        boundary: the boundary conditions, shared by all cases; with
            ``batched_boundary=True`` one per case (every array leaf with a leading axis
            B, the same prescribed components), e.g. loads in several directions:
            ``jax.tree_util.tree_map(lambda *a: jnp.stack(a), b1, b2)``.  One compiled
            solve then serves cases that differ in their boundary too.
        load: (B,) load factors.
        X0: optional (B, N+1, 3, 3) starting states (equilibria at `load_start`).
        load_start: scalar or (B,) load factors of `X0`.
        devices: the devices to shard the batch over (default: all of `jax.devices()`; one
            device, or ``[jax.devices()[0]]``, gives the plain vmapped call).
        batch_size: solve the cases in vmapped chunks of this size, one chunk after the
            other inside the same jitted call (`jax.lax.map`); None: the whole batch (per
            device) in one vmap.  ``"auto"`` (default): 1 on CPU, None on accelerators.
            On CPU one case at a time is fastest (benchmarks/bench_sweep.py: the vmapped
            working set leaves the cache and a vmapped while_loop runs until its slowest
            case).
            With ``"auto"`` on one CPU device, up to `SMALL_BATCH` cases given as concrete
            arrays (not traced) are solved one after the other by `solve_equilibrium`'s
            own compiled program, which every other solve of the rod size shares: a few
            cases then cost no compilation of their own (a mapped solve is a new program).
            Inside `jit`/`grad`/`vmap` the batch is always one mapped solve.
        **solve_kwargs: static settings of `solve_equilibrium` (``throw`` is forced off).

    Returns:
        A `StaticSolution` whose leaves carry the leading batch axis B; every case has its own
        ``converged`` flag and ``result`` code (`result_messages`), and a failing case leaves
        the others intact.  Calls with the same shapes and settings reuse one compilation.
    """
    load = jnp.atleast_1d(jnp.asarray(load, jnp.float64))
    B = load.shape[0]
    nodes = rod.reference.nodes
    shape = nodes.shape[-3:]
    X0 = jnp.broadcast_to(nodes, (B,) + shape) if X0 is None else X0
    X0 = jnp.asarray(X0, jnp.float64)
    if X0.shape != (B,) + shape:
        raise ValueError(f"X0 must have shape {(B,) + shape}, got {X0.shape}")
    load_start = jnp.broadcast_to(jnp.asarray(load_start, jnp.float64), (B,))
    auto = batch_size == "auto"
    if auto:
        batch_size = 1 if jax.default_backend() == "cpu" else None
    if batch_size is not None:
        check_int_at_least("batch_size", batch_size, 1)
    for name, flag, tree in (("rod", batched_rod, rod), ("boundary", batched_boundary, boundary)):
        sizes = {a.shape[0] if a.ndim else None for a in jax.tree_util.tree_leaves(tree) if eqx.is_array(a)} if flag else {B}
        if sizes != {B}:
            raise ValueError(f"batched_{name}=True needs every array of the {name} with a leading axis of "
                             f"the {B} load cases, got leading sizes {sorted(sizes, key=str)}")
    settings = tuple(sorted(dict(solve_kwargs, throw=False, batch_size=batch_size).items()))
    batched = (bool(batched_rod), bool(batched_boundary))
    devices = list(jax.devices() if devices is None else devices)
    if (auto and B <= SMALL_BATCH and len(devices) <= 1 and devices[0].platform == "cpu"
            and not traced(rod, boundary, load, X0, load_start)):
        return _solve_one_by_one(rod, boundary, load, X0, load_start, batched, dict(solve_kwargs))
    if len(devices) <= 1:
        return _batched_solve(rod, boundary, load, X0, load_start, batched, settings)
    pad = (-B) % len(devices)
    padded = lambda a: jnp.concatenate([a, jnp.repeat(a[-1:], pad, axis=0)]) if pad else a
    pad_tree = lambda t: jax.tree_util.tree_map(lambda a: padded(a) if eqx.is_array(a) else a, t)
    rod = pad_tree(rod) if batched_rod else rod
    boundary = pad_tree(boundary) if batched_boundary else boundary
    out = _sharded_solve(rod, boundary, padded(load), padded(X0), padded(load_start),
                         batched, settings, devices)
    if jax.process_count() > 1:  # every process gets the whole batch (on its host)
        out = _gather(out)
    return jax.tree_util.tree_map(lambda a: a[:B], out) if pad else out


def _gather(tree):
    """Global arrays spread over processes -> the whole arrays on every process (NumPy)."""
    import contextlib
    import os
    import sys

    from jax.experimental import multihost_utils

    @contextlib.contextmanager
    def stdout_to_stderr():
        # gloo's collectives print to the C-level stdout, which carries the CLI's JSON
        sys.stdout.flush()
        saved = os.dup(1)
        os.dup2(2, 1)
        try:
            yield
        finally:
            os.dup2(saved, 1)
            os.close(saved)

    with stdout_to_stderr():
        out = multihost_utils.process_allgather(tree, tiled=True)
    return jax.tree_util.tree_map(jnp.asarray, out)


def _solve_one_by_one(rod, boundary, load, X0, load_start, batched, solve_kwargs):
    """`solve_batch`'s result from one `solve_equilibrium` call per case (concrete inputs)."""
    # NumPy slices: indexing a JAX array eagerly compiles a slicing program per leaf shape
    case = lambda tree, i: jax.tree_util.tree_map(lambda a: np.asarray(a)[i] if eqx.is_array(a) else a, tree)
    load, X0, load_start = np.asarray(load), np.asarray(X0), np.asarray(load_start)
    sols = [solve_equilibrium(case(rod, i) if batched[0] else rod, case(boundary, i) if batched[1] else boundary,
                              load=load[i], X0=X0[i], load_start=load_start[i], **dict(solve_kwargs, throw=False))
            for i in range(load.shape[0])]
    # stacked in NumPy: eager stacking would compile once per batch size and leaf shape
    return jax.tree_util.tree_map(lambda *a: jax.device_put(np.stack([np.asarray(x) for x in a])), *sols)


def _vmapped_solve(rod, boundary, load, X0, load_start, batched, settings):
    kw = dict(settings)
    batch_size = kw.pop("batch_size")
    batched_rod, batched_boundary = batched
    # the shared ones enter as closed-over constants, the batched ones are mapped over
    shared = {k: v for k, v, b in (("r", rod, batched_rod), ("b", boundary, batched_boundary)) if not b}
    mapped = {k: v for k, v, b in (("r", rod, batched_rod), ("b", boundary, batched_boundary)) if b}

    def one(m, lo, x, s):
        parts = {**shared, **m}
        return solve_equilibrium(parts["r"], parts["b"], load=lo, X0=x, load_start=s, **kw)

    if batch_size is None:
        return jax.vmap(one)(mapped, load, X0, load_start)
    return jax.lax.map(lambda a: one(*a), (mapped, load, X0, load_start), batch_size=batch_size)


_batched_solve = eqx.filter_jit(_vmapped_solve)


def _sharded_solve(rod, boundary, load, X0, load_start, batched, settings, devices):
    # One vmapped solve per device on its slice of the batch, dispatched asynchronously so
    # the devices run concurrently and share no collectives (a slow case stalls only its
    # own slice); the slices are then joined into global arrays with a NamedSharding.
    # (A GSPMD-partitioned vmapped while_loop synchronises every iteration across devices;
    # lineax/optimistix solves do not run under `shard_map`.)
    P = jax.sharding.PartitionSpec
    sharding = jax.sharding.NamedSharding(jax.sharding.Mesh(np.array(devices), ("batch",)), P("batch"))
    chunk = load.shape[0] // len(devices)
    index_map = sharding.addressable_devices_indices_map((load.shape[0],))

    def on(dev):
        sl = index_map[dev][0]
        part = lambda t, b: jax.tree_util.tree_map(lambda a: a[sl] if eqx.is_array(a) else a, t) if b else t
        args = jax.device_put((part(rod, batched[0]), part(boundary, batched[1]), load[sl], X0[sl],
                               load_start[sl]), dev)
        return _batched_solve(*args, batched, settings)

    local = [d for d in devices if d.process_index == jax.process_index()]
    # each device gets its own executable; XLA compiles them in parallel threads
    with concurrent.futures.ThreadPoolExecutor(len(local)) as pool:
        outs = list(pool.map(on, local))

    def join(*leaves):
        shape = (chunk * len(devices),) + leaves[0].shape[1:]
        return jax.make_array_from_single_device_arrays(shape, sharding, list(leaves))

    return jax.tree_util.tree_map(join, *outs)
