"""The ``supply`` block: substations (rectifiers, reversible inverters, ratings),
conductors and ESS candidate sites."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, model_validator

from essize.config.base import Efficiency, Km, NonNegative, Positive, StrictModel


class Rectifier(StrictModel):
    """Transformer and diode-rectifier data from which a substation's no-load voltage and
    equivalent source resistance are derived (paper Table I; ``essize.network``)."""

    secondary_voltage_v: Positive = Field(description="transformer secondary line voltage [V]")
    leakage_inductance_mh: NonNegative = Field(description="per-phase leakage L_s [mH]")
    winding_resistance_ohm: NonNegative = Field(0.0, description="per-phase resistance [Ohm]")
    frequency_hz: Positive = Field(50.0, description="AC frequency [Hz]")
    bridges: Annotated[int, Field(ge=1, le=4)] = Field(
        1, description="6-pulse bridges in parallel (2 = 12-pulse)")


class Reversible(StrictModel):
    """A reversible substation's inverter: returns power to the AC side above a voltage."""

    inverter_kw: Positive = Field(description="inverter rating [kW]")
    on_voltage_v: Positive = Field(description="DC voltage above which it returns power [V]")
    efficiency: Efficiency = Field(0.97, description="DC to AC efficiency [-]")
    droop_ohm: Annotated[float, Field(gt=0.0)] = Field(
        0.01, description="slope of its current above on_voltage_v [Ohm]")


DutyClass = Literal["I", "II", "III", "IV", "V", "VI"]
# IEC 60146-1-1:2009 (EN 60146-1-1), Table 3, duty classes of converters, as used for
# traction rectifiers by EN 50328: (load as a multiple of the rated current, for how long
# [s]) beyond 1.0 continuous; docs/network-model.md ("Rectifier ratings")
DUTY_CLASSES: dict[str, tuple[tuple[float, float], ...]] = {
    "I": (), "II": ((1.5, 60.0),), "III": ((1.5, 120.0), (2.0, 10.0)),
    "IV": ((1.25, 7200.0), (2.0, 10.0)), "V": ((1.5, 7200.0), (2.0, 60.0)),
    "VI": ((1.5, 7200.0), (3.0, 60.0)),
}


class RectifierRating(StrictModel):
    """A substation's rectifier-transformer groups given by their rating plate: rated DC
    power and voltage, inherent voltage regulation and efficiency at rated load (IEC
    60146-1-1; EN 50328). The network's source follows (``essize.network.rated_source``):
    U_d0 = U_dN / (1 - d), R_s = (U_d0 - U_dN) / I_dN per group, groups in parallel."""

    groups: Annotated[int, Field(ge=1, le=8)] = Field(
        1, description="rectifier-transformer groups in parallel")
    group_rating_kw: Positive = Field(description="rated DC power of one group P_dN [kW]")
    rated_voltage_v: Positive = Field(description="DC voltage at rated current U_dN [V]")
    regulation_pct: Annotated[float, Field(gt=0.0, lt=50.0)] = Field(
        description="inherent voltage regulation at rated current, % of U_d0")
    efficiency_pct: Annotated[float, Field(gt=50.0, le=100.0)] = Field(
        100.0, description="group efficiency at rated load, transformer included [%]")
    duty_class: DutyClass = Field("VI", description="IEC 60146-1-1 / EN 50328 duty class")

    @model_validator(mode="after")
    def _losses(self) -> RectifierRating:
        # load losses at rated current, P_dN (1 / eta - 1), are part of the regulation's
        # drop R_s I_dN^2 = P_dN d / (1 - d): they cannot exceed it
        d = self.regulation_pct / 100.0
        if 100.0 / self.efficiency_pct - 1.0 > d / (1.0 - d) + 1e-12:
            raise ValueError(f"efficiency_pct = {self.efficiency_pct:g} implies load losses "
                             f"above what a regulation of {self.regulation_pct:g} % "
                             f"allows: efficiency_pct >= {100 * (1 - d):.4g}")
        return self


class SubstationSite(StrictModel):
    """A traction substation: position and, for the network stage, its source (given
    directly, derived from ``rectifier`` transformer data or from a ``rectifier_rating``),
    rating, optional inverter and whether it is in service."""

    name: Annotated[str, Field(min_length=1)]
    km: Km
    no_load_voltage_v: Positive | None = Field(None, description="U_d0 [V]")
    source_resistance_ohm: Positive | None = Field(
        None, description="equivalent source resistance [Ohm]")
    loss_resistance_ohm: NonNegative | None = Field(
        None, description="the dissipative part of source_resistance_ohm [Ohm] (default: "
        "all of it)")
    rectifier: Rectifier | None = None
    rectifier_rating: RectifierRating | None = None
    rating_kw: Positive | None = Field(None, description="rated DC power [kW]")
    reversible: Reversible | None = None
    in_service: bool = Field(True, description="false: out of service (an outage)")
    bonds_tracks_when_out: bool = Field(
        True, description="out of service, its DC busbar still parallels the tracks "
        "(track feeder breakers closed, as at a tie-breaker station)")

    @model_validator(mode="after")
    def _source(self) -> SubstationSite:
        direct = (self.no_load_voltage_v, self.source_resistance_ohm)
        routes = [k for k, given in (("no_load_voltage_v and source_resistance_ohm",
                                      any(v is not None for v in direct)),
                                     ("rectifier", self.rectifier is not None),
                                     ("rectifier_rating", self.rectifier_rating is not None))
                  if given]
        if len(routes) > 1:
            raise ValueError(f"give one source: {' or '.join(routes)}, not "
                             + ("both" if len(routes) == 2 else "several"))
        if self.rectifier is None and self.rectifier_rating is None \
                and (direct[0] is None) != (direct[1] is None):
            raise ValueError("give both no_load_voltage_v and source_resistance_ohm")
        if self.loss_resistance_ohm is not None:
            if self.source_resistance_ohm is None:
                raise ValueError("loss_resistance_ohm goes with source_resistance_ohm")
            if self.loss_resistance_ohm > self.source_resistance_ohm:
                raise ValueError("loss_resistance_ohm must not exceed source_resistance_ohm")
        if self.rectifier_rating is not None and self.rating_kw is not None:
            raise ValueError("give rating_kw or rectifier_rating (its groups x "
                             "group_rating_kw), not both")
        return self

    @property
    def has_source(self) -> bool:
        """True when the electrical source is described."""
        return (self.rectifier is not None or self.rectifier_rating is not None
                or self.no_load_voltage_v is not None)

    @property
    def rated_kw(self) -> float | None:
        """Rated DC power [kW]: ``rating_kw``, or the groups of ``rectifier_rating``."""
        rr = self.rectifier_rating
        return self.rating_kw if rr is None else rr.groups * rr.group_rating_kw


class Conductors(StrictModel):
    """Conductor resistances of one track [Ohm/km]."""

    positive_ohm_per_km: Positive = Field(description="conductor rail or overhead line")
    return_ohm_per_km: Positive = Field(description="running rails (return)")

    @property
    def loop_ohm_per_m(self) -> float:
        """Loop resistance per metre of one track [Ohm/m]."""
        return (self.positive_ohm_per_km + self.return_ohm_per_km) / 1e3


class EssSite(StrictModel):
    """A wayside energy storage at a station or substation, with a voltage-threshold
    controller: it charges while the line voltage is above ``charge_above_v`` and
    discharges while it is below ``discharge_below_v``, within its power rating and its
    state-of-charge window."""

    site: Annotated[str, Field(min_length=1)] = Field(description="station or substation name")
    power_kw: Positive = Field(description="power rating, charge and discharge [kW]")
    energy_kwh: Positive = Field(description="energy capacity [kWh]")
    charge_efficiency: Efficiency = Field(0.95, description="DC to stored [-]")
    discharge_efficiency: Efficiency = Field(0.95, description="stored to DC [-]")
    soc_min: Annotated[float, Field(ge=0.0, lt=1.0)] = Field(0.0, description="[-]")
    soc_max: Annotated[float, Field(gt=0.0, le=1.0)] = Field(1.0, description="[-]")
    soc_initial: Annotated[float, Field(ge=0.0, le=1.0)] = Field(0.5, description="[-]")
    charge_above_v: Positive = Field(description="charges above this line voltage [V]")
    discharge_below_v: Positive = Field(description="discharges below this line voltage [V]")
    droop_ohm: Annotated[float, Field(gt=0.0)] = Field(
        0.01, description="slope of its current beyond the thresholds [Ohm]")

    @model_validator(mode="after")
    def _window(self) -> EssSite:
        if not self.soc_min < self.soc_max:
            raise ValueError("soc_min must be below soc_max")
        if not self.soc_min <= self.soc_initial <= self.soc_max:
            raise ValueError("soc_initial must lie in [soc_min, soc_max]")
        if not self.discharge_below_v < self.charge_above_v:
            raise ValueError("discharge_below_v must be below charge_above_v")
        return self


class Supply(StrictModel):
    """The DC supply: voltages (EN 50163), conductors and substations.

    Positions alone suffice for the timetable stage; the network stage needs the voltages,
    the conductors and each substation's source.
    """

    nominal_voltage_v: Positive | None = Field(None, description="U_n [V]")
    regen_max_voltage_v: Positive | None = Field(
        None, description="highest voltage at which a train may still regenerate [V]")
    full_power_min_voltage_v: Positive | None = Field(
        None, description="lowest voltage at which a train may still draw full power [V]")
    zero_power_voltage_v: Positive | None = Field(
        None, description="voltage at which a train's traction current has fallen to zero "
        "[V]; default 0.8 x full_power_min_voltage_v")
    conductors: Conductors | None = None
    substations: list[SubstationSite] = Field(default_factory=list)
    cross_bonds_km: list[Km] = Field(
        default_factory=list, description="chainages where both tracks are bonded between "
        "substations (track paralleling posts) [km]")
    ess: list[EssSite] = Field(default_factory=list, description="wayside storage")
