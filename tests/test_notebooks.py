"""The notebooks: one per theme, stored without outputs.

`SUITE_NOTEBOOKS` run top to bottom in the suite (`helpers.run_notebook`, at the end of the
test module that checks the same computations, reusing its compiled programs).  The others
run with ``pytest --nbmake notebooks/``: in the suite, the five of them added ~2 minutes to
a suite that must finish within 15 minutes on 2 cores.
"""

import json
import pathlib

from helpers import NOTEBOOK_DIR

NOTEBOOKS = sorted(NOTEBOOK_DIR.glob("*.ipynb"))
THEMES = {"element_and_homogeneous", "ring_and_torsion", "cantilever_convergence_buckling",
          "branches_and_stability", "dynamics", "fitting", "batched_sweeps"}
SUITE_NOTEBOOKS = {"element_and_homogeneous", "fitting"}


def test_every_theme_has_a_notebook_stored_without_outputs():
    assert THEMES <= {p.stem for p in NOTEBOOKS}
    for p in NOTEBOOKS:
        for c in json.loads(p.read_text())["cells"]:
            if c["cell_type"] == "code":
                assert not c.get("outputs") and c.get("execution_count") is None, f"{p.name} has outputs"


def test_suite_notebooks_are_run_by_a_test():
    tests = "".join(f.read_text() for f in pathlib.Path(__file__).parent.glob("test_*.py"))
    for name in SUITE_NOTEBOOKS:
        assert f'run_notebook("{name}")' in tests, f"no test runs {name}.ipynb"
