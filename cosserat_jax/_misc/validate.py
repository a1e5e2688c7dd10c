"""Argument checks that raise `ValueError` naming the field and the allowed range.

Checks run only on concrete values: under `jit`/`grad` tracing the values are
unknown, and the same checks have already run when the concrete object was built.
"""

import numpy as np


def concrete(value):
    """Return `value` as a NumPy array, or ``None`` when it is a JAX tracer."""
    try:
        return np.asarray(value, dtype=float)
    except Exception:  # jax.errors.TracerArrayConversionError and friends
        return None


def check_positive(name: str, value) -> None:
    v = concrete(value)
    if v is not None and not (np.all(np.isfinite(v)) and np.all(v > 0)):
        raise ValueError(f"{name} must be finite and > 0, got {value!r}")


def check_nonnegative(name: str, value) -> None:
    v = concrete(value)
    if v is not None and not (np.all(np.isfinite(v)) and np.all(v >= 0)):
        raise ValueError(f"{name} must be finite and >= 0, got {value!r}")


def check_open_interval(name: str, value, lo: float, hi: float) -> None:
    v = concrete(value)
    if v is not None and not (np.all(v > lo) and np.all(v < hi)):
        raise ValueError(f"{name} must lie in ({lo}, {hi}), got {value!r}")


def check_int_at_least(name: str, value, lo: int) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < lo:
        raise ValueError(f"{name} must be an integer >= {lo}, got {value!r}")


def require_x64() -> None:
    """Raise instead of computing silently in float32 (see the package docstring)."""
    import jax

    if not jax.config.jax_enable_x64:
        raise RuntimeError(
            "cosserat_jax computes in float64, but jax_enable_x64 is off (COSSERAT_JAX_NO_X64 "
            "was set or the flag was reset). Enable it with "
            "jax.config.update('jax_enable_x64', True)."
        )
