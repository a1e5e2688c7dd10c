"""Programs exported to disk and reused by later processes (`_misc/exported.py`, issue 27
item 6).  In-process: the memo of loaded programs is cleared to stand for a new process."""

import os

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from cosserat_jax._misc import exported as ex


class Spring(eqx.Module):
    k: jax.Array
    power: int = eqx.field(static=True, default=2)


def energy(spring: Spring, x, scale=1.0):
    return {"e": scale * jnp.sum(spring.k * x**spring.power), "g": spring.k * x}


energy_exported = ex.exported_jit(energy)


class Pair(eqx.Module):
    a: jax.Array
    b: jax.Array


def _pair(x):
    return Pair(a=2.0 * x, b=jnp.sin(x))


pair_exported = ex.exported_jit(_pair)


@pytest.fixture
def programs(tmp_path, monkeypatch):
    """An empty program folder, and the in-process memo emptied before and after."""
    monkeypatch.setenv(ex.PROGRAM_DIR_ENV, str(tmp_path))
    monkeypatch.delenv(ex.PROGRAM_OPT_OUT, raising=False)
    monkeypatch.delenv(ex.CACHE_OPT_OUT, raising=False)
    # this module's functions and classes may stand in a key by name, as the library's do
    monkeypatch.setattr(ex, "_NAMED_PACKAGES", ex._NAMED_PACKAGES + (__name__.split(".")[0],))
    ex._PROGRAMS.clear()
    yield tmp_path
    ex._PROGRAMS.clear()


def _files(folder):
    return sorted(p for p in os.listdir(folder) if p.endswith(".exported"))


def test_a_new_process_loads_the_program_and_gets_the_same_bits(programs, monkeypatch):
    # flatbuffers (jax.export's serialization) is a dependency (pyproject.toml): no skip
    assert ex._serializable()
    assert jax.config.jax_compilation_cache_dir  # the suite runs with the persistent cache
    export_fn = jax.export.export
    spring, x = Spring(k=jnp.array([1.0, 3.0])), jnp.array([0.5, -2.0])
    plain = eqx.filter_jit(energy)(spring, x, 2.0)
    first = energy_exported(spring, x, scale=2.0)
    assert len(_files(programs)) == 1
    ex._PROGRAMS.clear()  # a new process
    exports = []
    monkeypatch.setattr(jax.export, "export", lambda *a, **k: exports.append(a))
    again = energy_exported(spring, x, 2.0)  # positional or keyword: one program
    assert exports == [] and all(isinstance(p, ex._Program) for p in ex._PROGRAMS.values())
    for out in (first, again):
        assert set(out) == {"e", "g"}
        np.testing.assert_array_equal(out["e"], plain["e"])
        np.testing.assert_array_equal(out["g"], plain["g"])
    # new shapes, a new static value: new programs, each right
    y = jnp.array([1.0, 2.0, 3.0])
    monkeypatch.setattr(jax.export, "export", export_fn)
    cube = energy_exported(Spring(k=jnp.ones(3), power=3), y)
    assert float(cube["e"]) == 36.0  # 1 + 8 + 27
    assert len(_files(programs)) == 2
    # a custom output structure comes back as itself
    p = pair_exported(jnp.array([0.3]))
    ex._PROGRAMS.clear()
    q = pair_exported(jnp.array([0.3]))
    assert isinstance(q, Pair)
    np.testing.assert_array_equal(q.b, p.b)
    np.testing.assert_array_equal(q.a, jnp.array([0.6]))


def test_transformed_calls_unkeyable_arguments_and_opt_out_take_the_plain_path(programs, monkeypatch):
    spring = Spring(k=jnp.array([2.0]))
    # under grad (tracers): the function's own derivative, and nothing exported
    g = jax.grad(lambda x: energy_exported(spring, x)["e"])(jnp.array([3.0]))
    np.testing.assert_allclose(g, [12.0], rtol=0, atol=0)  # d(2 x^2)/dx = 4 x
    v = jax.vmap(lambda x: energy_exported(spring, x)["e"])(jnp.array([[1.0], [2.0]]))
    np.testing.assert_array_equal(v, [2.0, 8.0])
    assert _files(programs) == []
    # a lambda has no name that holds across processes: not kept
    lam = Spring(k=jnp.array([1.0]), power=2)
    out = ex.exported_call(eqx.filter_jit(lambda s, x, f: f(s.k * x)), (lam, jnp.array([2.0]), lambda z: z + 1))
    np.testing.assert_array_equal(out, [3.0])
    assert _files(programs) == []
    monkeypatch.setenv(ex.PROGRAM_OPT_OUT, "1")
    assert ex.program_dir() is None
    np.testing.assert_array_equal(energy_exported(spring, jnp.array([1.0]))["e"], 2.0)
    assert _files(programs) == []


def _host_square(x):
    # a host callback: jax.export cannot serialize it
    return jax.pure_callback(lambda v: np.asarray(v) ** 2, jax.ShapeDtypeStruct(x.shape, x.dtype), x)


host_square = ex.exported_jit(_host_square)


def test_a_program_jax_export_cannot_carry_is_traced_and_marked(programs, monkeypatch):
    x = jnp.array([1.5, -2.0])
    np.testing.assert_array_equal(host_square(x), [2.25, 4.0])
    names = os.listdir(programs)
    assert len(names) == 1 and names[0].endswith(".exported.traced")
    ex._PROGRAMS.clear()  # a new process does not try again
    exports = []
    real = jax.export.export
    monkeypatch.setattr(jax.export, "export", lambda *a, **k: exports.append(a) or real(*a, **k))
    np.testing.assert_array_equal(host_square(x), [2.25, 4.0])
    assert exports == [] and os.listdir(programs) == names


def test_an_unreadable_program_file_is_replaced(programs):
    # flatbuffers (jax.export's serialization) is a dependency (pyproject.toml): no skip
    assert ex._serializable()
    spring, x = Spring(k=jnp.array([1.5])), jnp.array([2.0])
    energy_exported(spring, x)
    (name,) = _files(programs)
    (programs / name).write_bytes(b"not a program")
    ex._PROGRAMS.clear()
    np.testing.assert_array_equal(energy_exported(spring, x)["e"], 6.0)
    template, program = ex._read(str(programs / name))  # a valid program again
    assert set(template) == {"e", "g"} and len(program.out_avals) == 2


def test_canonical_names_hold_across_processes_and_refuse_what_cannot(programs):
    a = ex._canonical((Spring(k=jnp.ones(2)), np.float64(1.0), "x", None, (True, 3)))
    b = ex._canonical((Spring(k=jnp.zeros(2)), np.float64(1.0), "x", None, (True, 3)))
    assert a == b  # dynamic arrays by shape and dtype only
    assert ex._canonical(np.float64(2.0)) != ex._canonical(np.float64(1.0))  # a NumPy scalar is static
    assert ex._canonical(Spring(k=jnp.ones(2), power=3)) != ex._canonical(Spring(k=jnp.ones(2)))
    assert ex._canonical(Spring(k=jnp.ones(3))) != ex._canonical(Spring(k=jnp.ones(2)))
    assert "0x" not in ex._canonical(ex.exported_call)
    class Local(eqx.Module):
        k: jax.Array

    assert "Spring" in ex._canonical(Spring(k=jnp.ones(1)))
    # a lambda, an object without a stable text, a class of a function's own, a user's module
    user = type("UserSpring", (), {"__module__": "my_notebook"})
    for bad in (lambda: 0, object(), Local(k=jnp.ones(1)), user):
        with pytest.raises(ex._Unkeyable):
            ex._canonical(bad)


def test_the_library_entry_points_through_the_cache_equal_their_plain_path(programs, monkeypatch):
    # A static solve (an equinox Module out: StaticSolution), the continuation corrector
    # (a BorderedJacobian out, pickled as the output's template), the vibration and the
    # post-processing, each exported, then loaded as a new process would: every result
    # equal to the traced path's to the bit (one program, the same operations).
    # flatbuffers (jax.export's serialization) is a dependency (pyproject.toml): no skip
    assert ex._serializable()
    import cosserat_jax as cj
    from cosserat_jax import problems

    rod = cj.make_rod(cj.straight_rod(4))
    b = problems.cantilever_boundary(rod.reference, 0.001 * problems.load_unit(rod), 90.0)

    def run():
        sol = cj.solve_equilibrium(rod, b, load=1.0)
        path = cj.continue_load(rod, b, lam_stop=0.5)
        vib = cj.natural_frequencies(rod, b, sol.X, modes=3)
        forces = cj.section_forces(rod, sol.X)
        return [sol.X, sol.min_eigenvalues, sol.result._value, path.X, path.lam, path.eigenvalues, vib.omega2,
                np.asarray(forces["moment"])]

    monkeypatch.setenv(ex.PROGRAM_OPT_OUT, "1")
    plain = run()
    monkeypatch.delenv(ex.PROGRAM_OPT_OUT)
    first = run()
    written = _files(programs)
    assert len(written) >= 4
    ex._PROGRAMS.clear()  # a new process
    exports = []
    real = jax.export.export
    monkeypatch.setattr(jax.export, "export", lambda *a, **k: exports.append(a) or real(*a, **k))
    again = run()
    assert exports == [] and _files(programs) == written
    for p, f, a in zip(plain, first, again):
        np.testing.assert_array_equal(np.asarray(f), np.asarray(p))
        np.testing.assert_array_equal(np.asarray(a), np.asarray(p))
