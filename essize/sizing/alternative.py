"""One alternative's plan: per site its optimum (:class:`essize.sizing.SiteSolution`), its
controller thresholds, and the totals a planner compares (EUR, EUR/yr, MWh/yr, years)."""

from __future__ import annotations

from dataclasses import dataclass, field

from essize.sizing.economics import Economics
from essize.sizing.solution import SiteSolution


@dataclass(frozen=True)
class AlternativeResult:
    """One alternative's plan: per site its optimum; totals as properties."""

    name: str
    sites: dict[str, SiteSolution]
    econ: Economics = field(repr=False)
    note: str = ""
    # controller thresholds (ESS charge above, ESS discharge below, inverter on) [V]: the
    # sizing's choice with the network in the loop; None: controller_thresholds' defaults
    thresholds: tuple[float, float, float] | None = None
    # the fall in the substations' metered peaks the network-consistent program predicts,
    # summed [kW] (essize.sizing.joint; the nearest-site sites carry their own)
    peak_reduction_kw: float = 0.0

    @property
    def capital_eur(self) -> float:
        return sum(s.capital_eur(self.econ) for s in self.sites.values())

    @property
    def annualised_cost_eur(self) -> float:
        return sum(s.annualised_cost_eur(self.econ) for s in self.sites.values())

    @property
    def annual_saving_eur(self) -> float:
        return (sum(s.annual_saving_eur(self.econ) for s in self.sites.values())
                + self.econ.demand_charge * self.peak_reduction_kw)

    @property
    def om_eur(self) -> float:
        return sum(s.om_eur(self.econ) for s in self.sites.values())

    @property
    def net_benefit_eur(self) -> float:
        """Annual saving minus annualised cost [EUR/yr] (what the program maximises)."""
        return self.annual_saving_eur - self.annualised_cost_eur

    @property
    def recovered_mwh_per_year(self) -> float:
        return sum(s.recovered_kwh_per_year for s in self.sites.values()) / 1e3

    @property
    def npv_eur(self) -> float:
        """Net present value over the project life [EUR]: the net annual benefit (saving
        minus annualised cost, replacements included) times the annuity factor
        1 / CRF(r, project life) (NREL/TP-462-5173, eq. 4-7)."""
        return self.net_benefit_eur * self.econ.annuity_years

    @property
    def taken_mwh_per_year(self) -> float:
        """Energy taken from what would be burnt (charged plus exported) [MWh/yr]."""
        return sum(s.taken_kwh_per_year for s in self.sites.values()) / 1e3

    @property
    def payback_years(self) -> float | None:
        """Simple payback: capital over (annual saving - O&M) [yr]; None if it never pays
        back, 0 with no capital."""
        if self.capital_eur <= 0:
            return 0.0
        net = self.annual_saving_eur - self.om_eur
        return self.capital_eur / net if net > 0 else None
