"""XLA:CPU compile-time setting applied when the package is imported.

Everything here is compile-bound on CPU: a static solve of a rod of N elements is one XLA
program of a few seconds to compile, and runs in milliseconds.  On jaxlib 0.10 XLA:CPU
generates its elementwise fusions with MLIR fusion emitters by default; for this
library's programs (second derivatives of the element energy inside Newton loops) the
older elemental emitters compile them about a third faster with the same run time and the
same results to round-off (``benchmarks/bench_compile.py``, ``benchmarks/README.md``).
XLA reads ``XLA_FLAGS`` when its CPU backend starts, i.e. at the first JAX computation
of the process, so the flag is added to the environment on import (it reaches worker
processes and notebook kernels started from this one too).

It is a process-wide setting, like float64 (``__init__``).  It is added only where it is
known to be safe: XLA aborts the whole process on a flag it does not know, and the flag
exists only in some XLA versions (it has been removed upstream since), so it is applied
only for the jaxlib series in `MEASURED_JAXLIB`.  A flag of the same name already in
``XLA_FLAGS`` is left as the user set it, and ``COSSERAT_JAX_XLA_DEFAULTS=1`` keeps XLA's
defaults altogether.
"""

import os

FAST_COMPILE_FLAGS = ("--xla_cpu_use_fusion_emitters=false",)
# jaxlib (major, minor) series in which the flags exist and were measured.
MEASURED_JAXLIB = ((0, 10),)
OPT_OUT = "COSSERAT_JAX_XLA_DEFAULTS"


def _series(version: str) -> tuple[int, int] | None:
    parts = version.split(".")
    try:
        return int(parts[0]), int(parts[1])
    except (IndexError, ValueError):
        return None


def fast_compile_flags(environ, jaxlib_version: str) -> tuple[str, ...]:
    """The flags of `FAST_COMPILE_FLAGS` to add to ``XLA_FLAGS`` for this environment.

    Arguments:
        environ: the process environment (a mapping).
        jaxlib_version: ``jaxlib.__version__``.

    Returns:
        The flags to add: none under ``COSSERAT_JAX_XLA_DEFAULTS=1``, outside the jaxlib
        series in `MEASURED_JAXLIB`, or for a flag name the user already set.
    """
    if environ.get(OPT_OUT, "") in ("1", "true", "True"):
        return ()
    if _series(jaxlib_version) not in MEASURED_JAXLIB:
        return ()
    present = environ.get("XLA_FLAGS", "")
    return tuple(f for f in FAST_COMPILE_FLAGS if f.split("=")[0] not in present)


def apply_fast_compile_flags() -> tuple[str, ...]:
    """Append `fast_compile_flags` to ``os.environ["XLA_FLAGS"]``; returns what was added.

    Takes effect if it runs before the process's first JAX computation (importing
    `cosserat_jax` does), and in every process started from this one afterwards.
    """
    import jaxlib

    add = fast_compile_flags(os.environ, jaxlib.__version__)
    if add:
        os.environ["XLA_FLAGS"] = " ".join([os.environ.get("XLA_FLAGS", ""), *add]).strip()
    return add
