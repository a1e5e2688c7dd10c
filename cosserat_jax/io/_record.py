"""A time record streamed to one ``.npz`` file in chunks, and resumed after a stop.

While a run is going, each chunk of saved states is a complete ``.npz`` of its own in the
folder ``PATH.parts/`` (written to a temporary name and renamed, so a killed process leaves
only whole chunks), with ``meta.json`` beside them (the totals so far).  When the run ends
-- completed or stopped -- the chunks are joined into ``PATH``, one array at a time and one
chunk at a time (the ``.npy`` header gives the full shape first), so memory never holds the
whole record; then the folder is removed.  A later run with ``resume`` continues from the
last saved state: from the folder when the process was killed, else from ``PATH`` itself
(moved back into the folder as its first chunk, not read into memory).

Arrays of ``PATH`` (time first): those of `save_npz` (``centroids``, ``directors``,
``corners``, ``faces``, ``height``, ``width``) plus ``t``, ``V``, ``kinetic``, ``strain``,
``load_potential``, ``dissipated``, ``total``, and the scalars ``steps``,
``newton_iterations``, ``completed``, ``t_reached``, ``dt``, ``method``, ``reason`` and
``problem_sha256`` (the problem the record belongs to).
"""

import json
import os
import pathlib
import shutil
import zipfile

import numpy as np

from ._export import save_npz

__all__ = ["RecordError", "StreamingRecord"]

SERIES = ("centroids", "directors", "corners", "t", "V", "kinetic", "strain", "load_potential", "dissipated",
          "total")
"""The arrays of a record with one row per saved time."""
_CONSTANT = ("faces", "height", "width")
_META = ("steps", "newton_iterations", "completed", "t_reached", "dt", "method", "reason", "problem_sha256")


class RecordError(ValueError):
    """A record that cannot be resumed (another problem, a file of an older version)."""


class StreamingRecord:
    """The chunked writer of one record (see the module docstring).

    Arguments:
        path: the final ``.npz`` file.
        height, width: the section sizes for the corners [m].
        problem_sha256: identifies the problem; `resume` refuses a record of another.
    """

    def __init__(self, path, height: float, width: float, problem_sha256: str):
        self.path = pathlib.Path(path)
        self.parts = self.path.with_name(self.path.name + ".parts")
        self.height, self.width, self.sha = float(height), float(width), problem_sha256
        self.meta = {"chunks": 0, "rows": 0, "steps": 0, "newton_iterations": 0, "problem_sha256": problem_sha256}

    # ------------------------------------------------------------------ writing

    def start(self) -> None:
        """Begin a new record (an old one at `path` or its folder is replaced)."""
        if self.parts.exists():
            shutil.rmtree(self.parts)
        self.parts.mkdir(parents=True)
        self._write_meta()

    def append(self, X, *, t, V, kinetic, strain, load_potential, dissipated, total, steps: int,
               newton_iterations: int, **meta) -> None:
        """Add a chunk: ``X`` (k, N+1, 3, 3) and the per-row arrays (k,), with the chunk's
        step and Newton counts (added to the totals) and the run's state so far (``meta``:
        ``completed``, ``t_reached``, ``dt``, ``method``, ``reason``)."""
        k = self.meta["chunks"]
        final = self.parts / f"chunk_{k:05d}.npz"
        tmp = self.parts / f"chunk_{k:05d}.tmp.npz"
        save_npz(tmp, X, self.height, self.width, t=t, V=V, kinetic=kinetic, strain=strain,
                 load_potential=load_potential, dissipated=dissipated, total=total)
        os.replace(tmp, final)
        self.meta.update(meta, chunks=k + 1, rows=self.meta["rows"] + len(t),
                         steps=self.meta["steps"] + int(steps),
                         newton_iterations=self.meta["newton_iterations"] + int(newton_iterations))
        self._write_meta()

    def _write_meta(self):
        tmp = self.parts / "meta.tmp.json"
        tmp.write_text(json.dumps(self.meta))
        os.replace(tmp, self.parts / "meta.json")

    def chunk_files(self) -> list[pathlib.Path]:
        return [self.parts / f"chunk_{k:05d}.npz" for k in range(self.meta["chunks"])]

    def finish(self) -> pathlib.Path:
        """Join the chunks into `path` (streamed, one chunk in memory at a time) and remove
        the folder."""
        files = self.chunk_files()
        if not files:
            raise RecordError(f"{self.path}: nothing was recorded")
        shapes = {}
        for f in files:
            with np.load(f) as z:
                for key in SERIES:
                    shape, dtype = z[key].shape, z[key].dtype
                    rows = shapes.get(key, (0, shape[1:], dtype))[0]
                    shapes[key] = (rows + shape[0], shape[1:], dtype)
        tmp = self.path.with_name(self.path.name + ".tmp")
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_STORED, allowZip64=True) as zf:
            for key in SERIES:
                rows, tail, dtype = shapes[key]
                with zf.open(f"{key}.npy", "w", force_zip64=True) as fh:
                    np.lib.format.write_array_header_2_0(
                        fh, {"descr": np.lib.format.dtype_to_descr(dtype), "fortran_order": False,
                             "shape": (rows, *tail)})
                    for f in files:
                        with np.load(f) as z:
                            fh.write(np.ascontiguousarray(z[key]).tobytes())
            with np.load(files[0]) as z:
                constants = {key: z[key] for key in _CONSTANT}
            scalars = {key: np.asarray(self.meta[key]) for key in _META}
            for key, value in {**constants, **scalars}.items():
                with zf.open(f"{key}.npy", "w") as fh:
                    np.lib.format.write_array(fh, np.asarray(value))
        os.replace(tmp, self.path)
        shutil.rmtree(self.parts)
        return self.path

    # ------------------------------------------------------------------ resuming

    def resume(self) -> dict | None:
        """Open the record for continuing; returns its last saved row (``t``, ``X``, ``V``,
        ``dissipated``) and the totals, or None when there is none to resume.  Raises
        `RecordError` for a record of another problem or of an older version."""
        if self.parts.exists() and (self.parts / "meta.json").exists():
            meta = json.loads((self.parts / "meta.json").read_text())
            # a chunk written after the last meta update (killed between the two) is dropped
            for f in self.parts.glob("chunk_*.npz"):
                if int(f.stem.split("_")[1]) >= meta["chunks"]:
                    f.unlink()
        elif self.path.exists():
            try:
                with np.load(self.path) as z:
                    missing = [k for k in (*SERIES, *_META) if k not in z.files]
                    if missing:
                        raise RecordError(f"{self.path}: not a record this version can resume "
                                          f"(no {', '.join(missing)})")
                    meta = {key: z[key].item() for key in _META}
                    meta.update(chunks=1, rows=int(z["t"].shape[0]))
            except (OSError, ValueError, zipfile.BadZipFile) as e:
                if isinstance(e, RecordError):
                    raise
                raise RecordError(f"{self.path}: cannot read it ({e})") from None
            self._check(meta)  # (before the file is moved: a refused record stays as it was)
            self.parts.mkdir(parents=True, exist_ok=True)
            os.replace(self.path, self.parts / "chunk_00000.npz")
        else:
            return None
        self._check(meta)
        self.meta = meta
        self._write_meta()
        last = self.chunk_files()[-1]
        with np.load(last) as z:
            X = np.concatenate([z["centroids"][-1][:, None], z["directors"][-1]], axis=1)
            return {"t": float(z["t"][-1]), "X": X, "V": np.asarray(z["V"][-1]),
                    "dissipated": float(z["dissipated"][-1]), "rows": int(meta["rows"]), "meta": meta}

    def _check(self, meta):
        if meta.get("problem_sha256") != self.sha:
            raise RecordError(f"{self.path}: the record belongs to another problem (its problem_sha256 "
                              f"{str(meta.get('problem_sha256'))[:12]}... is not this file's {self.sha[:12]}...)")

    def rows(self, keys, tip_nodes=None) -> dict:
        """The per-row arrays ``keys`` of the whole record (small ones: ``t``, energies;
        ``tip`` is the last node's centroid, ``tips`` those of the nodes `tip_nodes`: the
        rods' last nodes of a system), chunk by chunk."""
        out = {key: [] for key in keys}
        for f in self.chunk_files():
            with np.load(f) as z:
                for key in keys:
                    out[key].append(z["centroids"][:, -1] if key == "tip" else
                                    z["centroids"][:, tip_nodes] if key == "tips" else z[key])
        return {key: np.concatenate(v) for key, v in out.items()}
