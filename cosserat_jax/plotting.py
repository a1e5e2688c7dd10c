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
