"""Command-line interface ``cosserat-jax`` (JSON contracts documented in the README).

Exit status: 0 success; 2 bad arguments; 1 a solve that did not converge; 3 a limit point
met below the requested load (cantilever continuation).
"""

import argparse
import json
import math
import os
import sys
import time


def _fail(msg: str, code: int) -> int:
    print(f"cosserat-jax: error: {msg}", file=sys.stderr)
    return code


def _cantilever(args) -> int:
    from . import problems
    from ._elastica import elastica
    from ._postprocess import bending_stiffness

    if args.elastica:
        rod = problems.paper_rod(args.elements, args.slenderness, k=args.k)
        P = args.load * 1.0e10 * float(rod.reference.area)
        el = elastica(P, float(bending_stiffness(rod)), 1.0, args.angle)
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
        res = problems.cantilever(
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
    from . import problems

    wrt = [w.strip() for w in args.wrt.split(",") if w.strip()]
    out = problems.cantilever_sensitivity(args.elements, args.load, args.angle, wrt,
                                          slenderness=args.slenderness, k=args.k)
    _print(out, args.json)
    if not out["converged"]:
        return _fail("the equilibrium did not converge; derivatives are meaningless", 1)
    return 0


def _buckling(args) -> int:
    from . import problems

    res = problems.buckling(args.elements, args.load_ratio, slenderness=args.slenderness, k=args.k)
    out = res.to_json()
    _print(out, args.json)
    if not out["converged"]:
        return _fail(f"not converged: {out['reason']}", 1)
    return 0


def _ring_torsion(args) -> int:
    from . import problems

    if args.command == "ring":
        fn = problems.ring_chain if args.chain else problems.ring_element
        r = fn(args.elements, args.slenderness, k=args.k)
        out = {"moment_normalized": r.normalized, "eps1": r.eps1, "eps2": r.eps2,
               "eps3": r.eps3, "epsv": r.epsv, "closure_gap": r.closure_gap}
    else:
        fn = problems.torsion_chain if args.chain else problems.torsion_element
        r = fn(args.elements, args.slenderness, k=args.k)
        out = {"torque_normalized": r.normalized, "eps1": r.eps1, "eps2": r.eps2,
               "eps3": r.eps3, "epsv": r.epsv}
    out["converged"] = r.converged
    out["construction"] = "chain" if args.chain else "element-wise"
    out["stable"] = bool(r.solution.min_eigenvalues[0] > 0)
    _print(out, args.json)
    if not r.converged:
        return _fail(f"not converged: {r.solution.reason}", 1)
    return 0


def _vibrate(args) -> int:
    from . import motion

    if args.modes < 1:
        return _fail(f"--modes must be an integer >= 1, got {args.modes}", 2)
    out = motion.vibration(args.elements, args.slenderness, support=args.support,
                           inertia=args.inertia, modes=args.modes, k=args.k, density=args.density)
    _print(out, args.json)
    return 0


def _release(args) -> int:
    from . import motion

    if not (math.isfinite(args.periods) and args.periods > 0):
        return _fail(f"--periods must be finite and > 0, got {args.periods}", 2)
    if not args.load > 0:
        return _fail(f"--load must be finite and > 0, got {args.load}", 2)
    res = motion.released_cantilever(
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
    from . import problems

    try:
        start, stop, count = args.loads.split(":")
        start, stop, count = float(start), float(stop), int(count)
    except ValueError:
        return _fail(f"--loads must be START:STOP:COUNT (e.g. 0.001:0.05:20), got {args.loads!r}", 2)
    if not (count >= 1 and 0 < start <= stop and math.isfinite(stop)):
        return _fail(f"--loads needs 0 < START <= STOP and COUNT >= 1, got {args.loads!r}", 2)
    import numpy as np

    loads = np.linspace(start, stop, count) if count > 1 else np.array([start])
    out = problems.cantilever_sweep(args.elements, loads, args.angle, branch=args.branch,
                                    slenderness=args.slenderness, k=args.k)
    _print(out, args.json)
    return 0


def _solve(args) -> int:
    import numpy as np

    from . import export
    from .problem_file import ProblemFileError, load_problem, solve_problem

    try:
        problem = load_problem(args.file)
    except ProblemFileError as e:
        return _fail(str(e), 2)
    sol, out = solve_problem(problem)
    ref = problem.rod.reference
    for path, save in ((args.npz, export.save_npz), (args.vtp, export.save_vtp)):
        if path and out["converged"]:  # never write an unconverged state as a result
            save(path, np.asarray(sol.X), float(ref.height), float(ref.width))
    _print(out, args.json)
    if not out["converged"]:
        return _fail(f"not converged: {out['reason']}", 1)
    return 0


def _print(out: dict, as_json: bool) -> None:
    if as_json:
        print(json.dumps(out))
    else:
        for key, val in out.items():
            print(f"{key:>18}: {val}")


def _ring_row(r) -> dict:
    """Plain numbers of a `RingTorsionResult` for tables and summary.json."""
    return {"normalized": r.normalized, "eps1": r.eps1, "eps2": r.eps2, "eps3": r.eps3,
            "epsv": r.epsv, "closure_gap": r.closure_gap, "converged": r.converged,
            "stable": bool(r.solution.min_eigenvalues[0] > 0)}


def _bisect(f, lo, hi, tol=1e-15):
    """Root of a scalar function with a sign change on [lo, hi] (no SciPy at run time)."""
    flo = f(lo)
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        fm = f(mid)
        if (fm > 0) == (flo > 0):
            lo, flo = mid, fm
        else:
            hi = mid
        if hi - lo < tol:
            break
    return 0.5 * (lo + hi)


def _figure9_10_11c(args, summary, progress):
    """Figs. 9, 10 and 11(c): the three branches at five loads, the (kappa(0), load) plane
    with stability, and the convergence of branch II at the highest load."""
    from . import plotting, problems
    from ._constants import HOURGLASS_CONTROL_K
    from ._continuation import continue_load, path_planar_stability
    from ._elliptic import branch_curves
    from ._postprocess import bending_stiffness

    n = 8 if args.fast else 32
    progress(f"Fig. 9: branches I, II, III at five loads (N = {n}, k = {HOURGLASS_CONTROL_K:g}, "
             "end-moment protocol)")
    f9 = problems.fig9_states(n)
    plotting.figure9(f9, path=os.path.join(args.out, "fig9_branches.png"))
    summary["fig9"] = {
        "elements": n, "k": f9["k"], "loads": f9["loads"], "fold": f9["fold"],
        **{br: {"tip": [None if X is None else [float(v) for v in X[-1, 0]] for X in f9[br]["X"]],
                "stable": f9[br]["stable"], "stable_in_plane": f9[br]["stable_in_plane"],
                "touching": f9[br]["touching"], "gap": f9[br]["gap"]} for br in ("I", "II", "III")}}

    progress("Fig. 10: branches in the (kappa(0), load) plane")
    rod = problems.paper_rod(n)
    unit = float(rod.material.mu) * float(rod.reference.area)
    EI = float(bending_stiffness(rod))
    b10 = problems.cantilever_boundary(rod.reference, unit, 90.0)
    one = continue_load(rod, b10, lam_stop=0.05, lam_scale=0.05, ds=0.02, max_points=60 if args.fast else 150)
    rod_c = problems.paper_rod(n, k=HOURGLASS_CONTROL_K)
    curves, marks = [], [(float(one.kappa0[f.index]), f.lam) for f in one.path.folds[:1]]
    # the paper's k last, on top: its stable stretch coincides with the k = 0.1 curve up to
    # the hour-glass limit point, after which its path turns back down (unstable)
    for label, r, lp in ((f"branch I, N = {n}, k = {HOURGLASS_CONTROL_K:g}", rod_c, f9["paths"]["I"]),
                         (f"branches II/III, N = {n}, k = {HOURGLASS_CONTROL_K:g}", rod_c, f9["paths"]["curled"]),
                         (f"branch I, N = {n}, k = 0.001 (paper)", rod, one)):
        if lp is None:
            continue
        counts = path_planar_stability(r, lp)
        curves.append((label, lp.kappa0, lp.lam, lp.stable, counts["unstable_in_plane"] == 0))
    if f9["paths"]["curled"] is not None and f9["fold"] is not None:
        lp = f9["paths"]["curled"]
        marks.append((float(lp.kappa0[lp.path.folds[0].index]), f9["fold"]))
    q_top = 0.05 * unit / EI
    el = branch_curves(q_top, 90.0)  # closed form (elliptic integrals)
    scale = EI / unit  # q -> P/(mu* A)
    elas = [("elastica I", el["I"]["kappa0"], el["I"]["q"] * scale)]
    elas += [("elastica curled", c["kappa0"], c["q"] * scale) for c in el["curled"]]
    for c in el["curled"]:
        marks += [(f["kappa0"], f["q"] * scale) for f in c["folds"]]
    plotting.figure10(curves, elas, marks, path=os.path.join(args.out, "fig10_branches.png"))
    summary["fig10"] = {
        "elements": n,
        "branch_one_limit_paper_k": one.limit_points[:1],
        "curled_fold_cosserat": f9["fold"],
        "curled_fold_elastica": [f["q"] * scale for c in el["curled"] for f in c["folds"]],
    }

    progress("Fig. 11(c): branch II at the highest load against N")
    # --fast: N = 8 alone -- at N = 4 the end-moment protocol does not reach branch II (the
    # row was "not reached" after 16 s of its own continuation programs), and N = 16 from
    # the N = 8 state needs the protocol too
    n11c = (8,) if args.fast else (8, 16, 32, 64)
    rows = problems.fig11c_table(n11c, 0.05, reference_n=n)
    plotting.figure11c(rows, path=os.path.join(args.out, "fig11c_branch2.png"))
    summary["fig11c"] = rows


def _figure_vibration(args, summary, progress):
    """Our addition: the convergence of the cantilever's bending frequencies in N."""
    from . import motion, plotting

    progress("Vibration: cantilever bending frequencies against Bernoulli-Euler, L0/H = 100")
    rows = []
    for n in ((4, 8) if args.fast else (4, 8, 16, 32)):
        rows.append({"elements": n, **motion.vibration(n, 100.0, support="cantilever", modes=4)})
    plotting.figure_vibration(rows, path=os.path.join(args.out, "vibration_convergence.png"))
    summary["vibration"] = rows


def _figure_fitting(args, summary, progress):
    """Our addition: a coarse rod's constants fitted to a fine one's tips by gradient descent."""
    from . import calibration, plotting

    progress("Fitting: N = 4 constants k1, k2 fitted to N = 8 tips (gradient descent, LBFGS)")
    coarse = calibration.calibrate_coarse(4, 8, loads=(2e-4, 6e-4), held_out=4e-4, steps=8)
    plotting.figure_fitting(coarse, path=os.path.join(args.out, "fitting.png"))
    e = coarse.extra
    summary["fitting"] = {k: e[k] for k in ("n_coarse", "n_fine", "loads", "held_out", "error_before",
                                            "error_after", "held_out_error_before", "held_out_error_after")}
    summary["fitting"]["converged"] = coarse.converged


def _figure3_7(args, summary, progress):
    """Fig. 3: closed-form uniaxial stress (87)-(88) and the one-element model by Newton;
    Fig. 7: N = 10 uniaxial tension and compression, and the singular k = 0 state."""
    import numpy as np

    from . import plotting, problems
    from ._material import MooneyRivlin

    progress("Fig. 3: uniaxial stress")
    mat = MooneyRivlin()
    K, mu, E = float(mat.bulk), float(mat.mu), float(mat.young)
    eps3 = np.linspace(-0.3, 0.3, 61)
    l1 = []
    for e3 in eps3:
        l3 = 1 + e3
        f = lambda a: K * (a * a * l3 - 1) + (a * a * l3) ** (-2 / 3) * mu * (a * a - l3 * l3) / 3
        l1.append(_bisect(f, 0.3, 3.0))
    l1 = np.array(l1)
    J = l1**2 * (1 + eps3)
    PA = (K * (J - 1) + 2 / 3 * J ** (-2 / 3) * mu * ((1 + eps3) ** 2 - l1**2)) / (1 + eps3)
    loads = [-0.2, -0.1, 0.1, 0.2, 0.3] if args.fast else [-0.3, -0.2, -0.1, 0.1, 0.2, 0.3]
    m_e3, m_P = [], []
    for p in loads:
        rod, b, sol = problems.uniaxial(1, abs(p), tension=p > 0)
        m_e3.append(float(sol.X[-1, 0, 2]) - 1)
        m_P.append(p)
    plotting.figure3(eps3, PA / E, PA / (l1**2) / E, l1 - 1, m_e3, m_P,
                     path=os.path.join(args.out, "fig3_uniaxial.png"))

    n7 = 8 if args.fast else 10
    progress(f"Fig. 7: uniaxial tension/compression, N = {n7}")
    rod_t, _, sol_t = problems.uniaxial(n7, 0.3, tension=True)
    _, _, sol_c = problems.uniaxial(n7, 0.3, tension=False)
    summary["fig7_tension_stretch"] = float(sol_t.X[-1, 0, 2])
    summary["fig7_compression_stretch"] = float(sol_c.X[-1, 0, 2])
    _, _, sol_0 = problems.uniaxial(n7, 0.3, tension=False, k=0.0)
    # k = 0: the state is not determined (the solver flags the singular tangent; its X is
    # arbitrary along the null modes).  Draw state (b) plus the zero mode that moves d1*.
    # The two zero-energy modes are the eigenvalues nearest 0: in compression, round-off of
    # the large prestress leaves them at ~1e-8 of mu* A, so an absolute threshold fails.
    pair = np.argsort(np.abs(np.asarray(sol_0.min_eigenvalues)))[:2]
    modes = np.asarray(sol_0.null_modes)[pair]
    mode = modes[int(np.argmax(np.abs(modes[:, :, 1, 0]).max(axis=1)))]
    hg = np.asarray(sol_c.X) + 0.3 * mode / np.abs(mode[:, 1, 0]).max()
    plotting.figure7([sol_t.X, sol_c.X, hg],
                     [f"(a) tension, N = {n7}, k = 0.001", f"(b) compression, N = {n7}, k = 0.001",
                      "(c) k = 0: singular tangent (reported); (b) + 0.3 x its hour-glass null mode"],
                     float(rod_t.reference.height), path=os.path.join(args.out, "fig7_uniaxial_n10.png"))
    summary["fig7_k0_reason"] = sol_0.reason
    # counted in tension, where the zero modes are exact (round-off only), as the test does
    _, _, sol_0t = problems.uniaxial(n7, 0.3, tension=True, k=0.0)
    summary["fig7_k0_zero_eigenvalues"] = int(np.sum(np.asarray(sol_0t.zero_modes())))


def _figure8(args, summary, progress):
    """Fig. 8: N = 32 cantilever (--fast: 8), the paper's procedure (Newton from the
    elastica), and the elastica."""
    import numpy as np

    from . import plotting, problems
    from ._elliptic import elastica_exact
    from ._postprocess import bending_stiffness

    n8 = 8 if args.fast else 32
    progress(f"Fig. 8: cantilever vs elastica (N = {n8}, Newton from the elastica)")
    loads8 = [0.001, 0.01, 0.05] if args.fast else [0.001, 0.005, 0.01, 0.02, 0.05]
    states, elas, rows = [], [], []
    for p in loads8:
        res = problems.cantilever(n8, p, 90.0, start="elastica")
        rod = res.rod
        el = elastica_exact(p * 1e10 * 0.01, float(bending_stiffness(rod)), 1.0, 90.0)
        states.append(res.solution.X)
        elas.append((np.asarray(el.x1), np.asarray(el.x3)))
        row = res.to_json()
        row["elastica_tip"] = [float(v) for v in el.tip]
        rows.append(row)
        progress(f"  P/(mu A) = {p:g}: tip {row['tip'][0]:.5f}, {row['tip'][2]:.5f}; "
                 f"stable {row['stable']}")
    plotting.figure8(states, elas, loads8, path=os.path.join(args.out, "fig8_cantilever.png"))
    summary["fig8"] = rows


def _figure4_5(kind):
    """Figs. 4 (ring) and 5 (torsion): element-wise constructions and connected chains."""

    def run(args, summary, progress):
        from . import plotting, problems

        elem_fn, chain_fn = ((problems.ring_element, problems.ring_chain) if kind == "ring"
                             else (problems.torsion_element, problems.torsion_chain))
        Ns = [4, 8, 16] if args.fast else [4, 8, 16, 32, 64]
        Ss = [5.0, 10.0, 100.0]
        chain_Ns = [4, 8] if args.fast else [4, 8, 16, 32]
        fig = 4 if kind == "ring" else 5
        progress(f"Fig. {fig}: {kind}, element-wise and chain")
        table = {}
        for S in Ss:
            table[("element-wise", S)] = [(n, _ring_row(elem_fn(n, S))) for n in Ns]
        for S in ([10.0] if args.fast else Ss):
            table[("chain", S)] = [(n, _ring_row(chain_fn(n, S))) for n in chain_Ns]
        plotting.figure_ring_torsion(table, kind, path=os.path.join(
            args.out, "fig4_ring.png" if kind == "ring" else "fig5_torsion.png"))
        summary[f"fig{fig}"] = {f"{c}, L0/H={S:g}": rows for (c, S), rows in table.items()}

    return run


def _figure12(args, summary, progress):
    """Fig. 12: buckling under a compressive end force, with the elastica."""
    import numpy as np

    from . import plotting, problems
    from ._elliptic import elastica_exact
    from ._postprocess import bending_stiffness

    n12 = 8 if args.fast else 32
    progress(f"Fig. 12: buckling, N = {n12}")
    ratios = [0.9, 1.05, 1.5, 3.0] if args.fast else [0.9, 1.05, 1.2, 1.5, 2.0, 3.0]
    curves, rows12 = [], []
    for r in ratios:
        res = problems.buckling(n12, r)
        X = np.asarray(res.solution.X)
        curves.append((X[:, 0, 2], X[:, 0, 0], "o", f"P/Pcr={r:g} ({res.procedure}, "
                       f"{'stable' if bool(res.solution.stable) else 'unstable'})"))
        rows12.append({"load_ratio": r, **res.to_json()})
        if r > 1:
            EI = float(bending_stiffness(res.rod))
            P = r * problems.euler_load(res.rod)
            el = elastica_exact(P, EI, 1.0, 0.0, kappa0_guess=problems.compressed_elastica_kappa0(P / EI))
            curves.append((np.asarray(el.x3), np.asarray(el.x1), "-", f"elastica {r:g}"))
    plotting.figure_centerlines(curves, title=f"Fig. 12: compressive end force, N = {n12}",
                                path=os.path.join(args.out, "fig12_buckling.png"))
    summary["fig12"] = rows12
    summary["fig12_critical_ratio_n8"] = problems.critical_load_ratio(8, 10.0)


def _figure11(args, summary, progress):
    """Fig. 11 (a, b): convergence in N, and the branch-I limit load per N."""
    from . import plotting, problems

    progress("Fig. 11: convergence in N")
    n11 = (2, 4, 8) if args.fast else (2, 4, 8, 16, 32)
    rows11 = problems.fig11_table(n11, loads=(0.001, 0.01))
    curves = []
    summary["fig11"] = rows11
    for row in rows11:
        for p, st in row["states"].items():
            curves.append(([0.0, st["tip"][2]], [0.0, st["tip"][0]], "o-" if st["stable"] else "x--",
                           f"N={row['elements']}, P/muA={p} ({st['procedure']})"))
    plotting.figure_centerlines(curves, title="Fig. 11: tip positions (lines: clamp to tip)",
                                path=os.path.join(args.out, "fig11_convergence.png"))


# The independent units of `figures`, in the order of their keys in summary.json.  Units
# share no state; each compiles its own programs, so they can run in separate processes.
FIGURE_UNITS = {
    "fig3_7": _figure3_7,
    "fig8": _figure8,
    "fig4": _figure4_5("ring"),
    "fig5": _figure4_5("torsion"),
    "fig12": _figure12,
    "fig11": _figure11,
    "fig9_10_11c": _figure9_10_11c,
    "vibration": _figure_vibration,
    "fitting": _figure_fitting,
}
# The longest unit first; then the units are ordered so that a second worker compiles the
# program most units share (the static solve) early, where the CLI's persistent cache
# passes it on to the other worker, and ends with short units, so that a pool of workers
# that takes the next unit when it is free ends at about the same time.
_UNIT_SCHEDULE = ("fig9_10_11c", "fig3_7", "fitting", "fig8", "fig11", "vibration", "fig4", "fig5", "fig12")


def _run_unit(name, args, t0):
    """Run one figure unit and return its part of summary.json (also in a worker process)."""
    import jax

    _persistent_compilation_cache()  # a worker process starts with JAX's defaults

    def progress(msg):
        # at each new figure of the full run, release the compiled programs of the previous
        # one: thousands of executables in one process exhausted LLVM's code memory (an
        # abort at Fig. 11(c)); --fast keeps them, so figures share their programs
        if msg.startswith("Fig.") and not args.fast:
            jax.clear_caches()
        print(f"[{time.time() - t0:6.1f} s] {msg}", flush=True)

    summary = {}
    start = time.time()
    FIGURE_UNITS[name](args, summary, progress)
    print(f"[{time.time() - t0:6.1f} s]   unit {name} done in {time.time() - start:.1f} s", flush=True)
    return summary


def _figures(args) -> int:
    if args.jobs < 1:
        return _fail(f"--jobs must be an integer >= 1, got {args.jobs}", 2)
    units = list(FIGURE_UNITS) if args.only is None else [u.strip() for u in args.only.split(",") if u.strip()]
    unknown = [u for u in units if u not in FIGURE_UNITS]
    if unknown or not units:
        return _fail(f"--only takes a comma-separated subset of {','.join(FIGURE_UNITS)}, got {args.only!r}", 2)
    os.makedirs(args.out, exist_ok=True)
    t0 = time.time()
    summary = {"density_kg_m3": 7800.0, "note": "density not given by the paper; 7800 used"}
    parts = {}
    if args.jobs == 1:
        for name in units:
            parts[name] = _run_unit(name, args, t0)
    else:
        import concurrent.futures
        import multiprocessing

        # Most of this job is XLA compiling, on about one core per program: worker
        # processes run the units side by side.  "spawn": a forked JAX is unsafe.
        ctx = multiprocessing.get_context("spawn")
        with concurrent.futures.ProcessPoolExecutor(min(args.jobs, len(units)), mp_context=ctx) as pool:
            # a unit missing from the schedule still runs (last)
            order = sorted(units, key=lambda u: _UNIT_SCHEDULE.index(u) if u in _UNIT_SCHEDULE else len(FIGURE_UNITS))
            futures = {name: pool.submit(_run_unit, name, args, t0) for name in order}
            for name, fut in futures.items():
                parts[name] = fut.result()
    for name in FIGURE_UNITS:
        summary.update(parts.get(name, {}))

    with open(os.path.join(args.out, "summary.json"), "w") as fh:
        json.dump(summary, fh, indent=2)
    print(f"[{time.time() - t0:6.1f} s] wrote the figures and summary.json to {args.out}", flush=True)
    return 0


def _usable_cores() -> int:
    """Cores this process may run on (the affinity mask where the OS has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # macOS, Windows
        return os.cpu_count() or 1


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="cosserat-jax", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)

    c = sub.add_parser("cantilever", help="cantilever under an end force (Section 10)")
    c.add_argument("--elements", type=int, default=32)
    c.add_argument("--load", type=float, required=True, help="P / (mu* A)")
    c.add_argument("--angle", type=float, default=90.0, help="force angle alpha [deg]")
    c.add_argument("--slenderness", type=float, default=10.0, help="L0 / H")
    c.add_argument("--k", type=float, default=0.001, help="hour-glass constant (121)")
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
        r.add_argument("--k", type=float, default=0.001)
        r.add_argument("--json", action="store_true")
        r.set_defaults(func=_ring_torsion)

    se = sub.add_parser("sensitivity", help="derivatives of tip and kappa(0) (implicit adjoint)")
    se.add_argument("--elements", type=int, default=8)
    se.add_argument("--load", type=float, required=True, help="P / (mu* A)")
    se.add_argument("--angle", type=float, default=90.0)
    se.add_argument("--slenderness", type=float, default=10.0)
    se.add_argument("--k", type=float, default=0.001)
    se.add_argument("--wrt", default="load,k,k1,k3,mu,nu,height",
                    help="comma-separated subset of load,k,k1,k3,mu,nu,height")
    se.add_argument("--json", action="store_true")
    se.set_defaults(func=_sensitivity)

    bk = sub.add_parser("buckling", help="compressive end force (Fig. 12)")
    bk.add_argument("--elements", type=int, default=32)
    bk.add_argument("--load-ratio", type=float, required=True, help="P / Pcr, Pcr of (164)")
    bk.add_argument("--slenderness", type=float, default=10.0)
    bk.add_argument("--k", type=float, default=0.001)
    bk.add_argument("--json", action="store_true")
    bk.set_defaults(func=_buckling)

    sw = sub.add_parser("sweep", help="equilibria at many loads on one branch (continuation)")
    sw.add_argument("--loads", required=True, help="START:STOP:COUNT of P / (mu* A)")
    sw.add_argument("--angle", type=float, default=90.0)
    sw.add_argument("--elements", type=int, default=32)
    sw.add_argument("--branch", choices=["I", "II", "III"], default="I")
    sw.add_argument("--slenderness", type=float, default=10.0)
    sw.add_argument("--k", type=float, default=0.001)
    sw.add_argument("--json", action="store_true")
    sw.set_defaults(func=_sweep)

    vb = sub.add_parser("vibrate", help="natural frequencies and mode kinds (eigen-analysis)")
    vb.add_argument("--elements", type=int, default=32)
    vb.add_argument("--slenderness", type=float, default=10.0, help="L0 / H")
    vb.add_argument("--support", choices=["cantilever", "free"], default="cantilever")
    vb.add_argument("--inertia", choices=["paper", "integrated", "diagonal"], default="paper")
    vb.add_argument("--modes", type=int, default=6, help="number of elastic modes reported")
    vb.add_argument("--k", type=float, default=0.001)
    vb.add_argument("--density", type=float, default=7800.0, help="rho_0* [kg/m^3]")
    vb.add_argument("--json", action="store_true")
    vb.set_defaults(func=_vibrate)

    rl = sub.add_parser("release", help="cantilever released from a static deflection")
    rl.add_argument("--elements", type=int, default=32)
    rl.add_argument("--load", type=float, required=True, help="P / (mu* A) of the deflection")
    rl.add_argument("--periods", type=float, default=5.0, help="duration in first-mode periods")
    rl.add_argument("--slenderness", type=float, default=10.0)
    rl.add_argument("--inertia", choices=["paper", "integrated", "diagonal"], default="paper")
    rl.add_argument("--k", type=float, default=0.001)
    rl.add_argument("--density", type=float, default=7800.0, help="rho_0* [kg/m^3]")
    rl.add_argument("--rtol", type=float, default=1e-8, help="Tsit5 relative tolerance")
    rl.add_argument("--atol", type=float, default=1e-12, help="Tsit5 absolute tolerance (SI)")
    rl.add_argument("--samples-per-period", type=int, default=100)
    rl.add_argument("--progress", action="store_true", help="diffrax's progress meter")
    rl.add_argument("--json", action="store_true")
    rl.set_defaults(func=_release)

    so = sub.add_parser("solve", help="solve a JSON problem file (README: problem files)")
    so.add_argument("file", help="path of the JSON problem file")
    so.add_argument("--json", action="store_true")
    so.add_argument("--npz", metavar="PATH", help="also write the deformed shape (.npz, see cosserat_jax.export)")
    so.add_argument("--vtp", metavar="PATH", help="also write it as VTK PolyData for ParaView (.vtp)")
    so.set_defaults(func=_solve)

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


def _persistent_compilation_cache() -> None:
    """Keep XLA's compiled programs between CLI runs in ``$XDG_CACHE_HOME/cosserat-jax/xla``
    (default ``~/.cache``): each command is a new process, and much of its time is
    compilation (see the README's figure timings).  The key is the program and the JAX/XLA
    version, so results do not depend on it.  Left alone when the user configured JAX's
    cache (``JAX_COMPILATION_CACHE_DIR``); ``COSSERAT_JAX_NO_CACHE=1`` turns it off."""
    if os.environ.get("JAX_COMPILATION_CACHE_DIR") or os.environ.get("COSSERAT_JAX_NO_CACHE") == "1":
        return
    import jax

    if jax.config.jax_compilation_cache_dir:
        return
    root = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    jax.config.update("jax_compilation_cache_dir", os.path.join(root, "cosserat-jax", "xla"))
    # every program, down to the small eager operations: some 750 of them, compiled in
    # ~18 ms each, are 10 s of a `figures --fast` run (warm cache: 44 s instead of 52 s)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)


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
    _persistent_compilation_cache()
    try:
        return args.func(args)
    except ValueError as exc:
        return _fail(str(exc), 2)


if __name__ == "__main__":
    sys.exit(main())
