"""Traced programs kept between processes (issue 27, item 6: latency).

JAX's persistent compilation cache keeps XLA's compiled programs, but a new process still
traces and lowers every program before it can look one up: for the static solve of a rod
that is 3-5 s of Python, longer than loading the compiled program (~1 s).  `exported_call`
keeps the lowered program itself (`jax.export`, serialized StableHLO) on disk, so that a
later process deserializes it (~0.2 s), lowers a small wrapper (~0.3 s) and finds the
compiled program in XLA's cache.

* **Where**: ``$COSSERAT_JAX_PROGRAM_DIR``, else ``$XDG_CACHE_HOME/cosserat-jax/programs``
  (default ``~/.cache/cosserat-jax/programs``), one file of ~0.1-1 MB per program.
* **When**: only with JAX's persistent compilation cache on (importing `cosserat_jax` turns
  it on), and never under a transformation: a call whose arguments hold a tracer (inside
  ``jax.grad``, ``jax.vmap``, ``jax.jit``) takes the ordinary traced path, so derivatives and
  batching are those of the function itself.  ``COSSERAT_JAX_NO_PROGRAM_CACHE=1`` (or
  ``COSSERAT_JAX_NO_CACHE=1``) turns it off.
* **Key**: the function, the structure, shapes and dtypes of the arguments, the values of
  everything in them that is not an array, the source of this package and the versions of
  JAX and of the solver libraries.  Arguments holding anything whose identity cannot be
  written down across processes -- a lambda, a local function, a class or function of a
  user's own module (a custom material in a notebook: its code may change under the same
  name) -- take the ordinary path.  Changing the library's internals at run time
  (monkeypatching) is not seen by the key: turn the cache off for that.
* Results are the same program's, so the same to the last bit; a file that cannot be read
  is replaced.
"""

import dataclasses
import enum
import functools
import hashlib
import importlib.metadata
import inspect
import os
import pathlib
import pickle
import types

import jax
import numpy as np

PROGRAM_DIR_ENV = "COSSERAT_JAX_PROGRAM_DIR"
PROGRAM_OPT_OUT = "COSSERAT_JAX_NO_PROGRAM_CACHE"
CACHE_OPT_OUT = "COSSERAT_JAX_NO_CACHE"
# packages whose functions and classes may stand in a key by name: their code is pinned by
# the versions (or, for this package, the source hash) in the key
_NAMED_PACKAGES = ("cosserat_jax", "jax", "jaxlib", "equinox", "optimistix", "lineax", "diffrax", "numpy",
                   "builtins")
_VERSIONED = ("jax", "jaxlib", "equinox", "optimistix", "lineax", "flatbuffers")


class _Unkeyable(Exception):
    """An argument with no identity that holds across processes."""


def _flag(name) -> bool:
    return os.environ.get(name, "") in ("1", "true", "True")


def program_dir() -> str | None:
    """The folder exported programs are kept in, or None where the cache is off (module
    docstring: off without JAX's persistent compilation cache, or by opt-out)."""
    if _flag(PROGRAM_OPT_OUT) or _flag(CACHE_OPT_OUT) or not jax.config.jax_compilation_cache_dir:
        return None
    path = os.environ.get(PROGRAM_DIR_ENV)
    if not path:
        root = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
        path = os.path.join(root, "cosserat-jax", "programs")
    return path


@functools.cache
def _serializable() -> bool:
    # jax.export's serialization needs the flatbuffers package
    try:
        import flatbuffers  # noqa: F401
    except ImportError:
        return False
    return True


@functools.cache
def _environment_key() -> str:
    """The package's source and the versions its programs depend on."""
    h = hashlib.sha256()
    package = pathlib.Path(__file__).resolve().parents[1]
    for path in sorted(package.rglob("*.py")):
        h.update(str(path.relative_to(package)).encode())
        h.update(path.read_bytes())
    for name in _VERSIONED:
        try:
            h.update(f"{name}={importlib.metadata.version(name)};".encode())
        except importlib.metadata.PackageNotFoundError:
            h.update(f"{name}=none;".encode())
    h.update(f"backend={jax.default_backend()};x64={jax.config.jax_enable_x64};"
             f"precision={jax.config.jax_default_matmul_precision}".encode())
    return h.hexdigest()


def _named(obj) -> str:
    module = getattr(obj, "__module__", None) or ""
    qualname = getattr(obj, "__qualname__", None) or ""
    if module.split(".")[0] not in _NAMED_PACKAGES or not qualname or "<" in qualname:
        raise _Unkeyable(f"{obj!r}")
    return f"{module}.{qualname}"


def _canonical(x, static: bool = False) -> str:
    """A text that names `x` the same in every process (arrays by shape and dtype, and by
    value where `static`), or `_Unkeyable`."""
    if x is None or isinstance(x, (bool, int, float, complex, str, bytes)):
        return f"{type(x).__name__}:{x!r}"
    if isinstance(x, np.generic):  # a NumPy scalar is no array leaf: static, by value
        return f"{x.dtype}:{x!r}"
    if isinstance(x, (jax.Array, np.ndarray)):
        if isinstance(x, jax.core.Tracer):
            raise _Unkeyable("a tracer")
        text = f"A{tuple(np.shape(x))}{x.dtype}{getattr(x, 'weak_type', False)}"
        if static:
            text += hashlib.sha256(np.ascontiguousarray(x).tobytes()).hexdigest()
        return text
    if isinstance(x, (tuple, list)):
        return f"{type(x).__name__}(" + ",".join(_canonical(v, static) for v in x) + ")"
    if isinstance(x, dict):
        items = sorted((_canonical(k, True), _canonical(v, static)) for k, v in x.items())
        return "dict(" + ",".join(f"{k}:{v}" for k, v in items) + ")"
    if isinstance(x, enum.Enum):
        return f"{_named(type(x))}.{x.name}"
    if isinstance(x, type):
        return _named(x)
    if isinstance(x, (types.FunctionType, types.BuiltinFunctionType)):
        return _named(x)
    if dataclasses.is_dataclass(x):  # equinox Modules among them
        fields = ",".join(
            f"{f.name}=" + _canonical(getattr(x, f.name), static or f.metadata.get("static", False))
            for f in dataclasses.fields(x))
        return f"{_named(type(x))}({fields})"
    raise _Unkeyable(f"{type(x).__name__}")


class _Program:
    """One exported program, callable on the array leaves of its arguments; its output
    comes back in the structure of ``out_template`` (the output with leaves 0, 1, ...)."""

    def __init__(self, exported, out_template):
        self.call = jax.jit(exported.call)
        self.out_structure = jax.tree_util.tree_structure(out_template)

    def __call__(self, arrays):
        return jax.tree_util.tree_unflatten(self.out_structure, self.call(*arrays))


# A program file: MAGIC, the length of the pickled output template (8 bytes, little
# endian), the template, then jax.export's serialization of the program.  The template is
# pickled -- the output's pytree structure holds equinox Modules, which jax.export does not
# serialize -- and read back from this package's own cache folder only (XLA's cache beside
# it holds machine code: it is trusted the same way).
MAGIC = b"cosserat-jax program 1\n"


def _write(f, out_template, blob):
    head = pickle.dumps(out_template)
    f.write(MAGIC + len(head).to_bytes(8, "little") + head + blob)


def _keep(path, write) -> None:
    """``write(file)`` into `path`, atomically (processes sharing the folder never read half
    a file); nothing where the folder cannot be written (the program still serves this
    process)."""
    tmp = f"{path}.{os.getpid()}.tmp"
    try:
        os.makedirs(os.path.dirname(path), exist_ok=True)
        with open(tmp, "wb") as f:
            write(f)
        os.replace(tmp, path)
    except OSError:
        pass


def _read(path):
    with open(path, "rb") as f:
        data = f.read()
    if not data.startswith(MAGIC):
        raise ValueError("not a program file")
    at = len(MAGIC)
    n = int.from_bytes(data[at:at + 8], "little")
    from jax import export

    template = pickle.loads(data[at + 8:at + 8 + n])
    return template, export.deserialize(bytearray(data[at + 8 + n:]))


# in-process: (fn, treedef, leaf signature) -> _Program, or None: the traced path (not
# exportable, or no key)
_PROGRAMS: dict = {}


@functools.cache
def _kind(leaf_type) -> str:
    # "tracer", "jax", "numpy" or "other", by type (an isinstance check per leaf is slow)
    if issubclass(leaf_type, jax.core.Tracer):
        return "tracer"
    if issubclass(leaf_type, jax.Array):
        return "jax"
    return "numpy" if issubclass(leaf_type, np.ndarray) else "other"


def _leaf_signature(leaves):
    """Per leaf its shape, dtype and weak type (arrays) or itself, and the positions of the
    array leaves (the program's inputs); None if a leaf is a tracer."""
    sig, dynamic = [], []
    for i, leaf in enumerate(leaves):
        kind = _kind(type(leaf))
        if kind == "tracer":
            return None
        if kind == "other":
            sig.append(leaf)
            continue
        sig.append(leaf.aval if kind == "jax" else (leaf.shape, leaf.dtype, False))
        dynamic.append(i)
    return tuple(sig), dynamic


def exported_call(fn, args: tuple, kwargs: dict | None = None):
    """``fn(*args, **kwargs)``, through a program exported to disk and reused by later processes
    (module docstring) where that is possible, else ``fn(*args)`` itself.

    Arguments:
        fn: a jitted function of `args` (e.g. an ``equinox.filter_jit``), whose non-array
            arguments are static.
        args: its positional arguments (a tuple of pytrees).
        kwargs: its keyword arguments (pytrees), if any.

    Returns:
        ``fn(*args, **kwargs)``.
    """
    kwargs = {} if kwargs is None else kwargs
    folder = program_dir()
    if folder is None or not _serializable():
        return fn(*args, **kwargs)
    leaves, treedef = jax.tree_util.tree_flatten((tuple(args), kwargs))
    signature = _leaf_signature(leaves)
    if signature is None:  # under a transformation
        return fn(*args, **kwargs)
    sig, dynamic = signature
    try:
        memo_key = (fn, treedef, sig)
        program = _PROGRAMS.get(memo_key, False)
    except TypeError:  # an unhashable static leaf
        return fn(*args, **kwargs)
    if program is False:
        program = _PROGRAMS[memo_key] = _load_or_export(fn, (tuple(args), kwargs), leaves, treedef, dynamic,
                                                        folder)
    if program is None:
        return fn(*args, **kwargs)
    return program([leaves[i] for i in dynamic])


def _load_or_export(fn, args, leaves, treedef, dynamic, folder):
    try:
        text = _named(getattr(fn, "__wrapped__", fn)) + "|" + _canonical(args) + "|" + _environment_key()
    except _Unkeyable:
        return None
    path = os.path.join(folder, hashlib.sha256(text.encode()).hexdigest() + ".exported")
    if os.path.exists(path + ".traced"):  # an earlier process found it not exportable
        return None
    try:
        template, exported = _read(path)
        if len(exported.in_avals) == len(dynamic):
            program = _Program(exported, template)
            if program.out_structure.num_leaves == len(exported.out_avals):
                return program
    except FileNotFoundError:
        pass  # none yet
    except Exception:  # noqa: BLE001 (unreadable: flatbuffers raises struct.error, pickle others)
        pass  # export anew, over it
    from jax import export

    structure = []

    def flat(*arrays):
        full = list(leaves)
        for i, a in zip(dynamic, arrays):
            full[i] = a
        a, k = jax.tree_util.tree_unflatten(treedef, full)
        out_leaves, out_def = jax.tree_util.tree_flatten(fn(*a, **k))
        structure.append(out_def)
        return out_leaves

    try:
        exported = export.export(jax.jit(flat))(*[leaves[i] for i in dynamic])
        blob = exported.serialize()
        template = jax.tree_util.tree_unflatten(structure[-1], list(range(structure[-1].num_leaves)))
        pickle.dumps(template)
    except Exception:  # noqa: BLE001 (what jax.export or pickle cannot carry: callbacks, effects, closures)
        # traced as usual; a marker spares later processes the attempt (the same key fails
        # the same way)
        _keep(path + ".traced", lambda f: None)
        return None
    _keep(path, lambda f: _write(f, template, blob))
    return _Program(exported, template)


def exported_jit(fn):
    """``equinox.filter_jit(fn)`` whose calls go through `exported_call` (positional and
    keyword arguments, defaults filled in, so that every spelling of a call is one
    program): a decorator.  The jitted function itself is ``.jitted``."""
    import equinox as eqx

    jitted = eqx.filter_jit(fn)
    signature = inspect.signature(fn)

    @functools.wraps(fn)
    def call(*args, **kwargs):
        bound = signature.bind(*args, **kwargs)
        bound.apply_defaults()
        return exported_call(jitted, bound.args, bound.kwargs)

    call.jitted = jitted
    return call
