"""The runner of ``cosserat-jax figures``: the figure units in worker processes side by side
(or one after the other), their parts of ``summary.json`` joined in the units' order."""

import concurrent.futures
import json
import multiprocessing
import os
import time

from .._config import enable_compilation_cache
from ._units import FIGURE_UNITS, SUMMARY_HEADER, FigureOptions

# The longest unit first; then the units are ordered so that a second worker compiles the
# program most units share (the static solve) early, where the persistent compilation cache
# passes it on to the other worker, and ends with short units, so that a pool of workers
# that takes the next unit when it is free ends at about the same time.
UNIT_SCHEDULE = ("fig9_10_11c", "fig3_7", "fitting", "fig8", "fig11", "vibration", "fig4", "fig5", "fig12")
"""The order in which `run_figures` runs the figure units (the longest first, for parallel jobs)."""


class Progress:
    """Progress lines of a figures run, timed from `t0`.

    `figure` starts a new figure: in a full run it also releases the compiled programs of
    the previous one (thousands of executables in one process can exhaust LLVM's code
    memory); a fast run keeps them, so that its figures share their programs.  `note`
    reports within a figure.
    """

    def __init__(self, t0: float, release_between_figures: bool):
        self.t0 = t0
        self.release_between_figures = release_between_figures

    def note(self, msg: str) -> None:
        print(f"[{time.time() - self.t0:6.1f} s] {msg}", flush=True)

    def figure(self, msg: str) -> None:
        if self.release_between_figures:
            import jax

            jax.clear_caches()
        self.note(msg)


def run_unit(name: str, options: FigureOptions, t0: float) -> dict:
    """Run one figure unit and return its part of summary.json (also in a worker process)."""
    enable_compilation_cache()  # a worker process starts with JAX's defaults
    progress = Progress(t0, release_between_figures=not options.fast)
    summary = {}
    start = time.time()
    FIGURE_UNITS[name](options, summary, progress)
    progress.note(f"  unit {name} done in {time.time() - start:.1f} s")
    return summary


def run_figures(options: FigureOptions, units=None, jobs: int = 1) -> dict:
    """Draw the figures of `units` (default all of `FIGURE_UNITS`) into ``options.out`` and
    write ``summary.json`` there; `jobs` worker processes (1: in this process).

    Returns:
        The summary (also written to ``summary.json``).
    """
    units = list(FIGURE_UNITS) if units is None else list(units)
    unknown = [u for u in units if u not in FIGURE_UNITS]
    if unknown or not units:
        raise ValueError(f"units must be a non-empty subset of {','.join(FIGURE_UNITS)}, got {units!r}")
    if not (isinstance(jobs, int) and jobs >= 1):
        raise ValueError(f"jobs must be an integer >= 1, got {jobs!r}")
    os.makedirs(options.out, exist_ok=True)
    t0 = time.time()
    parts = {}
    if jobs == 1:
        for name in units:
            parts[name] = run_unit(name, options, t0)
    else:
        # Most of this job is XLA compiling, on about one core per program: worker
        # processes run the units side by side.  "spawn": a forked JAX is unsafe.
        ctx = multiprocessing.get_context("spawn")
        with concurrent.futures.ProcessPoolExecutor(min(jobs, len(units)), mp_context=ctx) as pool:
            # a unit missing from the schedule still runs (last)
            order = sorted(units, key=lambda u: UNIT_SCHEDULE.index(u) if u in UNIT_SCHEDULE else len(FIGURE_UNITS))
            futures = {name: pool.submit(run_unit, name, options, t0) for name in order}
            for name, fut in futures.items():
                parts[name] = fut.result()
    summary = dict(SUMMARY_HEADER)
    for name in FIGURE_UNITS:
        summary.update(parts.get(name, {}))
    with open(os.path.join(options.out, "summary.json"), "w") as fh:
        json.dump(summary, fh, indent=2)
    print(f"[{time.time() - t0:6.1f} s] wrote the figures and summary.json to {options.out}", flush=True)
    return summary
