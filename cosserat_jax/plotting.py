"""Matplotlib figures: `cosserat_jax.figures` under its earlier module name (kept for one release)."""

from .figures.plotting import (
    figure3 as figure3,
    figure7 as figure7,
    figure8 as figure8,
    figure9 as figure9,
    figure10 as figure10,
    figure11c as figure11c,
    figure_centerlines as figure_centerlines,
    figure_fitting as figure_fitting,
    figure_ring_torsion as figure_ring_torsion,
    figure_vibration as figure_vibration,
    plot_rod_3d as plot_rod_3d,
    plt as plt,
)
