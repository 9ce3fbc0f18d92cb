"""The plots of an ``essize run`` report, in the report's order, the key plots first."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from essize.plots import style
from essize.plots.alternatives import alternatives_figure
from essize.plots.energy import energy_balance_figure
from essize.plots.line_diagram import chosen_devices, line_diagram_figure
from essize.plots.runs import soc_figure, trip_figure
from essize.plots.substation_load import substation_load_figure
from essize.plots.surplus import site_surplus_figure, surplus_profiles_figure
from essize.plots.voltage import voltage_envelope_figure

if TYPE_CHECKING:
    from essize.pipeline import RunResult
    from essize.profiles import ProfileResult


def report_figures(result: RunResult) -> list[tuple[str, str, object]]:
    """The figures of an ``essize run`` report (a :class:`essize.pipeline.RunResult`):
    (file name, caption, make) each, ``make()`` drawing the matplotlib Figure, in the order
    the report shows them, the key plots first (line diagram, energy balance, costs and
    benefits per alternative)."""
    return list(_report_figures(result))


def _report_figures(result: RunResult):
    study, tt = result.study, result.timetable
    sz = result.sizing
    invests = sz is not None and not chosen_devices(result).empty
    plan = f" ({sz.best})" if sz is not None else ""
    yield ("line_diagram.png",
           f"Line diagram along the chainage: stations, substations with their rated DC "
           f"power, the devices of the chosen plan{plan} with their sizes at their sites, "
           f"the surplus each candidate site would absorb per year [MWh/yr] and the "
           f"gradient [permille]", lambda: line_diagram_figure(result))
    yield ("energy_balance.png",
           "Energy balance of the network over a year [MWh/yr]: where the energy comes "
           "from (grid, braking trains) and where it goes (traction, losses, resistors, "
           "export)" + (", without devices and with the chosen plan" if invests
                        else ", without devices"), lambda: energy_balance_figure(result))
    if sz is not None:
        yield ("alternatives.png",
               "Costs and benefits per alternative: capital [EUR]; annualised cost, annual "
               "saving and net benefit [EUR/yr]", lambda: alternatives_figure(sz))
    yield ("voltage_envelope.png",
           "Lowest and highest train voltage along the line per period and load scenario "
           "[V], with the EN 50163 limits" + (", without devices and with the chosen plan"
                                              if invests else ""),
           lambda: voltage_envelope_figure(result))
    yield ("substation_load.png",
           "Substation load against rating: peak over 1 s and 1 min and the mean over the "
           "service day [kW] per load scenario", lambda: substation_load_figure(result))
    wide = result.profiles.site_summary().pivot_table(
        index="site", columns="period", values="surplus_kwh_per_h", sort=False)
    km = result.profiles.sites.set_index("site")["km"].to_dict()
    yield ("surplus_per_site.png",
           "Surplus per site and service period per hour of service [kWh/h] (scenarios "
           "weighted by their days)", lambda: site_surplus_figure(wide, km=km))
    if sz is not None and sz.verified is not None and sz.verified.study.supply.ess:
        key = _busiest_ess_run(sz.verified)
        yield ("soc.png",
               f"State of charge of the chosen ESS [%] and its power [kW] over the {key} "
               f"window (verification run in the network)",
               lambda: soc_figure(sz.verified.runs[key], key,
                                  [e.energy_kwh for e in sz.verified.study.supply.ess]))
    prof = result.profiles.profiles
    top = prof.groupby("site")["surplus_kw"].sum().nlargest(4).index
    first = prof[(prof["scenario"] == prof["scenario"].iloc[0])
                 & (prof["period"] == prof["period"].iloc[0])]
    yield ("surplus_profiles.png",
           f"Surplus over time at the top sites [kW], {first['period'].iloc[0]} window",
           lambda: surplus_profiles_figure(first, top))
    period = study.timetable.periods[0].name
    if tt is not None and (period, "up") in tt.trips:
        yield ("trip.png", f"Speed [km/h] and pantograph power [MW] of one trip ({period}, "
               f"up direction)", lambda: trip_figure(tt.trips[(period, "up")], study,
                                                     f"{period}, up direction"))


def _busiest_ess_run(prof: ProfileResult) -> str:
    """The run key where the ESS move most energy (charge) per hour of window."""
    import numpy as np

    def per_hour(run) -> float:
        return float(np.maximum(run.result.p_ess_w, 0.0).sum() * run.dt_s
                     / max(run.t_s[-1] - run.t_s[0] + run.dt_s, 1.0))
    return max(prof.runs, key=lambda k: per_hour(prof.runs[k]))


def report_plots(result: RunResult, folder: Path) -> list[tuple[str, str]]:
    """Write the PNGs of an ``essize run`` report (a :class:`essize.pipeline.RunResult`)
    into ``folder``: (file name, caption) each, in the order the report shows them, the
    key plots first: ``line_diagram.png``, ``energy_balance.png``, ``alternatives.png``
    (with a sizing block); then ``voltage_envelope.png``, ``substation_load.png``,
    ``surplus_per_site.png``, ``soc.png`` (when the chosen plan has an ESS),
    ``surplus_profiles.png`` and ``trip.png``."""
    made = []
    for name, caption, make in _report_figures(result):
        style.save_figure(make(), Path(folder) / name)
        made.append((name, caption))
    return made
