"""NumPy for concrete arrays, `jax.numpy` under a transformation.

Every eager `jax.numpy` operation is an XLA program, compiled anew for each operand shape
(tens of milliseconds each on a CPU), so a rod, a section or a boundary built eagerly in
`jax.numpy` cost seconds of compilation before anything was solved (benchmarks/README.md).
The constructors therefore compute with NumPy when their inputs are concrete and with
`jax.numpy` when they are traced (a rod built inside `jit`/`grad`), from the same code:
`namespace` picks the module.
"""

import jax
import jax.numpy as jnp
import numpy as np


def traced(*trees) -> bool:
    """Whether any leaf of `trees` is a JAX tracer."""
    return any(isinstance(a, jax.core.Tracer) for a in jax.tree_util.tree_leaves(trees))


def namespace(*trees):
    """`jax.numpy` when any leaf of `trees` is traced, else `numpy`."""
    return jnp if traced(*trees) else np


def as_float(xp, value):
    """`value` as a float64 array of module `xp` (a concrete JAX array is copied to NumPy)."""
    return xp.asarray(value, dtype=xp.float64)


def to_jax(tree):
    """The NumPy leaves of `tree` as JAX arrays.  `jax.device_put` compiles nothing, where
    ``jnp.asarray`` of a NumPy array compiles a small program per shape."""
    return jax.tree_util.tree_map(lambda a: jax.device_put(a) if isinstance(a, (np.ndarray, np.generic)) else a,
                                  tree)


def set_at(a, index, value, *, add: bool = False):
    """``a.at[index].set(value)`` (``.add`` with `add`) for a JAX or NumPy array `a`: a
    NumPy copy updated in place when nothing is traced, returned as a JAX array."""
    if traced(a, value):
        ref = jnp.asarray(a).at[index]
        return ref.add(value) if add else ref.set(value)
    out = np.array(a)
    if add:
        out[index] += np.asarray(value)
    else:
        out[index] = np.asarray(value)
    return jax.device_put(out)


def pad_rows(a, size: int):
    """``a`` (m, ...) as a NumPy array padded to ``size`` rows with copies of its last row
    (unchanged when empty or already ``size`` long)."""
    a = np.asarray(a)
    return np.concatenate([a, np.repeat(a[-1:], size - a.shape[0], axis=0)]) if a.shape[0] else a
