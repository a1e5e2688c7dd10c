"""Matplotlib figures of the paper's results (a leaf module: the core never imports it)."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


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
    fig.tight_layout()
    if path:
        fig.savefig(path, dpi=120)
    plt.close(fig)


def figure8(states, elasticas, loads, path=None):
    """Fig. 8: cantilever centrelines (Cosserat N = 32, dots) and the elastica (lines)."""
    fig, ax = plt.subplots(figsize=(5, 5))
    for X, el, p in zip(states, elasticas, loads):
        X = np.asarray(X)
        (line,) = ax.plot(el[1], el[0], "-", lw=1)
        ax.plot(X[:, 0, 2], X[:, 0, 0], "o", ms=3, color=line.get_color(), label=f"{p:g}")
    ax.set_xlabel(r"$x_3 / L_0$")
    ax.set_ylabel(r"$x_1 / L_0$")
    ax.set_aspect("equal")
    ax.legend(title=r"$P/\mu^* A$", fontsize=8)
    fig.tight_layout()
    if path:
        fig.savefig(path, dpi=120)
    plt.close(fig)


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
    fig.tight_layout()
    if path:
        fig.savefig(path, dpi=120)
    plt.close(fig)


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
    fig.tight_layout()
    if path:
        fig.savefig(path, dpi=120)
    plt.close(fig)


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
    fig.tight_layout()
    if path:
        fig.savefig(path, dpi=120)
    plt.close(fig)


def _split_runs(flags):
    """Index runs of equal consecutive flags: [(start, stop, flag), ...] (stop inclusive+1)."""
    runs, start = [], 0
    for i in range(1, len(flags) + 1):
        if i == len(flags) or flags[i] != flags[start]:
            runs.append((start, min(i + 1, len(flags)), flags[start]))
            start = i
    return runs


def figure10(curves, elastica_curves, limit_points, path=None):
    """Fig. 10: load ``P/(mu* A)`` against the clamp curvature ``kappa(0)`` [1/m].

    Arguments:
        curves: ``[(label, kappa0 (n,), load (n,), stable (n,) bool), ...]`` of the Cosserat
            paths: stable stretches solid, unstable dashed.
        elastica_curves: ``[(label, kappa0, load), ...]`` (thin grey lines).
        limit_points: ``[(kappa0, load), ...]`` marked with crosses.
    """
    fig, ax = plt.subplots(figsize=(6, 4.5))
    for label, k0, lo in elastica_curves:
        ax.plot(k0, lo, "-", color="0.6", lw=1, label=label)
    for label, k0, lo, stable in curves:
        k0, lo, stable = np.asarray(k0), np.asarray(lo), np.asarray(stable)
        color = None
        for a, b, st in _split_runs(list(stable)):
            (line,) = ax.plot(k0[a:b], lo[a:b], "-" if st else "--", color=color, lw=1.6,
                              label=label if color is None else None)
            color = line.get_color()
    for k0, lo in limit_points:
        ax.plot([k0], [lo], "kx", ms=8)
    ax.set_xlabel(r"$\kappa(0)$ [1/m]")
    ax.set_ylabel(r"$P/\mu^* A$")
    ax.set_title("Fig. 10: solid stable, dashed unstable, x limit points")
    ax.legend(fontsize=8)
    fig.tight_layout()
    if path:
        fig.savefig(path, dpi=120)
    plt.close(fig)
