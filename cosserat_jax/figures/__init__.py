"""The paper's figures: the figure units, their runner (``cosserat-jax figures``) and the
matplotlib drawings (`cosserat_jax.figures.plotting`, loaded only when a figure is drawn).
A leaf of the library: nothing below imports it, and only it imports matplotlib."""

from ._runner import (
    UNIT_SCHEDULE as UNIT_SCHEDULE,
    Progress as Progress,
    run_figures as run_figures,
    run_unit as run_unit,
)
from ._units import FIGURE_UNITS as FIGURE_UNITS, FigureOptions as FigureOptions
