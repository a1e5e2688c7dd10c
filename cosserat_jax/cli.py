"""Command-line interface ``cosserat-jax``: the parser and thin handlers (JSON contracts
documented in docs/cli.md).

Exit status: 0 success; 2 bad arguments; 1 a solve that did not converge; 3 a limit point
met below the requested load (cantilever continuation).
"""

import argparse
import json
import math
import os
import sys

from ._config import enable_compilation_cache
from ._model.paper_values import DEFAULT_DENSITY, PAPER_K, PAPER_SLENDERNESS
from .figures import FIGURE_UNITS, FigureOptions, run_figures

# set to 1 for the Python traceback of an unexpected error (otherwise one line, exit 1)
TRACEBACK_ENV = "COSSERAT_JAX_TRACEBACK"


def _fail(msg: str, code: int) -> int:
    print(f"cosserat-jax: error: {msg}", file=sys.stderr)
    return code


def _cantilever(args) -> int:
    from . import paper
    from ._elastica import elastica
    from ._postprocess import bending_stiffness

    if args.elastica:
        rod = paper.paper_rod(args.elements, args.slenderness, k=args.k)
        P = paper.load_unit(rod, args.load)
        el = elastica(P, float(bending_stiffness(rod)), paper.PAPER_LENGTH, args.angle)
        out = {
            "tip": [float(v) for v in el.tip],
            "tip_angle": float(el.tip_angle),
            "kappa0": float(el.kappa0),
            "converged": bool(el.converged),
        }
        code = 0 if out["converged"] else 1
    else:
        if args.branch != "I" and args.angle != 90.0:
            return _fail("--branch II/III needs the vertical force (--angle 90)", 2)
        res = paper.cantilever(
            args.elements, args.load, args.angle, slenderness=args.slenderness, k=args.k,
            start=args.start, branch=args.branch,
        )
        out = res.to_json()
        if out["limit_load"] is not None:
            code = 3
        else:
            code = 0 if out["converged"] else 1
    _print(out, args.json)
    if code == 1:
        print(f"cosserat-jax: error: not converged: {out.get('reason', '')}", file=sys.stderr)
    elif code == 3:
        print(f"cosserat-jax: error: limit point at P/(mu* A) = {out['limit_load']:.8g}: the requested "
              f"load is not reached on this branch ({out['procedure']})", file=sys.stderr)
    return code


def _sensitivity(args) -> int:
    from . import paper

    wrt = [w.strip() for w in args.wrt.split(",") if w.strip()]
    out = paper.cantilever_sensitivity(args.elements, args.load, args.angle, wrt,
                                          slenderness=args.slenderness, k=args.k)
    _print(out, args.json)
    if not out["converged"]:
        return _fail("the equilibrium did not converge; derivatives are meaningless", 1)
    return 0


def _buckling(args) -> int:
    from . import paper

    res = paper.buckling(args.elements, args.load_ratio, slenderness=args.slenderness, k=args.k)
    out = res.to_json()
    _print(out, args.json)
    if not out["converged"]:
        return _fail(f"not converged: {out['reason']}", 1)
    return 0


def _ring_torsion(args) -> int:
    from . import paper

    if args.command == "ring":
        fn = paper.ring_chain if args.chain else paper.ring_element
        r = fn(args.elements, args.slenderness, k=args.k)
        out = {"moment_normalized": r.normalized, "eps1": r.eps1, "eps2": r.eps2,
               "eps3": r.eps3, "epsv": r.epsv, "closure_gap": r.closure_gap}
    else:
        fn = paper.torsion_chain if args.chain else paper.torsion_element
        r = fn(args.elements, args.slenderness, k=args.k)
        out = {"torque_normalized": r.normalized, "eps1": r.eps1, "eps2": r.eps2,
               "eps3": r.eps3, "epsv": r.epsv}
    out["converged"] = r.converged
    out["construction"] = "chain" if args.chain else "element-wise"
    out["stable"] = bool(r.solution.min_eigenvalues[0] > 0)
    _print(out, args.json)
    if not r.converged:
        return _fail(f"not converged: {r.reason}", 1)
    return 0


def _vibrate(args) -> int:
    from . import paper

    if args.modes < 1:
        return _fail(f"--modes must be an integer >= 1, got {args.modes}", 2)
    out = paper.vibration(args.elements, args.slenderness, support=args.support,
                           inertia=args.inertia, modes=args.modes, k=args.k, density=args.density)
    _print(out, args.json)
    return 0


def _release(args) -> int:
    from . import paper

    if not (math.isfinite(args.periods) and args.periods > 0):
        return _fail(f"--periods must be finite and > 0, got {args.periods}", 2)
    if not args.load > 0:
        return _fail(f"--load must be finite and > 0, got {args.load}", 2)
    res = paper.released_cantilever(
        args.elements, args.load, args.periods, slenderness=args.slenderness, k=args.k,
        inertia=args.inertia, density=args.density, rtol=args.rtol, atol=args.atol,
        samples_per_period=args.samples_per_period, progress=args.progress,
    )
    out = res.to_json()
    _print(out, args.json)
    if not out["completed"]:
        return _fail(f"the integration stopped early: {res.trajectory.reason}", 1)
    return 0


def _sweep(args) -> int:
    if args.distributed:
        from ._config import initialize_distributed

        if args.num_processes is not None and args.num_processes < 1:
            return _fail(f"--num-processes must be >= 1, got {args.num_processes}", 2)
        if (args.process_id is not None and args.num_processes is not None
                and not 0 <= args.process_id < args.num_processes):
            return _fail(f"--process-id must be in [0, {args.num_processes - 1}], got {args.process_id}", 2)
        host, _, port = (args.coordinator or "").rpartition(":")
        if args.coordinator is not None and not (host and port.isdigit()):
            return _fail(f"--coordinator must be HOST:PORT, got {args.coordinator!r}", 2)
        if args.init_timeout < 1:
            return _fail(f"--init-timeout must be >= 1 s, got {args.init_timeout}", 2)
        try:
            initialize_distributed(args.coordinator, args.num_processes, args.process_id,
                                   timeout_s=args.init_timeout)
        except Exception as e:  # unreachable coordinator, a cluster JAX cannot detect, ...
            first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
            return _fail(f"--distributed: could not join the run ({first})", 1)
    from . import paper

    try:
        start, stop, count = args.loads.split(":")
        start, stop, count = float(start), float(stop), int(count)
    except ValueError:
        return _fail(f"--loads must be START:STOP:COUNT (e.g. 0.001:0.05:20), got {args.loads!r}", 2)
    if not (count >= 1 and 0 < start <= stop and math.isfinite(stop)):
        return _fail(f"--loads needs 0 < START <= STOP and COUNT >= 1, got {args.loads!r}", 2)
    import numpy as np

    loads = np.linspace(start, stop, count) if count > 1 else np.array([start])
    out = paper.cantilever_sweep(args.elements, loads, args.angle, branch=args.branch,
                                    slenderness=args.slenderness, k=args.k)
    import jax

    if jax.process_index() == 0:  # (every process holds the gathered results)
        _print(out, args.json)
    return 0


def _solve(args) -> int:
    import numpy as np

    from .io import ProblemFileError, load_problem, save_npz, save_vtp, solve_problem

    try:
        problem = load_problem(args.file)
    except ProblemFileError as e:
        return _fail(str(e), 2)
    sol, out = solve_problem(problem)
    ref = problem.rod.reference
    for path, save in ((args.npz, save_npz), (args.vtp, save_vtp)):
        if path and out["converged"]:  # never write an unconverged state as a result
            save(path, np.asarray(sol.X), float(ref.height), float(ref.width))
    _print(out, args.json)
    if not out["converged"]:
        return _fail(f"not converged: {out['reason']}", 1)
    return 0


def _simulate_file(args) -> int:
    from .io import ProblemFileError, load_problem, save_vtp, simulate_problem
    from .io._record import RecordError

    try:
        problem = load_problem(args.file)
        if problem.dynamics is None:
            raise ProblemFileError(f"problem file: {args.file}: dynamics: missing (simulate needs a dynamics block)")
    except ProblemFileError as e:
        return _fail(str(e), 2)
    if args.resume and not args.npz:
        return _fail("--resume continues the record of --npz PATH; give --npz", 2)
    if args.chunk is not None and args.chunk < 1:
        return _fail(f"--chunk must be an integer >= 1, got {args.chunk}", 2)
    ref = problem.rod.reference

    def write_pieces(first_row, ts, X):  # ParaView pieces, chunk by chunk
        for i, x in enumerate(X):
            save_vtp(_pvd_piece(args.pvd, first_row + i), x, float(ref.height), float(ref.width))

    try:
        _, out = simulate_problem(problem, progress=args.progress, record=args.npz, resume=args.resume,
                                  chunk=args.chunk or 100, on_chunk=write_pieces if args.pvd else None)
    except RecordError as e:
        return _fail(f"--resume: {e}", 2)
    if args.pvd:
        _write_pvd(args.pvd, out["energy"]["t"])
    _print(out, args.json)
    if not out["completed"]:
        return _fail(f"stopped at t = {out['t_reached']:.6g} s: {out['reason']}", 1)
    return 0


def _pvd_piece(path, i):
    import pathlib

    stem = pathlib.Path(path).with_suffix("")
    return stem.parent / f"{stem.name}_{i:05d}.vtp"


def _write_pvd(path, ts):
    """A ParaView time series: the ``.pvd`` collection of the pieces ``_pvd_piece(path, i)``
    (one ``.vtp`` per saved time, written beside it as the run goes)."""
    import pathlib

    entries = [f'    <DataSet timestep="{float(t)!r}" part="0" file="{_pvd_piece(path, i).name}"/>'
               for i, t in enumerate(ts)]
    pathlib.Path(path).write_text('<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1">\n  <Collection>\n'
                                  + "\n".join(entries) + "\n  </Collection>\n</VTKFile>\n")


def _finite(value):
    """`value` with every non-finite float replaced by None (JSON has no NaN)."""
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _print(out: dict, as_json: bool) -> None:
    if as_json:
        print(json.dumps(_finite(out), allow_nan=False))
    else:
        for key, val in out.items():
            print(f"{key:>18}: {val}")


def _figures(args) -> int:
    if args.jobs < 1:
        return _fail(f"--jobs must be an integer >= 1, got {args.jobs}", 2)
    units = list(FIGURE_UNITS) if args.only is None else [u.strip() for u in args.only.split(",") if u.strip()]
    unknown = [u for u in units if u not in FIGURE_UNITS]
    if unknown or not units:
        return _fail(f"--only takes a comma-separated subset of {','.join(FIGURE_UNITS)}, got {args.only!r}", 2)
    run_figures(FigureOptions(out=args.out, fast=args.fast), units, jobs=args.jobs)
    return 0


def _usable_cores() -> int:
    """Cores this process may run on (the affinity mask where the OS has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # macOS, Windows
        return os.cpu_count() or 1


class _Parser(argparse.ArgumentParser):
    """argparse with a bad argument reported on one line (exit status 2), as every other
    bad request is; the usage stays behind ``--help``."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="cosserat-jax", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)

    c = sub.add_parser("cantilever", help="cantilever under an end force (Section 10)")
    c.add_argument("--elements", type=int, default=32)
    c.add_argument("--load", type=float, required=True, help="P / (mu* A)")
    c.add_argument("--angle", type=float, default=90.0, help="force angle alpha [deg]")
    c.add_argument("--slenderness", type=float, default=PAPER_SLENDERNESS, help="L0 / H")
    c.add_argument("--k", type=float, default=PAPER_K, help="hour-glass constant (121)")
    c.add_argument("--start", choices=["zero", "elastica"], default="zero")
    c.add_argument("--branch", choices=["I", "II", "III"], default="I",
                   help="equilibrium branch (Figs. 9-10); II/III by the paper's end-moment protocol")
    c.add_argument("--elastica", action="store_true", help="report the elastica instead")
    c.add_argument("--json", action="store_true")
    c.set_defaults(func=_cantilever)

    for name, what in (("ring", "pure bending into a ring (Fig. 4)"),
                       ("torsion", "pure torsion by 2 pi (Fig. 5)")):
        r = sub.add_parser(name, help=what)
        r.add_argument("--elements", type=int, required=True)
        r.add_argument("--slenderness", type=float, required=True, help="L0 / H")
        r.add_argument("--chain", action="store_true", help="connected chain, not element-wise")
        r.add_argument("--k", type=float, default=PAPER_K)
        r.add_argument("--json", action="store_true")
        r.set_defaults(func=_ring_torsion)

    se = sub.add_parser("sensitivity", help="derivatives of tip and kappa(0) (implicit adjoint)")
    se.add_argument("--elements", type=int, default=8)
    se.add_argument("--load", type=float, required=True, help="P / (mu* A)")
    se.add_argument("--angle", type=float, default=90.0)
    se.add_argument("--slenderness", type=float, default=PAPER_SLENDERNESS)
    se.add_argument("--k", type=float, default=PAPER_K)
    se.add_argument("--wrt", default="load,k,k1,k3,mu,nu,height",
                    help="comma-separated subset of load,k,k1,k3,mu,nu,height")
    se.add_argument("--json", action="store_true")
    se.set_defaults(func=_sensitivity)

    bk = sub.add_parser("buckling", help="compressive end force (Fig. 12)")
    bk.add_argument("--elements", type=int, default=32)
    bk.add_argument("--load-ratio", type=float, required=True, help="P / Pcr, Pcr of (164)")
    bk.add_argument("--slenderness", type=float, default=PAPER_SLENDERNESS)
    bk.add_argument("--k", type=float, default=PAPER_K)
    bk.add_argument("--json", action="store_true")
    bk.set_defaults(func=_buckling)

    sw = sub.add_parser("sweep", help="equilibria at many loads on one branch (continuation)")
    sw.add_argument("--loads", required=True, help="START:STOP:COUNT of P / (mu* A)")
    sw.add_argument("--angle", type=float, default=90.0)
    sw.add_argument("--elements", type=int, default=32)
    sw.add_argument("--branch", choices=["I", "II", "III"], default="I")
    sw.add_argument("--slenderness", type=float, default=PAPER_SLENDERNESS)
    sw.add_argument("--k", type=float, default=PAPER_K)
    sw.add_argument("--json", action="store_true")
    sw.add_argument("--distributed", action="store_true",
                    help="split the load cases over the processes of a jax.distributed run "
                         "(run it in every process; process 0 prints)")
    sw.add_argument("--coordinator", default=None, help="HOST:PORT of process 0 (default: from SLURM)")
    sw.add_argument("--num-processes", type=int, default=None)
    sw.add_argument("--process-id", type=int, default=None)
    sw.add_argument("--init-timeout", type=int, default=120,
                    help="seconds to wait for the other processes to join (default 120)")
    sw.set_defaults(func=_sweep)

    vb = sub.add_parser("vibrate", help="natural frequencies and mode kinds (eigen-analysis)")
    vb.add_argument("--elements", type=int, default=32)
    vb.add_argument("--slenderness", type=float, default=PAPER_SLENDERNESS, help="L0 / H")
    vb.add_argument("--support", choices=["cantilever", "free"], default="cantilever")
    vb.add_argument("--inertia", choices=["paper", "integrated", "diagonal"], default="paper")
    vb.add_argument("--modes", type=int, default=6, help="number of elastic modes reported")
    vb.add_argument("--k", type=float, default=PAPER_K)
    vb.add_argument("--density", type=float, default=DEFAULT_DENSITY, help="rho_0* [kg/m^3]")
    vb.add_argument("--json", action="store_true")
    vb.set_defaults(func=_vibrate)

    rl = sub.add_parser("release", help="cantilever released from a static deflection")
    rl.add_argument("--elements", type=int, default=32)
    rl.add_argument("--load", type=float, required=True, help="P / (mu* A) of the deflection")
    rl.add_argument("--periods", type=float, default=5.0, help="duration in first-mode periods")
    rl.add_argument("--slenderness", type=float, default=PAPER_SLENDERNESS)
    rl.add_argument("--inertia", choices=["paper", "integrated", "diagonal"], default="paper")
    rl.add_argument("--k", type=float, default=PAPER_K)
    rl.add_argument("--density", type=float, default=DEFAULT_DENSITY, help="rho_0* [kg/m^3]")
    rl.add_argument("--rtol", type=float, default=1e-8, help="Tsit5 relative tolerance")
    rl.add_argument("--atol", type=float, default=1e-12, help="Tsit5 absolute tolerance (SI)")
    rl.add_argument("--samples-per-period", type=int, default=100)
    rl.add_argument("--progress", action="store_true", help="diffrax's progress meter")
    rl.add_argument("--json", action="store_true")
    rl.set_defaults(func=_release)

    so = sub.add_parser("solve", help="solve a JSON problem file (docs/guides/problem_files.md)")
    so.add_argument("file", help="path of the JSON problem file")
    so.add_argument("--json", action="store_true")
    so.add_argument("--npz", metavar="PATH", help="also write the deformed shape (.npz, see cosserat_jax.export)")
    so.add_argument("--vtp", metavar="PATH", help="also write it as VTK PolyData for ParaView (.vtp)")
    so.set_defaults(func=_solve)

    si = sub.add_parser("simulate", help="run the dynamics block of a JSON problem file (docs/guides/problem_files.md)")
    si.add_argument("file", help="path of the JSON problem file (with a dynamics block)")
    si.add_argument("--json", action="store_true")
    si.add_argument("--npz", metavar="PATH", help="also write the saved states (.npz: t, centroids, directors, V, "
                    "energies, ...), streamed in chunks")
    si.add_argument("--resume", action="store_true",
                    help="continue the stopped (or killed) run recorded in --npz PATH from its last saved state")
    si.add_argument("--chunk", type=int, metavar="K", default=None,
                    help="saved times per chunk (default 100): memory holds one chunk of states")
    si.add_argument("--pvd", metavar="PATH", help="also write a ParaView time series (.pvd and one .vtp per saved time)")
    si.add_argument("--progress", action="store_true", help="diffrax's progress meter (on stderr)")
    si.set_defaults(func=_simulate_file)

    f = sub.add_parser("figures", help="regenerate the paper's figures as PNG")
    f.add_argument("--out", default="figures_out")
    f.add_argument("--fast", action="store_true", help="N = 8 and coarser sweeps")
    f.add_argument("--jobs", type=int, default=_usable_cores(),
                   help="worker processes running the figures side by side (default: one per core, "
                        f"at most {len(FIGURE_UNITS)}); 1 runs them in this process, one after the other")
    f.add_argument("--only", metavar="UNITS", help="comma-separated subset of " + ",".join(FIGURE_UNITS)
                   + " (summary.json then holds their numbers only)")
    f.set_defaults(func=_figures)
    return p


def main(argv=None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse already printed one line on stderr
        return int(exc.code or 0)
    if args.command in ("cantilever", "ring", "torsion", "buckling", "sensitivity", "vibrate", "release",
                        "sweep"):
        if args.elements < 1:
            return _fail(f"--elements must be an integer >= 1, got {args.elements}", 2)
        if hasattr(args, "load") and not (math.isfinite(args.load) and args.load >= 0):
            return _fail(f"--load must be finite and >= 0, got {args.load}", 2)
        if hasattr(args, "load_ratio") and not (math.isfinite(args.load_ratio) and args.load_ratio > 0):
            return _fail(f"--load-ratio must be finite and > 0, got {args.load_ratio}", 2)
        if not args.slenderness > 0:
            return _fail(f"--slenderness must be > 0, got {args.slenderness}", 2)
        if not args.k >= 0:
            return _fail(f"--k must be >= 0, got {args.k}", 2)
    if hasattr(args, "density") and not (math.isfinite(args.density) and args.density > 0):
        return _fail(f"--density must be finite and > 0, got {args.density}", 2)
    enable_compilation_cache()
    try:
        return args.func(args)
    except ValueError as exc:
        return _fail(str(exc), 2)
    except Exception as exc:  # a request the model or the machine cannot meet: no traceback
        if os.environ.get(TRACEBACK_ENV) == "1":
            raise
        message = f"{type(exc).__name__}: {(str(exc).strip().splitlines() or [''])[0]}"
        if getattr(args, "json", False):
            # `simulate`'s contract reports `completed`, the solves' `converged`
            key = "completed" if getattr(args, "func", None) is _simulate_file else "converged"
            _print({key: False, "reason": message}, True)
        return _fail(f"{message} (set {TRACEBACK_ENV}=1 for the traceback)", 1)


if __name__ == "__main__":
    sys.exit(main())
