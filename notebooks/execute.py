"""Run the tutorial notebooks at their full size in a fresh Jupyter kernel each and store them
with their outputs, recording the hash of their code cells in the notebook's metadata
(``metadata["cosserat_jax"]["code_sha256"]``): the test suite fails a notebook whose code
changed since it was executed (`tests/integration/test_notebooks.py`).

    python notebooks/execute.py                 # every notebook
    python notebooks/execute.py first_rod ...   # some of them (names without .ipynb)
"""

import argparse
import datetime
import hashlib
import json
import pathlib
import sys
import time

HERE = pathlib.Path(__file__).resolve().parent


def code_hash(cells) -> str:
    """SHA-256 of the sources of the code cells (a notebook's ``cells`` list, as stored)."""
    sources = ["".join(c["source"]) if isinstance(c["source"], list) else c["source"]
               for c in cells if c["cell_type"] == "code"]
    return hashlib.sha256(json.dumps(sources).encode()).hexdigest()


def tidy_streams(cells) -> None:
    """Store what a reader of the live notebook saw: consecutive stream outputs of a cell
    merged, and of each line rewritten by carriage returns (a progress bar) only its last
    state."""
    for cell in cells:
        if cell["cell_type"] != "code":
            continue
        merged = []
        for out in cell.get("outputs", []):
            if out["output_type"] == "stream" and merged and merged[-1]["output_type"] == "stream" \
                    and merged[-1]["name"] == out["name"]:
                merged[-1]["text"] += out["text"]
            else:
                merged.append(out)
        for out in merged:
            if out["output_type"] == "stream":
                text = "".join(out["text"]) if isinstance(out["text"], list) else out["text"]
                lines = [[seg for seg in line.split("\r") if seg.strip()] for line in text.split("\n")]
                out["text"] = "\n".join(segs[-1] if segs else "" for segs in lines)
        cell["outputs"] = merged


def execute(path: pathlib.Path, timeout: int) -> float:
    """Execute one notebook in place (outputs, execution counts, metadata); seconds taken."""
    import nbclient
    import nbformat

    import cosserat_jax

    nb = nbformat.read(path, as_version=4)
    start = time.time()
    nbclient.NotebookClient(nb, timeout=timeout, kernel_name="python3",
                            resources={"metadata": {"path": str(HERE.parent)}}).execute()
    took = time.time() - start
    tidy_streams(nb.cells)
    nb.metadata["cosserat_jax"] = {
        "code_sha256": code_hash(nb.cells),
        "executed": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "version": cosserat_jax.__version__,
        "seconds": round(took, 1),
    }
    nbformat.write(nb, path)
    return took


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", help="notebook names (default: all)")
    parser.add_argument("--timeout", type=int, default=3600, help="seconds per cell")
    args = parser.parse_args(argv)
    paths = [HERE / f"{n}.ipynb" for n in args.names] or sorted(HERE.glob("*.ipynb"))
    for p in paths:
        if not p.exists():
            print(f"no notebook {p.name}", file=sys.stderr)
            return 2
        print(f"{p.name}: {execute(p, args.timeout):.1f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
