"""The notebooks: one per theme, stored without outputs, each run top to bottom by a test.

Each notebook runs (`helpers.run_notebook`) at the end of the test module that checks the
same computations, so that it reuses that module's compiled programs; this module checks
that every notebook has such a test.
"""

import json

from helpers import NOTEBOOK_DIR, TESTS

NOTEBOOKS = sorted(NOTEBOOK_DIR.glob("*.ipynb"))
THEMES = {"element_and_homogeneous", "ring_and_torsion", "cantilever_convergence_buckling",
          "branches_and_stability", "dynamics", "fitting", "batched_sweeps"}


def test_every_theme_has_a_notebook_stored_without_outputs():
    assert THEMES <= {p.stem for p in NOTEBOOKS}
    for p in NOTEBOOKS:
        for c in json.loads(p.read_text())["cells"]:
            if c["cell_type"] == "code":
                assert not c.get("outputs") and c.get("execution_count") is None, f"{p.name} has outputs"


def test_every_notebook_is_run_by_a_test():
    tests = "".join(f.read_text() for f in TESTS.rglob("test_*.py"))
    for p in NOTEBOOKS:
        assert f'run_notebook("{p.stem}")' in tests, f"no test runs {p.name}"
