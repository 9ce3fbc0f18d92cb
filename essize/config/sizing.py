"""The ``sizing`` block: alternatives, storage technologies, inverters and economics."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field

from essize.config.base import Efficiency, Fraction, NonNegative, Positive, StrictModel

Alternative = Literal["none", "ess", "reversible", "both"]
ALTERNATIVES: tuple[Alternative, ...] = ("none", "ess", "reversible", "both")


# sourced in data/README.md ("Inverter and economics")
OM_PCT_DEFAULT = 2.5          # fixed O&M, % of capital a year (NREL ATB, battery storage)
EXPORT_PRICE_DEFAULT = 0.0553  # EUR/kWh: Belgian day-ahead yearly average 2018 (CREG)


class Technology(StrictModel):
    """A storage technology (``sizing.technologies``; presets in ``data/technologies``).

    Capital cost = energy_cost E + power_cost P; usable energy (soc_max - soc_min) E;
    P <= max_c_rate E. Replaced at its calendar life or when its cycle life is used up,
    whichever comes first (see :mod:`essize.sizing`).
    """

    name: Annotated[str, Field(min_length=1)]
    energy_cost_eur_per_kwh: NonNegative = Field(description="capital cost per kWh [EUR/kWh]")
    power_cost_eur_per_kw: NonNegative = Field(description="converter cost per kW [EUR/kW]")
    charge_efficiency: Efficiency = Field(description="DC side to stored [-]")
    discharge_efficiency: Efficiency = Field(description="stored to DC side [-]")
    soc_min: Annotated[float, Field(ge=0.0, lt=1.0)] = Field(description="of E [-]")
    soc_max: Annotated[float, Field(gt=0.0, le=1.0)] = Field(description="of E [-]")
    max_c_rate_per_h: Positive = Field(description="power over energy rating [1/h]")
    calendar_life_years: Positive = Field(description="service life [yr]")
    cycle_life: Positive = Field(description="full cycles of the usable window [-]")
    om_cost_pct_per_year: NonNegative = Field(
        OM_PCT_DEFAULT, description="O&M, % of capital a year (default: NREL ATB's "
                                    "battery fixed O&M, data/README.md)")


class Inverter(StrictModel):
    """Reversible substation inverters (``sizing.inverter``); defaults in data/README.md."""

    cost_eur_per_kw: NonNegative = Field(340.0, description="capital cost [EUR/kW]")
    efficiency: Efficiency = Field(0.97, description="DC to AC [-]")
    life_years: Positive = Field(25.0, description="service life [yr]")
    om_cost_pct_per_year: NonNegative = Field(
        OM_PCT_DEFAULT, description="O&M, % of capital a year (default: as storage's, "
                                    "data/README.md)")


class Sizing(StrictModel):
    """What to size and the economics (``sizing:``); see :mod:`essize.sizing`."""

    ess_sites: list[str] | None = Field(
        None, description="sites that may get an ESS (default: every station)")
    inverter_sites: list[str] | None = Field(
        None, description="substations that may become reversible (default: all)")
    technologies: Annotated[list[Technology], Field(min_length=1)] | None = Field(
        None, description="storage technologies (default: the supercapacitor preset)")
    inverter: Inverter = Field(default_factory=Inverter)
    energy_price_eur_per_kwh: NonNegative = Field(
        0.087, description="price of traction energy from the substations [EUR/kWh]")
    export_price_eur_per_kwh: NonNegative = Field(
        EXPORT_PRICE_DEFAULT, description="value of energy inverters return to the AC "
        "side [EUR/kWh] (default: a day-ahead market price, for energy not used behind "
        "the traction supply's meter; set it to the energy price where it is)")
    demand_charge_eur_per_kw_year: NonNegative = Field(
        0.0, description="charge per kW of a site's peak demand a year [EUR/kW/yr]")
    demand_interval_min: Annotated[float, Field(gt=0.0, le=60.0)] = Field(
        15.0, description="metering interval of the demand charge's peak [min]")
    discount_rate: Fraction = Field(0.07, description="real discount rate [-]")
    project_life_years: Positive = Field(20.0, description="appraisal period [yr]")
    alternatives: Annotated[list[Alternative], Field(min_length=1)] = Field(
        default_factory=lambda: list(ALTERNATIVES), description="alternatives to compare")
    ess_charge_above_v: Positive | None = Field(
        None, description="verification: ESS charge threshold [V] (default: see sizing)")
    ess_discharge_below_v: Positive | None = Field(
        None, description="verification: ESS discharge threshold [V]")
    inverter_on_voltage_v: Positive | None = Field(
        None, description="verification: inverter threshold [V]")
    threshold_tolerance_v: NonNegative | None = Field(
        None, description="the controllers' voltage measurement error [V]: the sizing "
        "chooses thresholds whose worst net benefit with every threshold offset by up to "
        "this is highest (default: 1 % of supply.nominal_voltage_v, data/README.md; 0: "
        "the nominal net benefit alone)")
    network_in_loop: list[Literal["ess", "reversible", "both"]] = Field(
        default_factory=lambda: ["ess", "reversible", "both"],
        description="alternatives sized with the network simulation in the loop "
                    "(default: every one); any left out is sized in the nearest-site "
                    "picture and verified after, a screening (essize size --fast: none)")

    @property
    def export_price(self) -> float:
        """Value of exported energy [EUR/kWh]."""
        return self.export_price_eur_per_kwh
