"""The tutorial notebooks: stored with their outputs from a full-size run of the current code,
each run at small size by a test of the module that checks the same computations.

`notebooks/execute.py` runs a notebook in a fresh kernel and records the hash of its code
cells; a notebook whose code changed since (stale outputs) fails here.  Each notebook runs
(`helpers.run_notebook`, at small sizes through its parameter cell) at the end of the test
module that checks the same computations, so that it reuses that module's compiled programs;
this module checks that every notebook has such a test.
"""

import importlib.util
import json

import pytest

from helpers import NOTEBOOK_DIR, TESTS

NOTEBOOKS = sorted(NOTEBOOK_DIR.glob("*.ipynb"))
# the tutorials the documentation issue asks for, and the paper's themes
TUTORIALS = {"first_rod", "branches_and_stability", "hourglass_control", "fitting", "batched_sweeps", "dynamics",
             "spatial_and_export", "problem_files_and_cli", "element_and_homogeneous", "ring_and_torsion",
             "cantilever_convergence_buckling"}


def _execute_module():
    spec = importlib.util.spec_from_file_location("execute_notebooks", NOTEBOOK_DIR / "execute.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_every_tutorial_has_a_notebook():
    assert TUTORIALS <= {p.stem for p in NOTEBOOKS}


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_is_stored_with_current_outputs(path):
    nb = json.loads(path.read_text())
    code = [c for c in nb["cells"] if c["cell_type"] == "code"]
    # executed top to bottom in one kernel: every code cell ran, in order
    counts = [c.get("execution_count") for c in code]
    assert None not in counts and counts == sorted(counts), f"{path.name}: not executed in order ({counts})"
    outputs = [o for c in code for o in c.get("outputs", [])]
    assert not [o for o in outputs if o["output_type"] == "error"], f"{path.name} stores an error"
    assert any("image/png" in o.get("data", {}) for o in outputs), f"{path.name} has no plot"
    # the outputs belong to the code as it is now
    recorded = nb["metadata"].get("cosserat_jax", {}).get("code_sha256")
    assert recorded == _execute_module().code_hash(nb["cells"]), (
        f"{path.name}: its code changed since it was executed; run `python notebooks/execute.py {path.stem}`")


def test_the_hash_sees_a_changed_code_cell():
    h = _execute_module().code_hash
    cells = [{"cell_type": "markdown", "source": "text"}, {"cell_type": "code", "source": ["a = 1\n", "b = 2"]}]
    changed = [cells[0], {"cell_type": "code", "source": "a = 1\nb = 3"}]
    same = [{"cell_type": "markdown", "source": "other text"}, {"cell_type": "code", "source": "a = 1\nb = 2"}]
    assert h(cells) != h(changed) and h(cells) == h(same)


def test_every_notebook_is_run_by_a_test():
    tests = "".join(f.read_text() for f in TESTS.rglob("test_*.py"))
    for p in NOTEBOOKS:
        assert f'run_notebook("{p.stem}"' in tests, f"no test runs {p.name}"
