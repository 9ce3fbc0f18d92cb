"""One site's optimum for one alternative: its sizes, its energies a year and what they
are worth (kWh, kW, kWh/yr, EUR/yr with the alternative's :class:`Economics`); and the
solution that invests nothing (:func:`no_investment`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from essize.sizing.economics import Economics, Outlay

if TYPE_CHECKING:
    from essize.config import Technology

# capacities below these are reported as zero (solver round-off at an optimum of zero)
ZERO_KWH = 1e-3
ZERO_KW = 1e-2


@dataclass(frozen=True, kw_only=True)
class SiteSolution:
    """One site's optimum for one alternative (kWh, kW, kWh/yr, kEUR/yr)."""

    site: str
    techs: tuple[str, ...]
    energy_kwh: np.ndarray
    power_kw: np.ndarray
    inverter_kw: float
    discharged_kwh_per_year: np.ndarray
    exported_kwh_per_year: float
    taken_kwh_per_year: float         # charged plus exported before the inverter [kWh/yr]
    peak_reduction_kw: float
    objective_keur: float
    status: str
    iterations: int
    solve_time_s: float
    wall_time_s: float
    # the predicted fall in energy drawn at the substations' AC side [kWh/yr], from the
    # network-measured values (None: the nearest-site picture, ac_per_dc x discharge)
    drawn_fall_kwh_per_year: float | None = None

    @property
    def recovered_kwh_per_year(self) -> float:
        """Energy saved [kWh/yr]: in the network-consistent program the fall in energy
        drawn at the substations' AC side plus the energy exported (what the meter sees,
        as :func:`essize.plans.evaluate` measures it); in the nearest-site picture the
        energy put to use instead of burnt, discharged on the DC side plus exported."""
        if self.drawn_fall_kwh_per_year is not None:
            return self.drawn_fall_kwh_per_year + self.exported_kwh_per_year
        return float(self.discharged_kwh_per_year.sum()) + self.exported_kwh_per_year

    def capital_eur(self, econ: Economics) -> float:
        return (sum(econ.capex_e[t] * e + econ.capex_p[t] * p
                    for t, e, p in zip(self.techs, self.energy_kwh, self.power_kw, strict=True))
                + econ.capex_inv * self.inverter_kw)

    def om_eur(self, econ: Economics) -> float:
        return (sum(econ.om_share[t] * (econ.capex_e[t] * e + econ.capex_p[t] * p)
                    for t, e, p in zip(self.techs, self.energy_kwh, self.power_kw, strict=True))
                + econ.om_inv * econ.capex_inv * self.inverter_kw)

    def annual_saving_eur(self, econ: Economics) -> float:
        """Value of the energy recovered and of the lower demand charge [EUR/yr]."""
        drawn = (self.drawn_fall_kwh_per_year if self.drawn_fall_kwh_per_year is not None
                 else econ.ac_per_dc * float(self.discharged_kwh_per_year.sum()))
        return (econ.price * drawn + econ.export_price * self.exported_kwh_per_year
                + econ.demand_charge * self.peak_reduction_kw)

    def outlays(self, econ: Economics) -> list[Outlay]:
        """The site's devices' capital with their lives (:meth:`Economics.outlays`)."""
        return econ.outlays(self.inverter_kw, [
            (t, float(e), float(p), float(dis)) for t, e, p, dis in zip(
                self.techs, self.energy_kwh, self.power_kw, self.discharged_kwh_per_year,
                strict=True)])

    def annualised_cost_eur(self, econ: Economics) -> float:
        """Annualised capital (replacement at calendar or cycle life) plus O&M [EUR/yr]:
        the objective's cost terms."""
        total = econ.a_inv * self.inverter_kw
        for t, e, p, dis in zip(self.techs, self.energy_kwh, self.power_kw,
                                self.discharged_kwh_per_year, strict=True):
            total += (econ.energy_cost(t, float(e), float(dis)) + econ.om_e[t] * e
                      + econ.a_p[t] * p)
        return total


def no_investment(site: str, techs: tuple[Technology, ...]) -> SiteSolution:
    """The solution that builds nothing at ``site``: zero sizes and energies, objective 0,
    status "no investment"."""
    n = len(techs)
    return SiteSolution(site=site, techs=tuple(t.name for t in techs), energy_kwh=np.zeros(n),
                        power_kw=np.zeros(n), inverter_kw=0.0,
                        discharged_kwh_per_year=np.zeros(n), exported_kwh_per_year=0.0,
                        taken_kwh_per_year=0.0, peak_reduction_kw=0.0, objective_keur=0.0,
                        status="no investment", iterations=0, solve_time_s=0.0,
                        wall_time_s=0.0)
