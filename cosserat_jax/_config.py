"""Process-wide JAX configuration of cosserat-jax, in one place: float64, an XLA:CPU compile
flag, and the persistent compilation cache.

* **Float64.**  Importing `cosserat_jax` turns on JAX's ``jax_enable_x64`` (a process-wide
  JAX setting), because every result of this library is meant to be float64 and JAX
  defaults to float32.  ``COSSERAT_JAX_NO_X64=1`` before the import opts out; the entry
  points then raise (`require_x64`) instead of computing silently in float32.
* **Compile flag.**  Everything here is compile-bound on CPU: a static solve of a rod of N
  elements is one XLA program of seconds to compile that runs in milliseconds.  On jaxlib
  0.10 XLA:CPU generates its elementwise fusions with MLIR fusion emitters by default; for
  this library's programs (second derivatives of the element energy inside Newton loops)
  the older elemental emitters compile them about a third faster with the same run time
  and the same results to round-off (``benchmarks/bench_compile.py``).  XLA reads
  ``XLA_FLAGS`` when its CPU backend starts, i.e. at the first JAX computation of the
  process, so the flag is added to the environment on import (it reaches worker processes
  and notebook kernels started from this one too).  It is added only where it is known to
  be safe: XLA aborts the whole process on a flag it does not know, and the flag exists
  only in some XLA versions, so it is applied only for the jaxlib series in
  `MEASURED_JAXLIB`.  A flag of the same name already in ``XLA_FLAGS`` is left as the user
  set it, and ``COSSERAT_JAX_XLA_DEFAULTS=1`` keeps XLA's defaults altogether.
* **Compilation cache** (`enable_compilation_cache`): importing turns on JAX's persistent
  compilation cache in ``$XDG_CACHE_HOME/cosserat-jax/xla`` (default
  ``~/.cache/cosserat-jax/xla``), so that a new process -- a script, a notebook kernel, a
  CLI command -- reuses the programs an earlier one compiled (the first solve of a rod size
  compiles for seconds and then runs in milliseconds).  The key is the program and the
  JAX/XLA version, so results do not depend on it.  ``COSSERAT_JAX_NO_CACHE=1`` turns it
  off; a cache the user configured (``JAX_COMPILATION_CACHE_DIR``, or
  ``jax_compilation_cache_dir`` set before the import) is left alone.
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
    if _flag(environ, OPT_OUT):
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


X64_OPT_OUT = "COSSERAT_JAX_NO_X64"
CACHE_OPT_OUT = "COSSERAT_JAX_NO_CACHE"


def _flag(environ, name) -> bool:
    return environ.get(name, "") in ("1", "true", "True")


def enable_x64() -> bool:
    """Turn on ``jax_enable_x64`` unless ``COSSERAT_JAX_NO_X64=1``; returns whether it did."""
    if _flag(os.environ, X64_OPT_OUT):
        return False
    import jax

    jax.config.update("jax_enable_x64", True)
    return True


def compilation_cache_dir(environ) -> str:
    """``$XDG_CACHE_HOME/cosserat-jax/xla`` (default ``~/.cache/cosserat-jax/xla``)."""
    root = environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(root, "cosserat-jax", "xla")


def enable_compilation_cache() -> str | None:
    """Keep XLA's compiled programs between processes in `compilation_cache_dir` (module
    docstring).  Returns the folder used, or None where it is off or the user's own."""
    if os.environ.get("JAX_COMPILATION_CACHE_DIR") or _flag(os.environ, CACHE_OPT_OUT):
        return None
    import jax

    if jax.config.jax_compilation_cache_dir:
        return None
    path = compilation_cache_dir(os.environ)
    jax.config.update("jax_compilation_cache_dir", path)
    # every program, down to the small eager operations (many of them, each quick to
    # compile, add up to seconds of a run)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    return path


def configure() -> None:
    """What importing `cosserat_jax` does: `enable_x64`, `apply_fast_compile_flags` and
    `enable_compilation_cache`."""
    enable_x64()
    apply_fast_compile_flags()
    enable_compilation_cache()


def initialize_distributed(coordinator_address: str | None = None, num_processes: int | None = None,
                           process_id: int | None = None, *, timeout_s: int = 300) -> None:
    """Join a multi-process JAX run (`jax.distributed.initialize`), so that `solve_batch`
    and ``cosserat-jax sweep --distributed`` split their load cases over every process's
    devices and gather the results on each (process 0 reports them).

    Call it once per process, before any other JAX computation.  On CPU it selects the
    gloo collectives (JAX's CPU backend has none by default).  With no arguments JAX reads
    the cluster from its environment -- under SLURM ``srun`` sets everything (one task per
    process) -- otherwise give all three, e.g. ``("10.0.0.1:4321", 2, 0)`` and
    ``("10.0.0.1:4321", 2, 1)``; the coordinator is process 0's host and a free port.
    A process that cannot reach the coordinator within `timeout_s` seconds raises.
    """
    import jax

    if num_processes is not None and num_processes < 1:
        raise ValueError(f"num_processes must be >= 1, got {num_processes}")
    if process_id is not None and num_processes is not None and not 0 <= process_id < num_processes:
        raise ValueError(f"process_id must be in [0, {num_processes - 1}], got {process_id}")
    if timeout_s < 1:
        raise ValueError(f"timeout_s must be >= 1 s, got {timeout_s}")
    if coordinator_address is not None and process_id not in (None, 0):
        # JAX's client aborts the whole process when it cannot connect: find that out first
        _wait_for_coordinator(coordinator_address, timeout_s)
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    jax.distributed.initialize(coordinator_address=coordinator_address, num_processes=num_processes,
                               process_id=process_id, initialization_timeout=int(timeout_s))


def _wait_for_coordinator(address: str, timeout_s: float) -> None:
    """Return once ``HOST:PORT`` accepts a TCP connection; `ConnectionError` after
    `timeout_s` seconds of trying."""
    import socket
    import time

    host, _, port = address.rpartition(":")
    if not host or not port.isdigit():
        raise ValueError(f"coordinator_address must be HOST:PORT, got {address!r}")
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            with socket.create_connection((host.strip("[]"), int(port)), timeout=1.0):
                return
        except OSError as e:
            if time.monotonic() >= deadline:
                raise ConnectionError(f"no coordinator at {address} after {timeout_s} s ({e})") from None
            time.sleep(0.2)
