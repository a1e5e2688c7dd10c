"""Matplotlib figures of the paper's results (a leaf module: the core never imports it).

Importing it leaves matplotlib's backend alone, so a notebook keeps its inline plots; the
figure units (`cosserat-jax figures`) draw with Agg (`use_file_backend`)."""

import matplotlib.pyplot as plt
import numpy as np


def use_file_backend() -> None:
    """Draw with matplotlib's Agg backend: files only, no window (the figure units call it)."""
    plt.switch_backend("agg")


def _save(fig, path):
    """Lay out, write to ``path`` (if given) and release the figure."""
    fig.tight_layout()
    if path:
        fig.savefig(path, dpi=120)
    plt.close(fig)


def figure3(eps3, stress_engineering, stress_cauchy, eps1, model_eps3=None, model_P=None, path=None):
    """Fig. 3: uniaxial stress -- (a) normalized stresses, (b) lateral strain vs ``eps3``."""
    fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.6))
    a.plot(eps3, stress_cauchy, label=r"$T^*_{33}/E^*$ (87, 88)")
    a.plot(eps3, stress_engineering, label=r"$P/E^*A$ (87)")
    if model_eps3 is not None:
        a.plot(model_eps3, model_P, "o", mfc="none", label="one element, Newton")
    a.set_xlabel(r"$\varepsilon_3$")
    a.set_ylabel("normalized stress")
    a.legend()
    b.plot(eps3, eps1)
    b.set_xlabel(r"$\varepsilon_3$")
    b.set_ylabel(r"$\varepsilon_1$")
    _save(fig, path)


def figure8(states, elasticas, loads, path=None):
    """Fig. 8: cantilever centrelines (Cosserat points, dots) and the elastica (lines)."""
    fig, ax = plt.subplots(figsize=(5, 5))
    for X, el, p in zip(states, elasticas, loads):
        X = np.asarray(X)
        (line,) = ax.plot(el[1], el[0], "-", lw=1)
        ax.plot(X[:, 0, 2], X[:, 0, 0], "o", ms=3, color=line.get_color(), label=f"{p:g}")
    ax.set_title(f"Fig. 8: N = {len(np.asarray(states[0])) - 1} (dots), elastica (lines)", fontsize=9)
    ax.set_xlabel(r"$x_3 / L_0$")
    ax.set_ylabel(r"$x_1 / L_0$")
    ax.set_aspect("equal")
    ax.legend(title=r"$P/\mu^* A$", fontsize=8)
    _save(fig, path)


def figure_ring_torsion(table, kind, path=None):
    """Figs. 4/5: normalized moment (torque) and strains against N for several ``L0/H``.

    `table` maps ``(construction, S)`` to lists of (N, result dict); element-wise solid,
    chain dashed.
    """
    keys = ["normalized", "eps1", "eps3", "epsv"] if kind == "torsion" else [
        "normalized", "eps1", "eps2", "eps3", "epsv"]
    fig, axes = plt.subplots(1, len(keys), figsize=(3.2 * len(keys), 3.2))
    label = r"$\bar T$" if kind == "torsion" else r"$\bar M$"
    for (construction, S), rows in sorted(table.items()):
        Ns = [n for n, _ in rows]
        style = "-o" if construction == "element-wise" else "--s"
        for ax, key in zip(axes, keys):
            ax.plot(Ns, [r[key] for _, r in rows], style, ms=3,
                    label=f"{construction}, $L_0/H$={S:g}")
    for ax, key in zip(axes, keys):
        ax.set_xscale("log", base=2)
        ax.set_xlabel("N")
        ax.set_title(label if key == "normalized" else key)
    axes[0].legend(fontsize=6)
    _save(fig, path)


def figure7(states, titles, H, path=None):
    """Fig. 7: each element drawn as its deformed quadrilateral ``d0* +- (H/2) d1*``."""
    fig, axes = plt.subplots(len(states), 1, figsize=(7, 1.6 * len(states)))
    for ax, X, title in zip(np.atleast_1d(axes), states, titles):
        X = np.asarray(X)
        top = X[:, 0] + 0.5 * H * X[:, 1]
        bot = X[:, 0] - 0.5 * H * X[:, 1]
        for i in range(X.shape[0] - 1):
            quad = np.array([bot[i], bot[i + 1], top[i + 1], top[i], bot[i]])
            ax.plot(quad[:, 2], quad[:, 0], "k-", lw=0.8)
        ax.set_aspect("equal")
        ax.set_title(title, fontsize=8)
        ax.set_xlim(-0.05, 1.5)
    _save(fig, path)


def figure_centerlines(curves, xlabel=r"$x_3/L_0$", ylabel=r"$x_1/L_0$", title=None, path=None):
    """Centrelines: a list of ``(x3, x1, style, label)``."""
    fig, ax = plt.subplots(figsize=(5, 5))
    for x3, x1, style, label in curves:
        ax.plot(x3, x1, style, ms=3, lw=1, label=label)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_aspect("equal")
    if title:
        ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7)
    _save(fig, path)


def _split_runs(flags):
    """Index runs of equal consecutive flags: [(start, stop, flag), ...] (stop inclusive+1)."""
    runs, start = [], 0
    for i in range(1, len(flags) + 1):
        if i == len(flags) or flags[i] != flags[start]:
            runs.append((start, min(i + 1, len(flags)), flags[start]))
            start = i
    return runs


_STYLES = {"stable": "-", "in-plane": "-.", "unstable": "--"}


def _stability_kind(stable, stable_in_plane=None):
    """Per point: "stable" (3-D), "in-plane" (stable only in the plane), "unstable"."""
    stable = np.asarray(stable, bool)
    inp = stable if stable_in_plane is None else np.asarray(stable_in_plane, bool)
    return ["stable" if s else ("in-plane" if i else "unstable") for s, i in zip(stable, inp)]


def figure10(curves, elastica_curves, limit_points, path=None):
    """Fig. 10: load ``P/(mu* A)`` against the clamp curvature ``kappa(0)`` [1/m].

    Arguments:
        curves: ``[(label, kappa0 (n,), load (n,), stable (n,) bool[, stable_in_plane (n,)]),
            ...]`` of the Cosserat paths: solid where stable, dash-dotted where stable only
            against in-plane perturbations, dashed where unstable.
        elastica_curves: ``[(label, kappa0, load), ...]`` (thin grey lines).
        limit_points: ``[(kappa0, load), ...]`` marked with crosses.
    """
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    for label, k0, lo in elastica_curves:
        ax.plot(k0, lo, "-", color="0.65", lw=1, label=label)
    for label, k0, lo, *flags in curves:
        k0, lo = np.asarray(k0), np.asarray(lo)
        color = None
        for a, b, kind in _split_runs(_stability_kind(*flags)):
            (line,) = ax.plot(k0[a:b], lo[a:b], _STYLES[kind], color=color, lw=1.6,
                              label=label if color is None else None)
            color = line.get_color()
    for k0, lo in limit_points:
        ax.plot([k0], [lo], "kx", ms=8)
    ax.set_xlabel(r"$\kappa(0)$ [1/m]")
    ax.set_ylabel(r"$P/\mu^* A$")
    ax.set_title("Fig. 10: solid stable, dash-dot stable in-plane only,\ndashed unstable, x limit points",
                 fontsize=9)
    ax.legend(fontsize=7)
    _save(fig, path)


def figure9(f9, path=None):
    """Fig. 9: branches I, II, III (Cosserat, markers) and the elastica (lines) at each load;
    where a branch's state passes through itself, its equilibrium with self-contact
    (`paper.in_contact_state`) in its place, the contact-free state dotted.

    Arguments:
        f9: the dict of `problems.fig9_states`.

    Returns:
        the (closed) matplotlib figure.
    """
    loads = f9["loads"]
    fig, axes = plt.subplots(1, len(loads), figsize=(3.0 * len(loads), 3.4), sharey=True)
    colors = {"I": "C0", "II": "C1", "III": "C2"}
    for ax, i, p in zip(np.atleast_1d(axes), range(len(loads)), loads):
        for br in ("I", "II", "III"):
            el = f9["elastica"][br][i]
            if el is not None:
                ax.plot(el[0], el[1], "-", color=colors[br], lw=0.9, alpha=0.6)
            X = f9[br]["X"][i]
            if X is None:
                continue
            kind = _stability_kind([f9[br]["stable"][i]], [f9[br]["stable_in_plane"][i]])[0]
            mark = {"stable": "o", "in-plane": "s", "unstable": "x"}[kind]
            touch = " touches" if f9[br]["touching"][i] else ""
            on = (f9[br].get("contact") or [None] * len(loads))[i]
            if on is not None:  # the contact-free state passes through itself: drawn faint
                ax.plot(np.asarray(X)[:, 0, 2], np.asarray(X)[:, 0, 0], ":", lw=0.8, color=colors[br],
                        label=f"{br} without contact (passes through itself)")
                X, mark = on["X"], "o" if on["stable"] else "x"
                kind = ("stable" if on["stable"] else "unstable") + f", in contact, {on['rod_contact_force']:.3g} N"
                touch = ""
            ax.plot(np.asarray(X)[:, 0, 2], np.asarray(X)[:, 0, 0], mark, ms=3, color=colors[br],
                    label=f"{br} ({kind}{touch})")
        ax.set_title(f"({chr(97 + i)}) $P/\\mu^*A$ = {p:g}", fontsize=9)
        ax.set_xlabel(r"$x_3/L_0$")
        ax.set_aspect("equal")
        ax.legend(fontsize=6, loc="lower left")
    np.atleast_1d(axes)[0].set_ylabel(r"$x_1/L_0$")
    fig.suptitle(f"Fig. 9: three branches, N = {f9['elements']}, k = {f9['k']:g} "
                 "(markers Cosserat: o stable, s in-plane only, x unstable; lines elastica)", fontsize=9)
    _save(fig, path)
    return fig


def figure11c(rows, path=None):
    """Fig. 11(c): the branch-II tip at the highest load against N (`problems.fig11c_table`)."""
    fig, ax = plt.subplots(figsize=(5, 3.6))
    n = [r["elements"] for r in rows]
    for j, (name, c) in enumerate((("x1", 0), ("x3", 2))):
        ax.plot(n, [r["tip"][c] for r in rows], "o-", color=f"C{j}", label=f"tip {name}/L0")
    for r in rows:
        if not r["converged"]:
            ax.plot([r["elements"]] * 2, [r["tip"][0], r["tip"][2]], "rx", ms=9)
    ax.set_xscale("log", base=2)
    ax.set_xlabel("N")
    ax.set_ylabel("tip coordinate / L0")
    ax.set_title("Fig. 11(c): branch II at the highest load (x: not converged)", fontsize=9)
    ax.legend(fontsize=8)
    _save(fig, path)


def plot_rod_3d(X, height, width, *, ax=None, frames=True, sections=True, color="C0", label=None,
                path=None):
    """Draw a deformed rod in 3-D: its centroid line, the section quadrilaterals and (with
    `frames`) the section vectors ``d1*`` (red) and ``d2*`` (blue) at every node.

    Arguments:
        X: nodal directors (N+1, 3, 3).
        height, width: ``H``, ``W`` [m]; the arrows are ``H/2 d1*`` and ``W/2 d2*`` long.
        ax: a matplotlib 3-D axes to draw into (default: a new figure).
        path: save the figure there (and close it) when given.

    Returns:
        the axes.
    """
    from ..io._export import section_corners

    X = np.asarray(X, float)
    own = ax is None
    if own:
        fig = plt.figure(figsize=(6, 6))
        ax = fig.add_subplot(projection="3d")
    c = X[:, 0]
    ax.plot(c[:, 0], c[:, 1], c[:, 2], "-", color=color, label=label)
    if sections:
        corners = section_corners(X, height, width)
        loops = np.concatenate([corners, corners[:, :1]], axis=1)
        for q in loops:
            ax.plot(q[:, 0], q[:, 1], q[:, 2], "-", color=color, lw=0.6, alpha=0.7)
    if frames:
        for j, (col, size) in enumerate((("r", height), ("b", width)), start=1):
            d = X[:, j] * float(size) / 2
            ax.quiver(c[:, 0], c[:, 1], c[:, 2], d[:, 0], d[:, 1], d[:, 2], color=col, lw=0.8)
    lo, hi = c.min(axis=0), c.max(axis=0)
    mid, span = 0.5 * (lo + hi), max(float(np.max(hi - lo)), float(height), float(width))
    ax.set_xlim(mid[0] - span / 2, mid[0] + span / 2)
    ax.set_ylim(mid[1] - span / 2, mid[1] + span / 2)
    ax.set_zlim(mid[2] - span / 2, mid[2] + span / 2)
    ax.set_xlabel("$x_1$ [m]")
    ax.set_ylabel("$x_2$ [m]")
    ax.set_zlabel("$x_3$ [m]")
    if own and path:
        ax.figure.savefig(path, dpi=120)
        plt.close(ax.figure)
    return ax


def figure_vibration(rows, path=None):
    """Vibration convergence: the cantilever's lowest bending frequencies over the
    Bernoulli-Euler values against N (``rows``: ``{"elements", "ratio_to_bernoulli_euler",
    "mode_kinds"}`` per N, from `motion.vibration`)."""
    fig, ax = plt.subplots(figsize=(5, 3.6))
    n = [r["elements"] for r in rows]
    first = None
    for order in (1, 2):
        errs = []
        for r in rows:
            ratios = [q for q, kind in zip(r["ratio_to_bernoulli_euler"], r["mode_kinds"]) if kind == "bending-1"]
            errs.append(abs(ratios[order - 1] - 1) if len(ratios) >= order else np.nan)
        ax.loglog(n, errs, "o-", label=f"bending mode {order}")
        first = errs[0] if first is None else first
    ref = np.asarray(n, float)
    ax.loglog(ref, first * (ref[0] / ref) ** 2, "k:", lw=0.8, label="N^-2 (from mode 1)")
    ax.set_xscale("log", base=2)
    ax.set_xlabel("N")
    ax.set_ylabel("|f / f_Bernoulli-Euler - 1|")
    ax.set_title("Vibration: cantilever, L0/H = 100, paper inertia (134)", fontsize=9)
    ax.legend(fontsize=8)
    _save(fig, path)


def figure_fitting(coarse, path=None):
    """Fitting example: the N = 4 rod's tip error against the N = 8 rod's tips before and
    after fitting its constants by gradient descent (`calibration.calibrate_coarse`), the
    held-out load included, and the loss history."""
    e = coarse.extra
    loads = np.append(e["loads"], e["held_out"])
    order = np.argsort(loads)
    fine, before, after = (np.asarray(e[k]) for k in ("fine_tips", "coarse_tips_before", "coarse_tips_after"))
    scale = np.linalg.norm(fine, axis=-1)
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(9, 3.6))
    for j, name in enumerate(("e1", "e2")):
        for tips, style, when in ((before, "o--", "paper's k"), (after, "s-", "fitted k")):
            err = np.linalg.norm(tips[j] - fine[j], axis=-1) / scale[j]
            ax.semilogy(loads[order], err[order], style, color=f"C{j}", label=f"force along {name}, {when}")
    ax.axvline(e["held_out"], color="0.7", lw=0.8)
    ax.set_xlabel("P / (mu* A)")
    ax.set_ylabel(f"|tip(N = {e['n_coarse']}) - tip(N = {e['n_fine']})| / |tip|")
    ax.legend(fontsize=7)
    ax.set_title("(a) tip error; grey: held-out load", fontsize=9)
    bx.semilogy(coarse.loss_history, "o-")
    bx.set_xlabel("iteration")
    bx.set_ylabel("loss")
    bx.set_title(f"(b) loss; tip error {e['error_before']:.1e} -> {e['error_after']:.1e}", fontsize=9)
    _save(fig, path)
