"""Plots (matplotlib, non-interactive Agg backend), one idea a module:

- :mod:`~essize.plots.style`: the house style (:data:`DPI`, :data:`WIDTH_IN`, line styles),
  :func:`unit_label`, :func:`save_figure` and the small helpers the plots share (wrapped
  names, category ticks, thousands separators, bar labels, the study's name);
- :mod:`~essize.plots.paper`: the paper's figures (:func:`plot_paper_figure`,
  :func:`plot_circuit`);
- :mod:`~essize.plots.runs`: a trip (:func:`plot_trip`) and a network run
  (:func:`plot_network`) over time, and the state of charge of the ESS in a run;
- :mod:`~essize.plots.line_diagram`: the line with the devices of a sizing alternative
  (:func:`chosen_devices`, :func:`line_diagram_figure`);
- :mod:`~essize.plots.energy`: the energy balance over a year;
- :mod:`~essize.plots.alternatives`: costs and benefits per alternative;
- :mod:`~essize.plots.voltage`: the lowest and highest train voltage along the line;
- :mod:`~essize.plots.substation_load`: substation load against rating;
- :mod:`~essize.plots.surplus`: the surplus per site and period, and over time;
- :mod:`~essize.plots.comparison`: studies side by side and the sensitivity tornado;
- :mod:`~essize.plots.report`: the plots of an ``essize run`` report, in order.

The paper's figures, a trip and a network run each write one PNG. The plots of an ``essize
run`` report come in pairs: ``*_figure`` returns the matplotlib Figure (for a notebook, or to
restyle), ``plot_*`` writes it; :func:`report_plots` writes them all in the report's order,
the key plots first (line diagram, energy balance, costs and benefits per alternative).

Every module of the package runs this ``__init__`` first: the Agg backend is chosen here,
before any of them imports pyplot.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

from essize.plots.alternatives import alternatives_figure, plot_alternatives
from essize.plots.comparison import compare_figure, plot_compare, plot_tornado, tornado_figure
from essize.plots.energy import (
    BALANCE_SOURCES,
    BALANCE_USES,
    SMALL_TERMS,
    energy_balance_figure,
    plot_energy_balance,
)
from essize.plots.line_diagram import (
    chosen_devices,
    device_text,
    line_diagram_figure,
    plot_line_diagram,
    thresholds_text,
)
from essize.plots.paper import plot_circuit, plot_paper_figure
from essize.plots.report import report_figures, report_plots
from essize.plots.runs import plot_network, plot_soc, plot_trip, soc_figure, trip_figure
from essize.plots.style import DPI, NOISE, WIDTH_IN, save_figure, unit_label
from essize.plots.substation_load import plot_substation_load, substation_load_figure
from essize.plots.surplus import (
    plot_site_surplus,
    plot_surplus_profiles,
    site_surplus_figure,
    surplus_profiles_figure,
)
from essize.plots.voltage import plot_voltage_envelope, voltage_envelope_figure

__all__ = [
    "BALANCE_SOURCES",
    "BALANCE_USES",
    "DPI",
    "NOISE",
    "SMALL_TERMS",
    "WIDTH_IN",
    "alternatives_figure",
    "chosen_devices",
    "compare_figure",
    "device_text",
    "energy_balance_figure",
    "line_diagram_figure",
    "plot_alternatives",
    "plot_circuit",
    "plot_compare",
    "plot_energy_balance",
    "plot_line_diagram",
    "plot_network",
    "plot_paper_figure",
    "plot_site_surplus",
    "plot_soc",
    "plot_substation_load",
    "plot_surplus_profiles",
    "plot_tornado",
    "plot_trip",
    "plot_voltage_envelope",
    "report_figures",
    "report_plots",
    "save_figure",
    "site_surplus_figure",
    "soc_figure",
    "substation_load_figure",
    "surplus_profiles_figure",
    "thresholds_text",
    "tornado_figure",
    "trip_figure",
    "unit_label",
    "voltage_envelope_figure",
]
