"""The units of ``cosserat-jax figures``: each draws its figures and fills its part of
``summary.json``.

A unit is ``unit(options, summary, progress)``: `FigureOptions` says where to write and
whether to run the fast (coarse) variant, `summary` is the dict the unit adds its numbers
to, and `progress` reports (`Progress`).  Units share no state and compile their own
programs, so the runner may run them in separate processes.
"""

import dataclasses
import os

import numpy as np

from .. import paper
from .._continuation import continue_load
from .._elastica import branch_curves, elastica_exact
from .._model.material import MooneyRivlin
from .._model.paper_values import DEFAULT_DENSITY, HOURGLASS_CONTROL_K, PAPER_K, PAPER_LENGTH, PAPER_SLENDERNESS
from .._postprocess import bending_stiffness
from .._solver.arclength import PseudoArclength
from .._stability import path_planar_stability


@dataclasses.dataclass(frozen=True)
class FigureOptions:
    """Options of a figures run: the output folder and the fast (coarse) variant."""

    out: str
    fast: bool = False


def _path(options: FigureOptions, name: str) -> str:
    return os.path.join(options.out, name)


def _plotting():
    """The drawing module, imported by the units that draw (matplotlib is loaded only for a
    figures run, not by importing the runner), on the Agg backend: files, no window."""
    from . import plotting

    plotting.use_file_backend()

    return plotting


def _ring_row(r) -> dict:
    """Plain numbers of a `RingTorsionResult` for tables and summary.json."""
    return {"normalized": r.normalized, "eps1": r.eps1, "eps2": r.eps2, "eps3": r.eps3,
            "epsv": r.epsv, "closure_gap": r.closure_gap, "converged": r.converged,
            "stable": bool(r.solution.min_eigenvalues[0] > 0)}


def figure9_10_11c(options: FigureOptions, summary: dict, progress) -> None:
    """Figs. 9, 10 and 11(c): the three branches at five loads, the (kappa(0), load) plane
    with stability, and the convergence of branch II at the highest load."""
    plotting = _plotting()
    n = 8 if options.fast else 32
    progress.figure(f"Fig. 9: branches I, II, III at five loads (N = {n}, k = {HOURGLASS_CONTROL_K:g}, "
                    "end-moment protocol)")
    f9 = paper.fig9_states(n)
    plotting.figure9(f9, path=_path(options, "fig9_branches.png"))
    summary["fig9"] = {
        "elements": n, "k": f9["k"], "loads": f9["loads"], "fold": f9["fold"],
        **{br: {"tip": [None if X is None else [float(v) for v in X[-1, 0]] for X in f9[br]["X"]],
                "stable": f9[br]["stable"], "stable_in_plane": f9[br]["stable_in_plane"],
                "touching": f9[br]["touching"], "gap": f9[br]["gap"],
                "in_contact": [None if c is None else {k: v for k, v in c.items() if k != "X"} | {
                    "tip": [float(v) for v in c["X"][-1, 0]]} for c in f9[br]["contact"]]}
            for br in ("I", "II", "III")}}

    progress.figure("Fig. 10: branches in the (kappa(0), load) plane")
    rod = paper.paper_rod(n)
    unit = paper.load_unit(rod)
    EI = float(bending_stiffness(rod))
    b10 = paper.cantilever_boundary(rod.reference, unit, 90.0)
    one = continue_load(rod, b10, lam_stop=0.05, lam_scale=0.05,
                        solver=PseudoArclength(ds=0.02, ds_max=0.1, max_points=60 if options.fast else 150))
    rod_c = paper.paper_rod(n, k=HOURGLASS_CONTROL_K)
    curves, marks = [], [(float(one.kappa0[f.index]), f.lam) for f in one.path.folds[:1]]
    # the paper's k last, on top: its stable stretch coincides with the k = 0.1 curve up to
    # the hour-glass limit point, after which its path turns back down (unstable)
    for label, r, lp in ((f"branch I, N = {n}, k = {HOURGLASS_CONTROL_K:g}", rod_c, f9["paths"]["I"]),
                         (f"branches II/III, N = {n}, k = {HOURGLASS_CONTROL_K:g}", rod_c, f9["paths"]["curled"]),
                         (f"branch I, N = {n}, k = {PAPER_K:g} (paper)", rod, one)):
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
    plotting.figure10(curves, elas, marks, path=_path(options, "fig10_branches.png"))
    summary["fig10"] = {
        "elements": n,
        "branch_one_limit_paper_k": one.limit_points[:1],
        "curled_fold_cosserat": f9["fold"],
        "curled_fold_elastica": [f["q"] * scale for c in el["curled"] for f in c["folds"]],
    }

    progress.figure("Fig. 11(c): branch II at the highest load against N")
    # --fast: N = 8 alone -- at N = 4 the end-moment protocol does not reach branch II, and
    # N = 16 from the N = 8 state needs the protocol too
    n11c = (8,) if options.fast else (8, 16, 32, 64)
    rows = paper.fig11c_table(n11c, 0.05, reference_n=n)
    plotting.figure11c(rows, path=_path(options, "fig11c_branch2.png"))
    summary["fig11c"] = rows


def figure_vibration(options: FigureOptions, summary: dict, progress) -> None:
    """Our addition: the convergence of the cantilever's bending frequencies in N."""
    plotting = _plotting()
    progress.note("Vibration: cantilever bending frequencies against Bernoulli-Euler, L0/H = 100")
    rows = []
    for n in ((4, 8) if options.fast else (4, 8, 16, 32)):
        rows.append({"elements": n, **paper.vibration(n, 100.0, support="cantilever", modes=4)})
    plotting.figure_vibration(rows, path=_path(options, "vibration_convergence.png"))
    summary["vibration"] = rows


def figure_fitting(options: FigureOptions, summary: dict, progress) -> None:
    """Our addition: a coarse rod's constants fitted to a fine one's tips by gradient descent."""
    plotting = _plotting()
    progress.note("Fitting: N = 4 constants k1, k2 fitted to N = 8 tips (gradient descent, LBFGS)")
    coarse = paper.calibrate_coarse(4, 8, loads=(2e-4, 6e-4), held_out=4e-4, steps=8)
    plotting.figure_fitting(coarse, path=_path(options, "fitting.png"))
    e = coarse.extra
    summary["fitting"] = {k: e[k] for k in ("n_coarse", "n_fine", "loads", "held_out", "error_before",
                                            "error_after", "held_out_error_before", "held_out_error_after")}
    summary["fitting"]["converged"] = coarse.converged


def figure3_7(options: FigureOptions, summary: dict, progress) -> None:
    """Fig. 3: closed-form uniaxial stress (87)-(88) and the one-element model by Newton;
    Fig. 7: N = 10 uniaxial tension and compression, and the singular k = 0 state."""
    plotting = _plotting()
    progress.figure("Fig. 3: uniaxial stress")
    mat = MooneyRivlin()
    E = float(mat.young)
    eps3 = np.linspace(-0.3, 0.3, 61)
    closed = paper.uniaxial_stress(eps3, mat)
    loads = [-0.2, -0.1, 0.1, 0.2, 0.3] if options.fast else [-0.3, -0.2, -0.1, 0.1, 0.2, 0.3]
    m_e3, m_P = [], []
    for p in loads:
        rod, b, sol = paper.uniaxial(1, abs(p), tension=p > 0)
        m_e3.append(float(sol.X[-1, 0, 2]) - 1)
        m_P.append(p)
    plotting.figure3(eps3, closed["P_over_A"] / E, closed["T33"] / E, closed["eps1"], m_e3, m_P,
                     path=_path(options, "fig3_uniaxial.png"))

    n7 = 8 if options.fast else 10
    progress.figure(f"Fig. 7: uniaxial tension/compression, N = {n7}")
    rod_t, _, sol_t = paper.uniaxial(n7, 0.3, tension=True)
    _, _, sol_c = paper.uniaxial(n7, 0.3, tension=False)
    summary["fig7_tension_stretch"] = float(sol_t.X[-1, 0, 2])
    summary["fig7_compression_stretch"] = float(sol_c.X[-1, 0, 2])
    _, _, sol_0 = paper.uniaxial(n7, 0.3, tension=False, k=0.0)
    # k = 0: the state is not determined (the solver flags the singular tangent; its X is
    # arbitrary along the null modes).  Draw state (b) plus the zero mode that moves d1*.
    # The two zero-energy modes are the eigenvalues nearest 0: in compression, round-off of
    # the large prestress leaves them far above machine precision relative to mu* A, so an
    # absolute threshold fails.
    pair = np.argsort(np.abs(np.asarray(sol_0.min_eigenvalues)))[:2]
    modes = np.asarray(sol_0.null_modes)[pair]
    mode = modes[int(np.argmax(np.abs(modes[:, :, 1, 0]).max(axis=1)))]
    hg = np.asarray(sol_c.X) + 0.3 * mode / np.abs(mode[:, 1, 0]).max()
    plotting.figure7([sol_t.X, sol_c.X, hg],
                     [f"(a) tension, N = {n7}, k = {PAPER_K:g}", f"(b) compression, N = {n7}, k = {PAPER_K:g}",
                      "(c) k = 0: singular tangent (reported); (b) + 0.3 x its hour-glass null mode"],
                     float(rod_t.reference.height), path=_path(options, "fig7_uniaxial_n10.png"))
    summary["fig7_k0_reason"] = sol_0.reason
    # counted in tension, where the zero modes are exact (round-off only), as the test does
    _, _, sol_0t = paper.uniaxial(n7, 0.3, tension=True, k=0.0)
    summary["fig7_k0_zero_eigenvalues"] = int(np.sum(np.asarray(sol_0t.zero_modes())))


def figure8(options: FigureOptions, summary: dict, progress) -> None:
    """Fig. 8: N = 32 cantilever (--fast: 8), the paper's procedure (Newton from the
    elastica), and the elastica."""
    plotting = _plotting()
    n8 = 8 if options.fast else 32
    progress.figure(f"Fig. 8: cantilever vs elastica (N = {n8}, Newton from the elastica)")
    loads8 = [0.001, 0.01, 0.05] if options.fast else [0.001, 0.005, 0.01, 0.02, 0.05]
    states, elas, rows = [], [], []
    for p in loads8:
        res = paper.cantilever(n8, p, 90.0, start="elastica")
        rod = res.rod
        el = elastica_exact(paper.load_unit(rod, p), float(bending_stiffness(rod)), PAPER_LENGTH, 90.0)
        states.append(res.solution.X)
        elas.append((np.asarray(el.x1), np.asarray(el.x3)))
        row = res.to_json()
        row["elastica_tip"] = [float(v) for v in el.tip]
        rows.append(row)
        progress.note(f"  P/(mu A) = {p:g}: tip {row['tip'][0]:.5f}, {row['tip'][2]:.5f}; "
                      f"stable {row['stable']}")
    plotting.figure8(states, elas, loads8, path=_path(options, "fig8_cantilever.png"))
    summary["fig8"] = rows


def _figure4_5(kind):
    """Figs. 4 (ring) and 5 (torsion): element-wise constructions and connected chains."""

    def run(options: FigureOptions, summary: dict, progress) -> None:
        plotting = _plotting()
        elem_fn, chain_fn = ((paper.ring_element, paper.ring_chain) if kind == "ring"
                             else (paper.torsion_element, paper.torsion_chain))
        Ns = [4, 8, 16] if options.fast else [4, 8, 16, 32, 64]
        Ss = [5.0, 10.0, 100.0]
        chain_Ns = [4, 8] if options.fast else [4, 8, 16, 32]
        fig = 4 if kind == "ring" else 5
        progress.figure(f"Fig. {fig}: {kind}, element-wise and chain")
        table = {}
        for S in Ss:
            table[("element-wise", S)] = [(n, _ring_row(elem_fn(n, S))) for n in Ns]
        for S in ([PAPER_SLENDERNESS] if options.fast else Ss):
            table[("chain", S)] = [(n, _ring_row(chain_fn(n, S))) for n in chain_Ns]
        plotting.figure_ring_torsion(table, kind, path=_path(
            options, "fig4_ring.png" if kind == "ring" else "fig5_torsion.png"))
        summary[f"fig{fig}"] = {f"{c}, L0/H={S:g}": rows for (c, S), rows in table.items()}

    run.__doc__ = f"Fig. {4 if kind == 'ring' else 5}: {kind}, element-wise constructions and connected chains."
    return run


figure4 = _figure4_5("ring")
figure5 = _figure4_5("torsion")


def figure12(options: FigureOptions, summary: dict, progress) -> None:
    """Fig. 12: buckling under a compressive end force, with the elastica."""
    plotting = _plotting()
    n12 = 8 if options.fast else 32
    progress.figure(f"Fig. 12: buckling, N = {n12}")
    ratios = [0.9, 1.05, 1.5, 3.0] if options.fast else [0.9, 1.05, 1.2, 1.5, 2.0, 3.0]
    curves, rows12 = [], []
    for r in ratios:
        res = paper.buckling(n12, r)
        X = np.asarray(res.solution.X)
        curves.append((X[:, 0, 2], X[:, 0, 0], "o", f"P/Pcr={r:g} ({res.procedure}, "
                       f"{'stable' if bool(res.solution.stable) else 'unstable'})"))
        rows12.append({"load_ratio": r, **res.to_json()})
        if r > 1:
            EI = float(bending_stiffness(res.rod))
            P = r * paper.euler_load(res.rod)
            el = elastica_exact(P, EI, PAPER_LENGTH, 0.0, kappa0_guess=paper.compressed_elastica_kappa0(P / EI))
            curves.append((np.asarray(el.x3), np.asarray(el.x1), "-", f"elastica {r:g}"))
    plotting.figure_centerlines(curves, title=f"Fig. 12: compressive end force, N = {n12}",
                                path=_path(options, "fig12_buckling.png"))
    summary["fig12"] = rows12
    summary["fig12_critical_ratio_n8"] = paper.critical_load_ratio(8, PAPER_SLENDERNESS)


def figure11(options: FigureOptions, summary: dict, progress) -> None:
    """Fig. 11 (a, b): convergence in N, and the branch-I limit load per N."""
    plotting = _plotting()
    progress.figure("Fig. 11: convergence in N")
    n11 = (2, 4, 8) if options.fast else (2, 4, 8, 16, 32)
    rows11 = paper.fig11_table(n11, loads=(0.001, 0.01))
    curves = []
    summary["fig11"] = rows11
    for row in rows11:
        for p, st in row["states"].items():
            curves.append(([0.0, st["tip"][2]], [0.0, st["tip"][0]], "o-" if st["stable"] else "x--",
                           f"N={row['elements']}, P/muA={p} ({st['procedure']})"))
    plotting.figure_centerlines(curves, title="Fig. 11: tip positions (lines: clamp to tip)",
                                path=_path(options, "fig11_convergence.png"))


FIGURE_UNITS = {
    "fig3_7": figure3_7,
    "fig8": figure8,
    "fig4": figure4,
    "fig5": figure5,
    "fig12": figure12,
    "fig11": figure11,
    "fig9_10_11c": figure9_10_11c,
    "vibration": figure_vibration,
    "fitting": figure_fitting,
}
"""The independent units of `cosserat-jax figures` (name -> ``unit(options, summary, progress)``), in the order of their keys in summary.json."""

SUMMARY_HEADER = {"density_kg_m3": DEFAULT_DENSITY, "note": "density not given by the paper; 7800 used"}
