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
        """Net present value over the appraisal period [EUR]: the net annual benefit
        (saving less the equivalent annual cost of each device over its life, and O&M)
        times the annuity factor AF(r, appraisal) = 1 / CRF (NREL/TP-462-5173, eq. 4-7);
        the convention of :data:`essize.sizing.economics.CONVENTION` (equal to the
        discounted cash flows with replacements and a residual value,
        :func:`~essize.sizing.economics.cash_flow_npv_eur`)."""
        return self.net_benefit_eur * self.econ.annuity_years

    @property
    def taken_mwh_per_year(self) -> float:
        """Energy taken from what would be burnt (charged plus exported) [MWh/yr]."""
        return sum(s.taken_kwh_per_year for s in self.sites.values()) / 1e3

    @property
    def payback_years(self) -> float | None:
        """Discounted payback [yr]: when the saving less O&M, discounted, first covers the
        capital and its replacements
        (:func:`essize.sizing.economics.discounted_payback_years`); None if never (the net
        benefit not positive), 0 with no capital."""
        outlays = [o for s in self.sites.values() for o in s.outlays(self.econ)]
        return self.econ.payback_years(outlays, self.annual_saving_eur, self.om_eur)
