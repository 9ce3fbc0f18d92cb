"""Study configuration: YAML -> validated, frozen models.

A study is a YAML document, read with ``yaml.safe_load`` semantics plus YAML 1.2 floats
(``1e3``) and limits on nesting, alias expansion and integer size (:class:`StudyLoader`,
:data:`MAX_YAML_DEPTH`, :data:`MAX_YAML_NODES`, :data:`MAX_INT_DIGITS`). Every quantity's
unit is in its key name (``mass_t``, ``v_max_mps``, ``gradient_deg``); inside the code the
models expose SI values through properties (``Train.mass_kg``, ``Run.gradient_rad``).

Validation happens before any modelling: unknown keys, wrong types and physically impossible
values are all collected and raised together as one :class:`~essize.errors.ConfigError`,
each problem with its key path, value, expectation and file line.

Later stages add their own blocks (``line``, ``timetable``, ``supply``, ``sizing``) to
:class:`Study`; until they exist those keys are rejected as unknown.
"""

from __future__ import annotations

import copy
import difflib
import math
import os
import re
import stat
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from essize.effort import (
    REPLACES,
    BrakeEffortCurve,
    TractiveEffortCurve,
    check_train,
    drop_replaced,
)
from essize.errors import MISSING, ConfigError, Problem

Convention = Literal["physical", "paper"]
CONVENTIONS: tuple[Convention, ...] = ("physical", "paper")

Efficiency = Annotated[float, Field(gt=0.0, le=1.0)]
Positive = Annotated[float, Field(gt=0.0)]
NonNegative = Annotated[float, Field(ge=0.0)]


class _Model(BaseModel):
    """Base of all config models: strict types, no unknown keys, immutable, finite numbers."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)


def _limit_si(value_k: float | None) -> float:
    """A limit given in kN or kW, in N or W; ``inf`` when not set."""
    return math.inf if value_k is None else value_k * 1e3


class Train(_Model):
    """Rolling stock: the paper's Table II keys, extended for line studies.

    ``mass_t`` is the tare (empty) mass; passengers add ``load factor x passenger_capacity x
    passenger_mass_kg``. Resistance is either the paper's (``rolling_resistance``,
    ``drag_coefficient``, ``frontal_area_m2``, eq. 1-c, 1-d) or Davis coefficients
    (``davis_a_n`` + ``davis_b_n_per_mps`` v + ``davis_c_n_per_mps2`` v^2), not both.
    Traction and electric-brake envelopes: a force limit up to a base speed, then a power
    limit (base speed = power / force), or effort tables F(v) as data sheets give them
    (``tractive_effort_curve``, ``electric_brake_effort_curve``: essize.effort). Keys carry
    their units; SI values are properties.
    """

    cars: Annotated[int, Field(ge=1)] = Field(description="number of cars n_c [-] (eq. 3)")
    axles_per_car: Annotated[int, Field(ge=1)] = Field(
        4, description="motored axles per car [-]; the paper assumes 4 (eq. 3)"
    )
    mass_t: Positive = Field(description="tare mass M (empty train) [t] (eq. 1-2)")
    length_m: NonNegative = Field(
        0.0, description="train length [m]: speed limits hold until the rear clears, gradient "
        "and curve forces are averaged over it; 0 = point mass"
    )
    passenger_capacity: Annotated[int, Field(ge=0)] = Field(
        0, description="passengers at load factor 1 [-]"
    )
    passenger_mass_kg: Annotated[float, Field(gt=0.0, le=200.0)] = Field(
        70.0, description="mass per passenger [kg] (EN 15663 mass groups; studies use 70-84)"
    )
    rotating_mass_factor: Annotated[float, Field(ge=1.0, le=2.0)] = Field(
        1.0,
        description="rotating-mass allowance lambda [-] on the tare mass: inertial mass "
        "lambda M_tare + M_passengers (Goodman 2008); 1.0 reproduces the paper",
    )
    frontal_area_m2: NonNegative | None = Field(
        None, description="projected frontal area A [m^2] (eq. 1-d)")
    drag_coefficient: NonNegative | None = Field(
        None, description="drag coefficient C_w [-] (eq. 1-d)")
    rolling_resistance: NonNegative | None = Field(
        None, description="rolling coefficient f_r [-] (eq. 1-c)")
    davis_a_n: NonNegative | None = Field(None, description="Davis A [N]")
    davis_b_n_per_mps: NonNegative | None = Field(None, description="Davis B [N/(m/s)]")
    davis_c_n_per_mps2: NonNegative | None = Field(None, description="Davis C [N/(m/s)^2]")
    wheel_radius_m: Positive | None = Field(None, description="wheel radius r [m] (eq. 3-4)")
    gear_ratio: Positive | None = Field(None, description="gearbox ratio gamma_G [-] (eq. 5-6)")
    gearbox_efficiency: Efficiency = Field(description="eta_G [-] (eq. 7)")
    motor_efficiency: Efficiency = Field(description="eta_motor [-] (eq. 9)")
    inverter_efficiency: Efficiency = Field(description="eta_inv [-] (eq. 9)")
    auxiliary_power_kw: NonNegative = Field(
        0.0, description="auxiliary (hotel) power drawn at all times [kW]"
    )
    max_acceleration_mps2: Positive | None = Field(
        None, description="maximum acceleration (jerk-free ATO setting) [m/s^2]")
    service_deceleration_mps2: Positive | None = Field(
        None, description="service braking rate used to stop [m/s^2]")
    max_traction_force_kn: Positive | None = Field(
        None, description="traction force limit at the wheels, up to the base speed [kN]")
    max_traction_power_kw: Positive | None = Field(
        None, description="traction power limit at the wheels, above the base speed [kW]")
    max_electric_brake_force_kn: Positive | None = Field(
        None, description="electric-brake force limit at the wheel [kN]; the rest is friction"
    )
    max_electric_brake_power_kw: Positive | None = Field(
        None, description="electric-brake power limit at the wheel [kW]; the rest is friction"
    )
    max_speed_mps: Positive | None = Field(None, description="maximum speed [m/s]")
    max_speed_kmh: Positive | None = Field(None, description="maximum speed [km/h]")
    tractive_effort_curve: TractiveEffortCurve | None = Field(
        None, description="tractive effort at the wheels [{speed_kmh, force_kn}, ...], "
        "piecewise linear; replaces max_traction_force_kn and max_traction_power_kw")
    electric_brake_effort_curve: BrakeEffortCurve | None = Field(
        None, description="electric-brake effort at the wheels [{speed_kmh, force_kn}, ...], "
        "piecewise linear, the rest is friction; replaces max_electric_brake_force_kn and "
        "max_electric_brake_power_kw")

    @model_validator(mode="after")
    def _check(self) -> Train:
        paper = (self.rolling_resistance, self.drag_coefficient, self.frontal_area_m2)
        davis = (self.davis_a_n, self.davis_b_n_per_mps, self.davis_c_n_per_mps2)
        has_paper = any(v is not None for v in paper)
        has_davis = any(v is not None for v in davis)
        if has_paper and has_davis:
            raise ValueError("give the paper's resistance (rolling_resistance, drag_coefficient, "
                             "frontal_area_m2) or Davis coefficients (davis_a_n, "
                             "davis_b_n_per_mps, davis_c_n_per_mps2), not both")
        if has_paper and not all(v is not None for v in paper):
            raise ValueError("the paper's resistance needs all of rolling_resistance, "
                             "drag_coefficient and frontal_area_m2")
        if has_davis and not all(v is not None for v in davis):
            raise ValueError("Davis resistance needs all of davis_a_n, davis_b_n_per_mps and "
                             "davis_c_n_per_mps2")
        if not (has_paper or has_davis):
            raise ValueError("give a resistance: rolling_resistance, drag_coefficient and "
                             "frontal_area_m2 (paper eq. 1), or davis_a_n, davis_b_n_per_mps "
                             "and davis_c_n_per_mps2")
        if self.max_speed_mps is not None and self.max_speed_kmh is not None:
            raise ValueError("give max_speed_mps or max_speed_kmh, not both")
        check_train(self)  # effort tables: not both with the envelope; the speeds covered
        return self

    @property
    def mass_kg(self) -> float:
        """Tare mass M [kg]."""
        return self.mass_t * 1e3

    def loaded_mass_kg(self, load_factor: float = 0.0) -> float:
        """Total mass with passengers at ``load_factor`` of capacity [kg]."""
        return self.mass_kg + load_factor * self.passenger_capacity * self.passenger_mass_kg

    def inertial_mass_kg(self, load_factor: float = 0.0) -> float:
        """Inertial mass lambda M_tare + M_passengers [kg] (passengers do not rotate)."""
        pax = load_factor * self.passenger_capacity * self.passenger_mass_kg
        return self.rotating_mass_factor * self.mass_kg + pax

    @property
    def uses_davis(self) -> bool:
        """True when resistance is given as Davis coefficients."""
        return self.davis_a_n is not None

    @property
    def v_max_mps(self) -> float:
        """Maximum speed [m/s]; ``inf`` when not set."""
        if self.max_speed_kmh is not None:
            return self.max_speed_kmh / 3.6
        return math.inf if self.max_speed_mps is None else self.max_speed_mps

    @property
    def auxiliary_power_w(self) -> float:
        """Auxiliary power [W]."""
        return self.auxiliary_power_kw * 1e3

    @property
    def max_traction_force_n(self) -> float:
        """Traction force limit [N]; ``inf`` when unlimited."""
        return _limit_si(self.max_traction_force_kn)

    @property
    def max_traction_power_w(self) -> float:
        """Traction power limit [W]; ``inf`` when unlimited."""
        return _limit_si(self.max_traction_power_kw)

    @property
    def max_electric_brake_force_n(self) -> float:
        """Electric-brake force limit [N]; ``inf`` when unlimited."""
        return _limit_si(self.max_electric_brake_force_kn)

    @property
    def max_electric_brake_power_w(self) -> float:
        """Electric-brake power limit [W]; ``inf`` when unlimited."""
        return _limit_si(self.max_electric_brake_power_kw)

    @property
    def has_brake_limit(self) -> bool:
        """True when an electric-brake force or power limit, or its effort table, is set."""
        return (
            self.max_electric_brake_force_kn is not None
            or self.max_electric_brake_power_kw is not None
            or self.electric_brake_effort_curve is not None
        )

    @property
    def drive_efficiency(self) -> float:
        """eta_G * eta_motor * eta_inv [-]: wheel-to-pantograph efficiency of the drive."""
        return self.gearbox_efficiency * self.motor_efficiency * self.inverter_efficiency


class Environment(_Model):
    """Physical constants of the site."""

    air_density_kgpm3: Positive = Field(1.225, description="air density rho [kg/m^3]")
    gravity_mps2: Positive = Field(9.81, description="gravitational acceleration g [m/s^2]")


class Run(_Model):
    """One run on the paper's trapezoidal speed profile (paper eq. 17-19).

    The train stands until ``t_o_s``, accelerates uniformly to ``v_max_mps`` at ``t_c_s``,
    holds that speed to ``t_d_s`` and brakes uniformly to standstill at ``t_s_s``.
    The gradient is given either in degrees or in permille (not both); uphill positive.
    """

    gradient_deg: Annotated[float, Field(gt=-45.0, lt=45.0)] | None = Field(
        None, description="track inclination alpha [deg], uphill positive"
    )
    gradient_permille: Annotated[float, Field(gt=-1000.0, lt=1000.0)] | None = Field(
        None, description="track gradient [permille] = 1000 tan(alpha), uphill positive"
    )
    v_max_mps: Positive = Field(description="cruising speed V_max [m/s] (eq. 17-19)")
    t_o_s: NonNegative = Field(description="start of powering t_o [s]")
    t_c_s: Positive = Field(description="start of coasting t_c [s]")
    t_d_s: Positive = Field(description="start of braking t_d [s]")
    t_s_s: Positive = Field(description="standstill t_s [s]")
    load_factor: Annotated[float, Field(ge=0.0, le=2.0)] = Field(
        0.0, description="passenger load as a fraction of train.passenger_capacity [-]"
    )
    time_step_s: Annotated[float, Field(gt=0.0, le=1.0)] = Field(
        0.01, description="time step of the numerical time series [s]"
    )
    convention: Convention = Field(
        "physical", description="efficiency convention: physical (default) or paper"
    )

    @model_validator(mode="after")
    def _check(self) -> Run:
        if self.gradient_deg is not None and self.gradient_permille is not None:
            raise ValueError("give gradient_deg or gradient_permille, not both")
        if not (self.t_o_s < self.t_c_s <= self.t_d_s < self.t_s_s):
            raise ValueError(
                "phase times must satisfy t_o_s < t_c_s <= t_d_s < t_s_s; got "
                f"t_o_s={self.t_o_s}, t_c_s={self.t_c_s}, t_d_s={self.t_d_s}, "
                f"t_s_s={self.t_s_s}"
            )
        return self

    @property
    def gradient_rad(self) -> float:
        """Inclination alpha [rad], uphill positive (eq. 1-c, 1-e)."""
        if self.gradient_permille is not None:
            return math.atan(self.gradient_permille / 1000.0)
        return math.radians(self.gradient_deg or 0.0)


Km = Annotated[float, Field(ge=-1000.0, le=10000.0)]
LoadFactor = Annotated[float, Field(ge=0.0, le=2.0)]


class _Segment(_Model):
    """A stretch of line between two chainages [km]."""

    from_km: Km = Field(description="start chainage [km]")
    to_km: Km = Field(description="end chainage [km]")


class Station(_Model):
    """A station: name, chainage of the stopping point [km] and dwell time [s]."""

    name: Annotated[str, Field(min_length=1)]
    km: Km = Field(description="chainage of the stopping point [km]")
    dwell_s: NonNegative | None = Field(None, description="dwell time [s]; default line.dwell_s")


class GradientSegment(_Segment):
    """Constant gradient between two chainages, uphill positive in the up direction
    (increasing chainage); the down direction sees its negative."""

    gradient_permille: Annotated[float, Field(gt=-1000.0, lt=1000.0)] | None = None
    gradient_deg: Annotated[float, Field(gt=-45.0, lt=45.0)] | None = None

    @model_validator(mode="after")
    def _one(self) -> GradientSegment:
        if (self.gradient_permille is None) == (self.gradient_deg is None):
            raise ValueError("give exactly one of gradient_permille and gradient_deg")
        return self

    @property
    def sin_alpha(self) -> float:
        """sin(alpha) of the segment [-] (eq. 1-e), up direction."""
        if self.gradient_permille is not None:
            return math.sin(math.atan(self.gradient_permille / 1000.0))
        return math.sin(math.radians(self.gradient_deg or 0.0))

    @property
    def cos_alpha(self) -> float:
        """cos(alpha) of the segment [-] (eq. 1-c)."""
        return math.sqrt(1.0 - self.sin_alpha**2)


class SpeedLimit(_Segment):
    """Line speed limit between two chainages, both directions."""

    v_max_kmh: Positive | None = None
    v_max_mps: Positive | None = None

    @model_validator(mode="after")
    def _one(self) -> SpeedLimit:
        if (self.v_max_kmh is None) == (self.v_max_mps is None):
            raise ValueError("give exactly one of v_max_kmh and v_max_mps")
        return self

    @property
    def limit_mps(self) -> float:
        """The limit [m/s]."""
        return self.v_max_mps if self.v_max_mps is not None else (self.v_max_kmh or 0.0) / 3.6


class Curve(_Segment):
    """A curve of constant radius [m] (Roeckl's curve resistance, dynamics module)."""

    radius_m: Annotated[float, Field(gt=55.0)] = Field(description="curve radius [m]")


class Line(_Model):
    """A line: stations in chainage order (the up direction runs towards higher chainage),
    piecewise gradient and speed-limit profiles that cover it without gaps or overlaps, and
    optional curves. ``start_km`` and ``end_km`` default to the first and last station."""

    name: str | None = None
    start_km: Km | None = None
    end_km: Km | None = None
    dwell_s: NonNegative | None = Field(None, description="default dwell time [s]")
    stations: Annotated[list[Station], Field(min_length=2)]
    gradients: list[GradientSegment] | None = Field(
        None, description="gradient profile; default level track")
    speed_limits: list[SpeedLimit] | None = Field(
        None, description="speed limits; default only the train's maximum speed")
    curves: list[Curve] = Field(default_factory=list)

    @property
    def first_km(self) -> float:
        """Start of the line [km]."""
        return self.stations[0].km if self.start_km is None else self.start_km

    @property
    def last_km(self) -> float:
        """End of the line [km]."""
        return self.stations[-1].km if self.end_km is None else self.end_km

    def dwell_of(self, i: int) -> float:
        """Dwell time of station ``i`` [s]."""
        d = self.stations[i].dwell_s
        return float(self.dwell_s if d is None else d)  # checked by check_line

    @property
    def n_interstations(self) -> int:
        """Number of interstations (stations - 1)."""
        return len(self.stations) - 1


class LoadProfile(_Model):
    """Load factors per interstation in travel order, one list per direction."""

    up: list[LoadFactor] | None = None
    down: list[LoadFactor] | None = None


class Period(_Model):
    """A service period: clock window, headway and passenger load."""

    name: Annotated[str, Field(min_length=1)]
    start_hhmm: str = Field(description="start clock time 'HH:MM' (quoted in YAML)")
    end_hhmm: str = Field(description="end clock time 'HH:MM', up to '24:00'")
    headway_s: Annotated[float, Field(gt=0.0)] = Field(description="headway [s]")
    load_factor: LoadFactor = Field(0.0, description="load factor of capacity, everywhere")
    load_factors: LoadProfile | None = Field(
        None, description="load factor per interstation and direction (overrides load_factor)")

    @property
    def start_s(self) -> float:
        """Start as seconds after midnight [s]."""
        return parse_hhmm(self.start_hhmm)

    @property
    def end_s(self) -> float:
        """End as seconds after midnight [s]."""
        return parse_hhmm(self.end_hhmm)

    def load(self, direction: str, k: int) -> float:
        """Load factor on the ``k``-th interstation of a trip in ``direction``."""
        lf = getattr(self.load_factors, direction, None) if self.load_factors else None
        return self.load_factor if lf is None else lf[k]

    @property
    def duration_h(self) -> float:
        """Length of the period [h]."""
        return (self.end_s - self.start_s) / 3600.0


class Timetable(_Model):
    """Service pattern: periods in clock order, terminal turnaround, fleet time grid.

    ``mode: steady_state`` (default) gives each period's fleet over one headway, using that
    the timetable is periodic with the headway; ``mode: day`` gives the whole service day.
    """

    periods: Annotated[list[Period], Field(min_length=1)]
    turnaround_s: NonNegative = Field(description="minimum terminal turnaround time [s]")
    mode: Literal["steady_state", "day"] = "steady_state"
    time_step_s: Annotated[float, Field(gt=0.0, le=10.0)] = Field(
        1.0, description="step of the fleet time grid [s]")
    operating_margin_s: NonNegative = Field(
        0.0, description="margin added to the minimum station headway [s]")


class InterstationDriving(_Model):
    """Driving instructions for one interstation (the planner's levers)."""

    from_station: str
    to_station: str
    both_directions: bool = Field(True, description="apply to the reverse direction too")
    v_max_mps: Positive | None = Field(None, description="speed cap on this run [m/s]")
    coast_from_mps: Positive | None = Field(None, description="coast once this speed is reached")
    target_run_time_s: Positive | None = Field(
        None, description="coast from the point that gives this run time [s]")

    @model_validator(mode="after")
    def _one(self) -> InterstationDriving:
        if self.coast_from_mps is not None and self.target_run_time_s is not None:
            raise ValueError("give coast_from_mps or target_run_time_s, not both")
        return self


class Driving(_Model):
    """How trains are driven: minimum time under the envelopes unless told otherwise."""

    coast_from_mps: Positive | None = Field(None, description="default coasting speed [m/s]")
    remotor_below_mps: Positive | None = Field(
        None, description="while coasting, power again below this speed [m/s]")
    position_step_m: Annotated[float, Field(gt=0.0, le=20.0)] = Field(
        5.0, description="position step of the run integration [m]")
    interstations: list[InterstationDriving] = Field(default_factory=list)


class Rectifier(_Model):
    """Transformer and diode-rectifier data from which a substation's no-load voltage and
    equivalent source resistance are derived (paper Table I; ``essize.network``)."""

    secondary_voltage_v: Positive = Field(description="transformer secondary line voltage [V]")
    leakage_inductance_mh: NonNegative = Field(description="per-phase leakage L_s [mH]")
    winding_resistance_ohm: NonNegative = Field(0.0, description="per-phase resistance [Ohm]")
    frequency_hz: Positive = Field(50.0, description="AC frequency [Hz]")
    bridges: Annotated[int, Field(ge=1, le=4)] = Field(
        1, description="6-pulse bridges in parallel (2 = 12-pulse)")


class Reversible(_Model):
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


class RectifierRating(_Model):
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


class SubstationSite(_Model):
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


class Conductors(_Model):
    """Conductor resistances of one track [Ohm/km]."""

    positive_ohm_per_km: Positive = Field(description="conductor rail or overhead line")
    return_ohm_per_km: Positive = Field(description="running rails (return)")

    @property
    def loop_ohm_per_m(self) -> float:
        """Loop resistance per metre of one track [Ohm/m]."""
        return (self.positive_ohm_per_km + self.return_ohm_per_km) / 1e3


class EssSite(_Model):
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


class Supply(_Model):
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


class Scenario(_Model):
    """A load scenario: a kind of service day that recurs ``days_per_year`` times, with the
    timetable's passenger load factors scaled by ``load_factor_scale`` (1 = as given),
    substations ``out_of_service`` (an outage: the network runs without their sources;
    each one's ``bonds_tracks_when_out`` says whether its busbar still parallels the
    tracks) and any other ``changes`` (dotted keys, as ``--set``; e.g. a gradient
    variant). Sizing weighs each scenario by its days, so that one investment holds
    across all of them."""

    name: Annotated[str, Field(min_length=1)]
    days_per_year: Annotated[float, Field(gt=0.0, le=366.0)] = Field(
        description="service days a year of this kind [d/yr]")
    load_factor_scale: NonNegative = Field(
        1.0, description="multiplies every period's load factors [-]")
    out_of_service: list[Annotated[str, Field(min_length=1)]] = Field(
        default_factory=list, description="substations out of service (an N-1 outage)")
    changes: dict[str, Any] = Field(default_factory=dict,
                                    description="further dotted-key changes")


DEFAULT_SCENARIO = Scenario(name="base", days_per_year=365.0)

Alternative = Literal["none", "ess", "reversible", "both"]
ALTERNATIVES: tuple[Alternative, ...] = ("none", "ess", "reversible", "both")
Fraction = Annotated[float, Field(ge=0.0, le=1.0)]


# sourced in data/README.md ("Inverter and economics")
OM_PCT_DEFAULT = 2.5          # fixed O&M, % of capital a year (NREL ATB, battery storage)
EXPORT_PRICE_DEFAULT = 0.0553  # EUR/kWh: Belgian day-ahead yearly average 2018 (CREG)


class Technology(_Model):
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


class Inverter(_Model):
    """Reversible substation inverters (``sizing.inverter``); defaults in data/README.md."""

    cost_eur_per_kw: NonNegative = Field(340.0, description="capital cost [EUR/kW]")
    efficiency: Efficiency = Field(0.97, description="DC to AC [-]")
    life_years: Positive = Field(25.0, description="service life [yr]")
    om_cost_pct_per_year: NonNegative = Field(
        OM_PCT_DEFAULT, description="O&M, % of capital a year (default: as storage's, "
                                    "data/README.md)")


class Sizing(_Model):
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
    network_in_loop: list[Literal["ess", "reversible", "both"]] = Field(
        default_factory=lambda: ["reversible"],
        description="alternatives sized with the network simulation in the loop; the "
                    "others with the nearest-site picture and verified after (default: "
                    "reversible; storage in the loop is slow so far, see data/README.md)")

    @property
    def export_price(self) -> float:
        """Value of exported energy [EUR/kWh]."""
        return self.export_price_eur_per_kwh



class Study(_Model):
    """A whole study. Blocks for later stages are added here as they are built."""

    name: str | None = Field(None, description="a short name for reports")
    description: str | None = Field(None, description="free text")
    train: Train
    environment: Environment = Field(default_factory=Environment)
    run: Run | None = Field(None, description="a single run on the paper's trapezoid profile")
    line: Line | None = Field(None, description="stations, gradients, speed limits, curves")
    timetable: Timetable | None = Field(None, description="service periods and headways")
    driving: Driving = Field(default_factory=Driving)
    supply: Supply | None = Field(None, description="substation positions")
    scenarios: list[Scenario] | None = Field(
        None, description="load scenarios over the year (default: one, 365 days, as given)")
    sizing: Sizing | None = Field(None, description="ESS and inverter sizing")

    @property
    def scenario_list(self) -> list[Scenario]:
        """The scenarios, or the default one (the study as given, every day of the year)."""
        return list(self.scenarios) if self.scenarios else [DEFAULT_SCENARIO]


def parse_hhmm(text: str) -> float:
    """'HH:MM' or 'HH:MM:SS' -> seconds after midnight [s]; ValueError if malformed."""
    parts = text.split(":")
    if len(parts) not in (2, 3) or not all(re.fullmatch(r"[0-9]{1,4}", p) for p in parts):
        raise ValueError(f"expected a clock time 'HH:MM', got {text!r}")
    h, m, *sec = (int(p) for p in parts)
    total = h * 3600 + m * 60 + (sec[0] if sec else 0)
    if m > 59 or (sec and sec[0] > 59) or total > 24 * 3600:
        raise ValueError(f"expected a clock time between '00:00' and '24:00', got {text!r}")
    return float(total)


# --------------------------------------------------------------------------------------
# Consistency checks across keys (each returns every problem with its key path)


def _check_profile(segments: list, name: str, start: float, end: float,
                   contiguous: bool) -> list[Problem]:
    problems: list[Problem] = []
    prev_end = start
    for k, seg in enumerate(segments):
        path = f"line.{name}.{k}"
        if seg.to_km <= seg.from_km:
            problems.append(Problem(f"{path}.to_km", seg.to_km,
                                    f"greater than from_km = {seg.from_km}"))
        if seg.from_km < start - 1e-9 or seg.to_km > end + 1e-9:
            problems.append(Problem(path, MISSING, f"a segment inside the line "
                                    f"[{start}, {end}] km; got [{seg.from_km}, {seg.to_km}]"))
        if contiguous and abs(seg.from_km - prev_end) > 1e-9:
            kind = "gap" if seg.from_km > prev_end else "overlap"
            problems.append(Problem(f"{path}.from_km", seg.from_km,
                                    f"{prev_end} (the previous segment's end): a {kind} in "
                                    f"the {name} profile"))
        elif not contiguous and seg.from_km < prev_end - 1e-9:
            problems.append(Problem(f"{path}.from_km", seg.from_km,
                                    f">= {prev_end}: {name} must be in order and not overlap"))
        prev_end = max(prev_end, seg.to_km) if not contiguous else seg.to_km
    if contiguous and segments and abs(prev_end - end) > 1e-9:
        problems.append(Problem(f"line.{name}.{len(segments) - 1}.to_km", prev_end,
                                f"{end} (the end of the line): the {name} profile must cover "
                                "the whole line"))
    return problems


def check_line(line: Line) -> list[Problem]:
    """Stations in chainage order with unique names and dwell times; profiles covering the
    line without gaps or overlaps; curves inside it and apart."""
    problems: list[Problem] = []
    names: set[str] = set()
    for i, st in enumerate(line.stations):
        if st.name in names:
            problems.append(Problem(f"line.stations.{i}.name", st.name, "a unique station name"))
        names.add(st.name)
        if i and st.km <= line.stations[i - 1].km:
            problems.append(Problem(f"line.stations.{i}.km", st.km,
                                    f"a chainage above {line.stations[i - 1].km} "
                                    f"({line.stations[i - 1].name}): stations in order"))
        if st.dwell_s is None and line.dwell_s is None:
            problems.append(Problem(f"line.stations.{i}.dwell_s", MISSING,
                                    "a dwell time here or a default line.dwell_s"))
        if not (line.first_km - 1e-9 <= st.km <= line.last_km + 1e-9):
            problems.append(Problem(f"line.stations.{i}.km", st.km,
                                    f"a chainage inside the line [{line.first_km}, "
                                    f"{line.last_km}] km"))
    if line.first_km >= line.last_km:
        problems.append(Problem("line.end_km", line.last_km, f"above start_km {line.first_km}"))
        return problems
    for name, segs, contiguous in (("gradients", line.gradients, True),
                                   ("speed_limits", line.speed_limits, True),
                                   ("curves", line.curves, False)):
        if segs:
            problems += _check_profile(segs, name, line.first_km, line.last_km, contiguous)
    return problems


def check_timetable(tt: Timetable, line: Line | None) -> list[Problem]:
    """Clock times valid and periods in order without overlap; unique names; per-interstation
    load lists as long as the line has interstations; a line to run on."""
    problems: list[Problem] = []
    if line is None:
        problems.append(Problem("line", MISSING, "a line: block for the timetable to run on"))
    prev_end, prev_name, names = -1.0, "", set()
    for k, p in enumerate(tt.periods):
        path = f"timetable.periods.{k}"
        if p.name in names:
            problems.append(Problem(f"{path}.name", p.name, "a unique period name"))
        names.add(p.name)
        bad = [k for k in ("start_hhmm", "end_hhmm") if _bad_clock(getattr(p, k))]
        for key in bad:
            problems.append(Problem(f"{path}.{key}", getattr(p, key),
                                    "a clock time 'HH:MM' between '00:00' and '24:00'"))
        if bad:
            continue
        start, end = p.start_s, p.end_s
        if end <= start:
            problems.append(Problem(f"{path}.end_hhmm", p.end_hhmm,
                                    f"a time after start_hhmm {p.start_hhmm!r}"))
        if start < prev_end:
            problems.append(Problem(f"{path}.start_hhmm", p.start_hhmm,
                                    f"no earlier than the end of period {prev_name!r}: "
                                    "periods in clock order, not overlapping"))
        prev_end, prev_name = end, p.name
        if p.load_factors is not None and line is not None:
            for direction in ("up", "down"):
                lf = getattr(p.load_factors, direction)
                if lf is not None and len(lf) != line.n_interstations:
                    problems.append(Problem(f"{path}.load_factors.{direction}", lf,
                                            f"one load factor per interstation: "
                                            f"{line.n_interstations} values, got {len(lf)}"))
    return problems


def _bad_clock(text: str) -> bool:
    try:
        parse_hhmm(text)
    except ValueError:
        return True
    return False


def check_driving(driving: Driving, line: Line | None) -> list[Problem]:
    """Interstation instructions name adjacent stations of the line."""
    problems: list[Problem] = []
    if not driving.interstations:
        return problems
    if line is None:
        return [Problem("driving.interstations", MISSING, "a line: block")]
    index = {st.name: i for i, st in enumerate(line.stations)}
    for k, item in enumerate(driving.interstations):
        path = f"driving.interstations.{k}"
        for key in ("from_station", "to_station"):
            name = getattr(item, key)
            if name not in index:
                near = difflib.get_close_matches(name, list(index), n=1)
                hint = f" (did you mean {near[0]!r}?)" if near else ""
                problems.append(Problem(f"{path}.{key}", name, f"a station of the line{hint}"))
        a, b = index.get(item.from_station), index.get(item.to_station)
        if a is not None and b is not None and abs(a - b) != 1:
            problems.append(Problem(path, MISSING, f"adjacent stations; {item.from_station!r} "
                                    f"and {item.to_station!r} are not neighbours"))
    return problems


def check_supply(supply: Supply, line: Line | None) -> list[Problem]:
    """Substations inside the line, in chainage order, with unique names."""
    problems: list[Problem] = []
    names: set[str] = set()
    for k, sub in enumerate(supply.substations):
        path = f"supply.substations.{k}"
        if sub.name in names:
            problems.append(Problem(f"{path}.name", sub.name, "a unique substation name"))
        names.add(sub.name)
        if k and sub.km <= supply.substations[k - 1].km:
            problems.append(Problem(f"{path}.km", sub.km, "substations in chainage order"))
        if line is not None and not (line.first_km - 1e-9 <= sub.km <= line.last_km + 1e-9):
            problems.append(Problem(f"{path}.km", sub.km, f"a chainage inside the line "
                                    f"[{line.first_km}, {line.last_km}] km"))
    if supply.substations and not any(sub.in_service for sub in supply.substations):
        problems.append(Problem("supply.substations", [s.name for s in supply.substations],
                                "at least one substation in service"))
    for k, km in enumerate(supply.cross_bonds_km):
        path = f"supply.cross_bonds_km.{k}"
        if line is not None and not (line.first_km - 1e-9 <= km <= line.last_km + 1e-9):
            problems.append(Problem(path, km, f"a chainage inside the line "
                                    f"[{line.first_km}, {line.last_km}] km"))
        if km in supply.cross_bonds_km[:k]:
            problems.append(Problem(path, km, "a chainage not listed before"))
    sites = names | {st.name for st in line.stations} if line is not None else names
    for k, ess in enumerate(supply.ess):
        if ess.site not in sites:
            near = difflib.get_close_matches(ess.site, sorted(sites), n=1)
            hint = f" (did you mean {near[0]!r}?)" if near else ""
            problems.append(Problem(f"supply.ess.{k}.site", ess.site,
                                    f"a station or substation name{hint}"))
    return problems


def supply_warnings(study: Study) -> list[str]:
    """What a valid supply implies that an engineer should know, one message each (the
    CLI prints them on stderr; ``--json`` outputs carry them): a regeneration limit
    below a substation's no-load voltage means that no train can return energy into the
    line near that substation, and its chopper burns all it regenerates there."""
    sup = study.supply
    if sup is None or sup.regen_max_voltage_v is None:
        return []
    from essize.network import substation_source  # the derived U_d0 of every route

    above = []
    for k, sub in enumerate(sup.substations):
        if not sub.has_source or not sub.in_service:
            continue
        u0 = substation_source(sub)[0]
        if u0 > sup.regen_max_voltage_v:
            key = ("no_load_voltage_v" if sub.no_load_voltage_v is not None
                   else "rectifier_rating" if sub.rectifier_rating is not None
                   else "rectifier")
            above.append(f"supply.substations.{k} ({sub.name}: {u0:.1f} V from {key})")
    if not above:
        return []
    return [f"supply.regen_max_voltage_v = {sup.regen_max_voltage_v:g} V is below the "
            f"no-load voltage of {', '.join(above)}: a train cannot return energy into the "
            f"line there; its braking resistor burns all it regenerates unless other trains "
            f"take it at a line voltage of at most {sup.regen_max_voltage_v:g} V"]


def check_study(study: Study) -> list[Problem]:
    """Every cross-key check of a validated study (PyPSA-style consistency checks)."""
    problems: list[Problem] = []
    if study.line is not None:
        problems += check_line(study.line)
    if study.timetable is not None:
        problems += check_timetable(study.timetable, study.line)
    problems += check_driving(study.driving, study.line)
    if study.supply is not None:
        problems += check_supply(study.supply, study.line)
    if study.scenarios is not None and not problems:
        problems += check_scenarios(study)
    if study.sizing is not None:
        problems += check_sizing(study)
    return problems


def check_sizing(study: Study) -> list[Problem]:
    """Sites that exist, windows that make sense, alternatives without duplicates."""
    problems: list[Problem] = []
    sz = study.sizing
    stations = [s.name for s in study.line.stations] if study.line is not None else []
    subs = [s.name for s in study.supply.substations] if study.supply is not None else []
    if study.line is None or study.timetable is None or study.supply is None:
        problems.append(Problem("sizing", MISSING, "line:, timetable: and supply: blocks "
                                "(sizing works on the network's profiles)"))
    for key, allowed, what in (("ess_sites", stations + subs, "stations or substations"),
                               ("inverter_sites", subs, "substations")):
        for k, name in enumerate(getattr(sz, key) or []):
            if name not in allowed:
                close = difflib.get_close_matches(name, allowed, n=1)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                listed = ", ".join(allowed[:20]) + (", ..." if len(allowed) > 20 else "")
                problems.append(Problem(f"sizing.{key}.{k}", name, f"one of the {what}"
                                        f"{hint}: {listed}"))
        problems += _repeats(f"sizing.{key}", list(getattr(sz, key) or []), "")
    for k, tech in enumerate(sz.technologies or []):
        if tech.soc_min >= tech.soc_max:
            problems.append(Problem(f"sizing.technologies.{k}.soc_min", tech.soc_min,
                                    f"below soc_max = {tech.soc_max}"))
    problems += _repeats("sizing.technologies", [t.name for t in sz.technologies or []],
                         ".name")
    return problems + _repeats("sizing.alternatives", list(sz.alternatives), "")


def _repeats(path: str, names: list[str], suffix: str) -> list[Problem]:
    return [Problem(f"{path}.{k}{suffix}", name, "a name not listed before")
            for k, name in enumerate(names) if names.index(name) != k]


def check_scenarios(study: Study) -> list[Problem]:
    """Unique names, at most 366 days in all, and every scenario a valid study."""
    problems: list[Problem] = []
    scenarios = study.scenarios or []
    if not scenarios:
        problems.append(Problem("scenarios", [], "at least one scenario, or no scenarios key"))
    names = [sc.name for sc in scenarios]
    for k, sc in enumerate(scenarios):
        if names.index(sc.name) != k:
            problems.append(Problem(f"scenarios.{k}.name", sc.name, "a name not used before"))
    problems += _check_outages(study, scenarios)
    if problems:
        return problems
    total = sum(sc.days_per_year for sc in scenarios)
    if total > 366.0:
        problems.append(Problem("scenarios", total,
                                "days_per_year adding up to at most 366 days"))
    for k, sc in enumerate(scenarios):
        if any(key == "scenarios" or key.startswith("scenarios.") for key in sc.changes):
            problems.append(Problem(f"scenarios.{k}.changes", sorted(sc.changes),
                                    "changes to keys outside the scenarios block"))
            continue
        if sc.load_factor_scale != 1.0 and study.timetable is None:
            problems.append(Problem(f"scenarios.{k}.load_factor_scale", sc.load_factor_scale,
                                    "1.0 without a timetable: block (nothing to scale)"))
            continue
        try:
            scenario_study(study, sc)
        except ConfigError as exc:
            told: dict[str, list[Problem]] = {}
            for p in exc.problems:
                q = _scenario_problem(k, sc, p)
                told.setdefault(q.path, []).append(q)
            for same in told.values():   # one problem per key, the first cause
                q = same[0]
                more = f" (and {len(same) - 1} more)" if len(same) > 1 else ""
                problems.append(Problem(q.path, q.value, q.expected + more))
    return problems


def _check_outages(study: Study, scenarios: list[Scenario]) -> list[Problem]:
    """Every substation a scenario takes out of service exists, and is named once."""
    problems = []
    subs = [sub.name for sub in study.supply.substations] if study.supply else []
    for k, sc in enumerate(scenarios):
        for j, out in enumerate(sc.out_of_service):
            path = f"scenarios.{k}.out_of_service.{j}"
            if out not in subs:
                close = difflib.get_close_matches(out, subs, n=1)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                problems.append(Problem(path, out, f"a substation of supply.substations"
                                        f"{hint}: " + (", ".join(subs) or "there are none")))
            elif sc.out_of_service.index(out) != j:
                problems.append(Problem(path, out, "a substation not listed before"))
    return problems


def _scenario_problem(k: int, sc: Scenario, p: Problem) -> Problem:
    """A problem of a scenario's study, told at the scenario key that caused it."""
    for key in sc.changes:
        if p.path == key or p.path.startswith(key + "."):
            return Problem(f"scenarios.{k}.changes.{key}", sc.changes[key],
                           f"{p.expected} (at {p.path})" if p.path != key else p.expected)
    if sc.out_of_service and p.path.startswith("supply.substations"):
        return Problem(f"scenarios.{k}.out_of_service", list(sc.out_of_service),
                       f"an outage that leaves a valid supply, but {p.expected}")
    if sc.load_factor_scale != 1.0 and p.path.startswith("timetable.periods"):
        return Problem(f"scenarios.{k}.load_factor_scale", sc.load_factor_scale,
                       f"a scale that keeps every load factor valid, but {p.path} would be "
                       f"{p.value:.4g} ({p.expected})")
    return Problem(f"scenarios.{k}", sc.name, f"a scenario whose study is valid, but "
                   f"{p.path or '<study>'} = {p.value!r} is not {p.expected}")


def scenario_study(study: Study, scenario: Scenario) -> Study:
    """The study of one scenario: load factors scaled, changes applied, no scenarios
    block. ConfigError if the result is not a valid study (e.g. a load factor above 2)."""
    changes: dict[str, Any] = {"scenarios": None}
    if study.timetable is not None and scenario.load_factor_scale != 1.0:
        f = scenario.load_factor_scale
        periods = []
        for per in study.timetable.periods:
            d = per.model_dump(exclude_none=True)
            d["load_factor"] = per.load_factor * f
            if per.load_factors is not None:
                d["load_factors"] = {k: [x * f for x in v]
                                     for k, v in per.load_factors.model_dump(
                                         exclude_none=True).items()}
            periods.append(d)
        changes["timetable.periods"] = periods
    if scenario.out_of_service and study.supply is not None:
        out = set(scenario.out_of_service)
        changes["supply.substations"] = [
            {**sub.model_dump(exclude_none=True), "in_service": False} if sub.name in out
            else sub.model_dump(exclude_none=True) for sub in study.supply.substations]
    changes.update(scenario.changes)
    return study_with(study, changes)


# --------------------------------------------------------------------------------------
# Loading


# --------------------------------------------------------------------------------------
# YAML read safely: bounded nesting and alias expansion, YAML 1.2 floats, finite numbers

MAX_YAML_DEPTH = 64
"""Deepest nesting of mappings and lists a YAML study, plan, preset or ``--set`` value may
have [levels], aliases expanded (``train: [[[...]]]`` 65 levels deep is refused before
the tree is built; keys count as a level, the bundled studies need 7)."""

MAX_YAML_NODES = 100_000
"""Most YAML nodes (keys, values, list items) a document may expand to once every alias
(``*name``) is replaced by its anchor's content [-]: a guard against alias bombs
(``&a1 [*a0, *a0, ...]`` nested a few levels expands to billions). The bundled studies
have fewer than 1,000."""

MAX_INT_DIGITS = 30
"""Most digits an integer in a YAML file or a ``--set`` value may have [-] (Python refuses
to read more than 4,300; no quantity of a study needs more than a few)."""

MAX_FILE_BYTES = 16 * 1024 * 1024
"""Largest YAML file (study, plan, preset) read [bytes]; the bundled studies are < 10 kB."""

# YAML 1.2 (core schema) floats that YAML 1.1 reads as text: 1e3, 1e-9, -2.5E+4, 1.0e3
_YAML12_FLOAT = re.compile(
    r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9][0-9_]*)[eE][-+]?[0-9]+$")
_NON_FINITE_TEXT = frozenset({"nan", "inf", "+inf", "-inf", "infinity", "+infinity",
                              "-infinity", "+.inf", "-.inf", ".inf", ".nan"})
_NOT_FINITE = ("not a finite number (inf or nan; a number beyond about 1.8e308 is read as "
               "inf); expected a finite number")
_ASCII_INDEX = re.compile(r"[0-9]{1,18}")
_FLOAT_TAG = "tag:yaml.org,2002:float"
_INT_TAG = "tag:yaml.org,2002:int"
_MERGE_TAGS = frozenset({"tag:yaml.org,2002:merge", "tag:yaml.org,2002:value"})
_SURROGATE = re.compile("[\ud800-\udfff]")


class YamlLimitError(yaml.YAMLError):
    """A YAML document beyond :data:`MAX_YAML_DEPTH` or :data:`MAX_YAML_NODES`, found while
    it is composed (before any tree is built). ``path`` is the key path where it was found,
    ``line`` its 1-based line."""

    def __init__(self, problem: str, path: tuple[str, ...], mark: Any) -> None:
        self.problem = problem
        self.path = path
        self.line = mark.line + 1 if mark is not None else None
        super().__init__(problem)


class StudyLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` with limits, counted while the document is composed.

    Nesting deeper than ``max_depth`` levels, an alias that refers to its own anchor (a
    recursive structure) or more than ``max_nodes`` nodes once aliases are expanded raise
    :class:`YamlLimitError` at the node that exceeds the limit; the composed tree itself
    never holds an expanded alias, so the check costs memory in proportion to the text.
    Floats in YAML 1.2 form (``1e3``, ``1e-9``, ``-2.5E+4``), which YAML 1.1 reads as
    text, are read as floats. :func:`load_yaml_text` and :func:`parse_yaml_value` take
    the limits from the module's constants when called (a notebook or a server may raise
    them: ``essize.config.MAX_YAML_NODES = 1_000_000``).
    """

    max_depth: int = MAX_YAML_DEPTH
    max_nodes: int = MAX_YAML_NODES

    def __init__(self, stream: Any) -> None:
        super().__init__(stream)
        self._cost: dict[int, tuple[int, int]] = {}   # id(node) -> (expanded nodes, height)
        self._expanded = 0
        self._path: list[str] = []
        self.aliases = 0
        self.alias_lines: dict[tuple[str, ...], int] = {}   # key path of an alias -> its line

    def _limit(self, problem: str, mark: Any) -> YamlLimitError:
        path = tuple(self._path[:4]) + (("...",) if len(self._path) > 4 else ())
        return YamlLimitError(problem, path, mark)

    def compose_node(self, parent: Any, index: Any) -> Any:
        event = self.peek_event()
        if isinstance(parent, yaml.SequenceNode):
            part = str(index)
        elif isinstance(parent, yaml.MappingNode):
            part = str(index.value)[:40] if isinstance(index, yaml.ScalarNode) else "<key>"
        else:
            part = None
        if part is not None:
            self._path.append(part)
        depth = len(self._path) + 1
        if depth > self.max_depth:
            raise self._limit(f"YAML nested deeper than {self.max_depth} levels "
                              "(essize.config.MAX_YAML_DEPTH)", event.start_mark)
        node = super().compose_node(parent, index)
        if isinstance(event, yaml.AliasEvent):
            self.aliases += 1
            self.alias_lines[tuple(self._path)] = event.start_mark.line + 1
            cost = self._cost.get(id(node))
            if cost is None:
                raise self._limit(f"the alias *{event.anchor} refers to its own anchor "
                                  "(a recursive structure)", event.start_mark)
            size, height = cost
            if depth - 1 + height > self.max_depth:
                raise self._limit(f"YAML nested deeper than {self.max_depth} levels once "
                                  f"the alias *{event.anchor} is expanded "
                                  "(essize.config.MAX_YAML_DEPTH)", event.start_mark)
            self._expanded += size
        else:
            if isinstance(node, yaml.ScalarNode):
                size, height = 1, 1
            else:
                children = (node.value if isinstance(node, yaml.SequenceNode)
                            else [n for pair in node.value for n in pair])
                costs = [self._cost[id(c)] for c in children]
                size = 1 + sum(c[0] for c in costs)
                height = 1 + max((c[1] for c in costs), default=0)
            self._cost[id(node)] = (size, height)
            self._expanded += 1
        if self._expanded > self.max_nodes:
            raise self._limit(f"YAML expands to more than {self.max_nodes:,} nodes once its "
                              "aliases are expanded (essize.config.MAX_YAML_NODES)",
                              event.start_mark)
        if part is not None:
            self._path.pop()
        return node


StudyLoader.add_implicit_resolver(_FLOAT_TAG, _YAML12_FLOAT, list("-+0123456789."))


def _int_digits(text: str) -> int:
    """Digits of an integer as YAML writes it (sign, ``_``, ``:`` and base prefix dropped)."""
    body = text.strip().lstrip("+-").replace("_", "").replace(":", "").lower()
    if body[:2] in ("0x", "0o", "0b"):
        body = body[2:]
    return len(body)


def _shown(text: str) -> str:
    """A scalar as shown in a message: long ones shortened, with their length."""
    text = text.encode("utf-8", "backslashreplace").decode("utf-8")   # lone surrogates
    return text if len(text) <= 40 else f"{text[:20]}...({len(text):,} characters)"


def _scalar_problem(loader: StudyLoader, node: yaml.ScalarNode) -> str | None:
    """Why a scalar cannot be read (too many digits, a bad date, a lone surrogate), or None.

    Constructs the scalar (cached by the loader for :meth:`construct_document`)."""
    text = str(node.value)
    if node.tag == _INT_TAG and _int_digits(text) > MAX_INT_DIGITS:
        return (f"expected a number of at most {MAX_INT_DIGITS} digits "
                f"(essize.config.MAX_INT_DIGITS); this one has {_int_digits(text):,}")
    if node.tag in _MERGE_TAGS:   # ``<<: *base``: the constructor merges it
        return None
    try:
        value = loader.construct_object(node)
    except (ValueError, OverflowError, TypeError) as exc:
        return f"cannot read the value ({exc})"
    if isinstance(value, str):
        bad = _SURROGATE.search(value)
        if bad is not None:
            return (f"a text that can be written as UTF-8 (it holds the lone surrogate "
                    f"\\u{ord(bad.group()):04x})")
    return None


def _scan(loader: StudyLoader, node: yaml.Node, path: tuple[str, ...], lines: dict,
          problems: list[Problem], seen: set[int]) -> None:
    """Walk a composed tree once (an aliased node is entered at its first occurrence only):
    the 1-based line of every key path, duplicate keys and unusable scalars."""
    lines.setdefault(path, node.start_mark.line + 1)
    if id(node) in seen:
        return
    seen.add(id(node))
    if isinstance(node, yaml.ScalarNode):
        why = _scalar_problem(loader, node)
        if why is not None:
            problems.append(Problem(".".join(path), _shown(str(node.value)), why,
                                    node.start_mark.line + 1))
    elif isinstance(node, yaml.MappingNode):
        keys: set[str] = set()
        for key_node, value_node in node.value:
            key = str(key_node.value) if isinstance(key_node, yaml.ScalarNode) else "<key>"
            if isinstance(key_node, yaml.ScalarNode):
                why = _scalar_problem(loader, key_node)
                if why is not None:
                    problems.append(Problem(".".join((*path, _shown(key))), MISSING,
                                            f"a key that can be read: {why}",
                                            key_node.start_mark.line + 1))
                    continue
            if key in keys:
                problems.append(Problem(".".join((*path, key)), MISSING,
                                        "duplicate key (each key may appear once)",
                                        key_node.start_mark.line + 1))
            keys.add(key)
            lines[(*path, key)] = key_node.start_mark.line + 1
            _scan(loader, value_node, (*path, key), lines, problems, seen)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            _scan(loader, item, (*path, str(i)), lines, problems, seen)


def _unshare(value: Any) -> Any:
    """A copy of constructed YAML data in which no two places hold the same dict or list
    (an alias is constructed as the anchor's object; ``--set`` must change one place)."""
    if isinstance(value, dict):
        return {k: _unshare(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_unshare(v) for v in value]
    return value


def _load(text: str, base: tuple[str, ...] = ()
          ) -> tuple[Any, dict[tuple[str, ...], int], list[Problem]]:
    """Compose, check and construct one YAML document with :class:`StudyLoader`.

    Returns (data, lines, problems), data None for an empty document; ``problems``
    (duplicate keys, unusable scalars) empty means ``data`` is usable. Raises
    ``yaml.YAMLError`` (and its :class:`YamlLimitError`) for syntax errors and limits."""
    loader = StudyLoader(text)
    loader.max_depth, loader.max_nodes = MAX_YAML_DEPTH, MAX_YAML_NODES   # as set now
    loader._path = list(base)   # a --set value nests below its key
    try:
        node = loader.get_single_node()
        if node is None:
            return None, {}, []
        lines: dict[tuple[str, ...], int] = {}
        problems: list[Problem] = []
        _scan(loader, node, base, lines, problems, set())
        lines.update(loader.alias_lines)
        if problems:
            return None, lines, problems
        try:
            data = loader.construct_document(node)
        except (ValueError, OverflowError, TypeError) as exc:
            mark = node.start_mark
            return None, lines, [Problem(".".join(base), MISSING,
                                                f"cannot read the value ({exc})",
                                                mark.line + 1)]
        return (_unshare(data) if loader.aliases else data), lines, []
    finally:
        loader.dispose()


def check_regular_file(path: str | Path, option: str = "") -> Path:
    """Refuse at once a path that is not a regular file (a FIFO, device, socket or
    directory: reading one would block or never end).

    ``option`` is the key the path was given for (``--grid``, ``--cases``; empty for the
    study itself). Raises :class:`ConfigError` naming the path; a missing path raises
    ``FileNotFoundError`` so callers keep their own "not found" message.
    """
    path = Path(path)
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        raise
    except OSError as exc:
        raise ConfigError([Problem(option, str(path), f"cannot read the file ({exc.strerror})")]
                          ) from None
    if not stat.S_ISREG(mode):
        raise ConfigError([Problem(option, str(path), "cannot read the file: it is "
                                   f"{_file_kind(mode)}, not a regular file")]) from None
    return path


def _file_kind(mode: int) -> str:
    kinds = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
             (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
             (stat.S_ISSOCK, "a socket"))
    return next((name for test, name in kinds if test(mode)), "not a regular file")


def read_user_text(path: str | Path, option: str = "", *, encoding: str = "utf-8",
                   max_bytes: int | None = None) -> str:
    """The text of a file the user named, read safely: a FIFO, device or directory is
    refused before it is opened and again after (opened non-blocking, then checked, so a
    path swapped in between cannot block), a file over ``max_bytes`` (default
    :data:`MAX_FILE_BYTES`) is refused.

    Raises :class:`ConfigError` with ``option`` as key and the path as value: "file not
    found", "cannot read the file (...)".
    """
    path = Path(path)
    max_bytes = MAX_FILE_BYTES if max_bytes is None else max_bytes
    try:
        check_regular_file(path, option)
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except FileNotFoundError:
        raise ConfigError([Problem(option, str(path), "file not found")]) from None
    except OSError as exc:
        raise ConfigError([Problem(option, str(path),
                                   f"cannot read the file ({exc.strerror})")]) from None
    with os.fdopen(fd, "rb") as handle:
        try:
            info = os.fstat(handle.fileno())
            if not stat.S_ISREG(info.st_mode):
                raise ConfigError([Problem(option, str(path), "cannot read the file: it is "
                                           f"{_file_kind(info.st_mode)}, not a regular file")])
            raw = handle.read(min(info.st_size, max_bytes) + 1)
            while len(raw) <= max_bytes:                # a file that grew since fstat
                more = handle.read(1 << 16)
                if not more:
                    break
                raw += more
        except OSError as exc:
            raise ConfigError([Problem(option, str(path),
                                       f"cannot read the file ({exc.strerror})")]) from None
    if len(raw) > max_bytes:
        raise ConfigError([Problem(option, str(path), f"a file of at most {max_bytes:,} bytes "
                                   "(essize.config.MAX_FILE_BYTES)")])
    try:
        return raw.decode(encoding)
    except UnicodeDecodeError as exc:
        raise ConfigError([Problem(option, str(path),
                                   f"cannot read the file (not {encoding} text: {exc.reason} "
                                   f"at byte {exc.start})")]) from None


def load_yaml_text(text: str, name: str, what: str = "study",
                   blocks: str = "train:, environment:, run:, ...",
                   ) -> tuple[dict, dict[tuple[str, ...], int]]:
    """A YAML mapping read from ``text`` with :class:`StudyLoader`, and the 1-based line of
    every key path (``lines[("train", "mass_t")]``; list items by index, ``("a", "0")``).

    Raises :class:`ConfigError` (each problem with its line, ``name`` as source) for YAML
    syntax errors, the limits (:data:`MAX_YAML_DEPTH`, :data:`MAX_YAML_NODES`,
    :data:`MAX_INT_DIGITS`), non-finite numbers, duplicate keys, or a document that is not
    a mapping. ``what`` names the document in messages (study, plan, grid).
    """
    try:
        data, lines, problems = _load(text)
    except YamlLimitError as exc:
        raise ConfigError([Problem(".".join(exc.path), MISSING, exc.problem, exc.line, name)],
                          study=name, what=what) from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = mark.line + 1 if mark is not None else None
        problem = getattr(exc, "problem", None) or str(exc)
        raise ConfigError([Problem("", MISSING, f"YAML syntax error: {problem}", line, name)],
                          study=name, what=what) from None
    if problems:
        raise ConfigError([Problem(p.path, p.value, p.expected, p.line, name)
                           for p in problems], study=name, what=what)
    if not isinstance(data, dict):
        raise ConfigError([Problem("", type(data).__name__,
                                   f"the {what} must be a YAML mapping of blocks "
                                   f"({blocks})", 1, name)], study=name, what=what)
    return data, lines


def parse_yaml_value(raw: str, key: str, source: str = "--set") -> Any:
    """One value given on the command line (``--set KEY=RAW``, a sweep's cell), read as
    YAML with :class:`StudyLoader`: ``1e3`` is 1000.0, an empty text is None.

    Raises :class:`ConfigError` keyed ``key`` from ``source`` for a value that is not
    YAML, nests deeper than :data:`MAX_YAML_DEPTH` with the key, expands past
    :data:`MAX_YAML_NODES`, or holds an integer over :data:`MAX_INT_DIGITS` digits or a
    non-finite number.
    """
    if not raw.strip():
        return None
    base = tuple(key.split("."))
    try:
        value, _, problems = _load(raw, base)
    except YamlLimitError as exc:
        raise ConfigError([Problem(".".join(exc.path), _shown(raw), exc.problem,
                                   source=source)]) from None
    except yaml.YAMLError as exc:
        raise ConfigError([Problem(key, raw, f"a YAML value ({exc.__class__.__name__})",
                                   source=source)]) from None
    if problems:
        raise ConfigError([Problem(p.path, p.value, p.expected, source=source)
                           for p in problems])
    return value


# Keys that say the same thing in other units: a study gives one of each group.
ALTERNATIVE_KEYS: tuple[frozenset[str], ...] = (
    frozenset({"gradient_deg", "gradient_permille"}),
    frozenset({"max_speed_mps", "max_speed_kmh"}),
    frozenset({"v_max_mps", "v_max_kmh"}),
)


def parse_override(text: str) -> tuple[tuple[str, ...], Any]:
    """Split one ``--set dotted.key=value`` override into its key path and YAML value.

    Raises :class:`ConfigError` if the text has no ``=``, an empty key, or a value that is
    not valid YAML.
    """
    key, sep, raw = text.partition("=")
    key = key.strip()
    if not sep or not key or any(not part for part in key.split(".")):
        raise ConfigError([Problem(key or text, MISSING,
                                   "an override must look like dotted.key=value, e.g. "
                                   "--set train.mass_t=760", source="--set")])
    if len(key.split(".")) > MAX_YAML_DEPTH:
        raise ConfigError([Problem(_shown(key), MISSING, f"a key of at most {MAX_YAML_DEPTH} "
                                   "parts (essize.config.MAX_YAML_DEPTH)", source="--set")])
    return tuple(key.split(".")), parse_yaml_value(raw, key, "--set")


def set_path(data: dict, path: tuple[str, ...], value: Any,
             source: str = "--set") -> Problem | None:
    """Set ``data[path[0]][path[1]]... = value`` in place, creating missing mappings; a
    numeric part indexes into a list (``timetable.periods.1.headway_s``).

    A key that has an alternative spelling in other units (``ALTERNATIVE_KEYS``) replaces
    it, and an effort table its envelope keys (``essize.effort.REPLACES``). NumPy scalars
    are stored as plain Python numbers. Returns a Problem (and changes nothing) if the path
    runs through a value that is not a mapping.
    """
    node: Any = data
    for i, part in enumerate(path[:-1]):
        if isinstance(node, list):           # a list entry by its index: periods.0.name
            if not _index_ok(part, node):
                return Problem(_shown(".".join(path[: i + 1])), _shown(part),
                               _index_expected(node), source=source)
            child = node[int(part)]
        else:
            child = node.get(part)
            if child is None:
                child = node[part] = {}
        if not isinstance(child, dict | list):
            return Problem(".".join(path[: i + 1]), child,
                           "a mapping, so that sub-keys can be set", source=source)
        node = child
    return _set_last(node, path, value, source)


def _index_expected(node: list) -> str:
    """What a list index into ``node`` must be."""
    if not node:
        return "an index into a list, but the list is empty"
    return f"a list index from 0 to {len(node) - 1}, in digits 0-9"


def _index_ok(part: str, node: list) -> bool:
    """An index of ``node`` written in ASCII digits ('²'.isdigit() is True; int('²') fails)."""
    return _ASCII_INDEX.fullmatch(part) is not None and int(part) < len(node)


def _set_last(node: Any, path: tuple[str, ...], value: Any, source: str) -> Problem | None:
    """The last step of :func:`set_path`."""
    last = path[-1]
    if hasattr(value, "item") and getattr(value, "ndim", None) == 0:
        value = value.item()  # numpy scalar -> Python number
    if isinstance(node, list):
        if not _index_ok(last, node):
            return Problem(_shown(".".join(path)), _shown(last), _index_expected(node),
                           source=source)
        node[int(last)] = value
        return None
    for group in ALTERNATIVE_KEYS:
        if last in group:
            for other in group - {last}:
                node.pop(other, None)
    for other in REPLACES.get(last, ()) if value is not None else ():
        node.pop(other, None)  # an effort table replaces its envelope keys
    if value is None:  # null removes the key, so that its default applies
        node.pop(last, None)
        return None
    node[last] = value
    return None


def apply_overrides(data: dict, overrides: Iterable[str]) -> tuple[dict, set[tuple[str, ...]]]:
    """Return a copy of ``data`` with the ``--set`` overrides applied, and their key paths."""
    data = copy.deepcopy(data)
    paths: set[tuple[str, ...]] = set()
    problems: list[Problem] = []
    for text in overrides:
        try:
            path, value = parse_override(text)
        except ConfigError as exc:
            problems += exc.problems
            continue
        problem = set_path(data, path, value)
        if problem is None:
            paths.add(path)
        else:
            problems.append(problem)
    if problems:
        raise ConfigError(problems)
    return data, paths


def _annotation_models(annotation: Any) -> list[type[BaseModel]]:
    """The config models inside an annotation (``Run | None`` -> [Run])."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    found: list[type[BaseModel]] = []
    for arg in getattr(annotation, "__args__", ()) or ():
        found += _annotation_models(arg)
    return found


def _list_item(annotation: Any) -> Any:
    """The item annotation of a list annotation (``list[X] | None`` -> X)."""
    if getattr(annotation, "__origin__", None) is list:
        return annotation.__args__[0]
    for arg in getattr(annotation, "__args__", ()) or ():
        if getattr(arg, "__origin__", None) is list:
            return arg.__args__[0]
    return annotation


def _walk_loc(loc: Sequence[str | int], root: type[BaseModel] | None = None
              ) -> tuple[tuple[str, ...], type[BaseModel] | None]:
    """Clean a pydantic error location into the user's key path.

    Walks the location along the models: a part that is not a field of the current model but
    names one member of a union of models (pydantic's union tag) selects that member and is
    dropped; list indices and mapping keys are kept. Returns the path and the model that
    holds its last key (for listing the allowed keys of an unknown key).
    """
    ann: Any = root or Study
    out: list[str] = []
    parent: type[BaseModel] | None = root or Study
    for part in loc:
        key = str(part)
        if isinstance(part, int):            # a list index: go into the list's items
            out.append(key)
            ann = _list_item(ann)
            continue
        models = _annotation_models(ann)
        if len(models) > 1:
            tagged = [m for m in models if key in (m.__name__, _tag_of(m))]
            if tagged and not any(key in m.model_fields for m in models):
                ann = tagged[0]
                continue
        model = models[0] if len(models) == 1 else None
        out.append(key)
        parent = model
        if model is not None:
            field = model.model_fields.get(key)
            ann = field.annotation if field is not None else None
        else:
            args = getattr(ann, "__args__", ()) or ()
            ann = args[-1] if args else None  # list[X] -> X, dict[K, X] -> X
    return tuple(out), parent


def _tag_of(model: type[BaseModel]) -> str | None:
    """The discriminator value of a model in a tagged union (its ``kind`` literal), if any."""
    field = model.model_fields.get("kind")
    args = getattr(field.annotation, "__args__", ()) if field is not None else ()
    return str(args[0]) if len(args) == 1 else None


def _problems_from_validation(
    exc: ValidationError,
    lines: dict[tuple[str, ...], int],
    set_paths: set[tuple[str, ...]],
    source: str,
    set_label: str = "--set",
    root: type[BaseModel] | None = None,
) -> list[Problem]:
    """Every validation error as a Problem with its key path (below ``root``, default the
    Study), value, expectation and file line."""
    problems: list[Problem] = []
    seen: set[tuple[str, str]] = set()
    for err in exc.errors(include_url=False):
        loc, parent = _walk_loc(err["loc"], root)
        path = ".".join(loc)
        kind = err["type"]
        value = err.get("input", MISSING)
        if kind == "extra_forbidden":
            allowed = sorted(parent.model_fields) if parent else []
            near = difflib.get_close_matches(loc[-1], allowed, n=1)
            hint = f" (did you mean {near[0]!r}?)" if near else ""
            expected = f"unknown key{hint}; expected one of: {', '.join(allowed)}"
            if isinstance(value, dict | list):
                value = MISSING  # a whole unknown block is no use in the message
        elif kind == "missing":
            expected = "required key is missing"
            value = MISSING
        elif kind == "value_error":
            expected = str(err["msg"]).removeprefix("Value error, ")
            value = MISSING
        else:
            expected = _expectation(err)
        if (path, expected) in seen:
            continue
        seen.add((path, expected))
        line = next((lines[loc[:i]] for i in range(len(loc), 0, -1) if loc[:i] in lines), None)
        # an override at this key or above it supplied the value; one below it only took part
        from_set = any(loc[: len(p)] == p for p in set_paths)
        below = any(p[: len(loc)] == loc and p != loc for p in set_paths)
        if from_set and kind != "missing":
            problems.append(Problem(path, value, expected, None, set_label))
        elif below:
            problems.append(Problem(path, value, expected, line, f"{source} with {set_label}"))
        else:
            problems.append(Problem(path, value, expected, line, source))
    return problems


def _expectation(err: dict) -> str:
    ctx = err.get("ctx", {}) or {}
    kind = err["type"]
    bounds = {"greater_than": "> {gt}", "greater_than_equal": ">= {ge}",
              "less_than": "< {lt}", "less_than_equal": "<= {le}"}
    if kind in bounds:
        return "expected a number " + bounds[kind].format(**ctx)
    if kind == "finite_number" or (
            kind in {"float_type", "float_parsing", "int_type", "int_parsing"}
            and isinstance(err.get("input"), str)
            and err["input"].strip().lower() in _NON_FINITE_TEXT):
        return _NOT_FINITE
    if kind in {"float_type", "int_type", "int_from_float", "float_parsing", "int_parsing"}:
        want = "a whole number" if kind.startswith("int") else "a number"
        return f"expected {want}"
    if kind == "literal_error":
        return "expected one of " + str(ctx.get("expected", ""))
    if kind in {"model_type", "dict_type", "model_attributes_type"}:
        return "expected a mapping of keys"
    if kind == "string_type":
        if str(err["loc"][-1]).endswith("_hhmm"):
            return ("expected a clock time in quotes, e.g. '07:30' (YAML reads an unquoted "
                    "7:30 as the number 450)")
        return "expected a text string"
    return str(err["msg"]).lower()


def read_yaml(path: str | Path, what: str = "study",
              blocks: str = "train:, environment:, run:, ..."
              ) -> tuple[dict, dict[tuple[str, ...], int]]:
    """Read a YAML mapping safely (:func:`read_user_text`, :func:`load_yaml_text`), and the
    line of every key path.

    Raises :class:`ConfigError` for a missing or unreadable file, a FIFO, device or
    directory, YAML syntax errors, the limits (nesting, alias expansion, integer digits),
    non-finite numbers, duplicate keys, or a document that is not a mapping.
    """
    text = read_user_text(path)
    return load_yaml_text(text, str(path), what, blocks)


def validate_study(
    data: dict,
    *,
    overrides: Iterable[str] = (),
    lines: dict[tuple[str, ...], int] | None = None,
    source: str = "<dict>",
) -> Study:
    """Validate a study given as a plain dict (as from YAML), applying ``--set`` overrides."""
    try:
        data, set_paths = apply_overrides(data, overrides)
    except ConfigError as exc:
        raise ConfigError(exc.problems, study=source) from None
    try:
        data = resolve_presets(data)
    except ConfigError as exc:
        raise ConfigError([_locate(p, lines or {}, set_paths, source) for p in exc.problems],
                          study=source) from None
    try:
        study = Study.model_validate(data)
    except ValidationError as exc:
        problems = _problems_from_validation(exc, lines or {}, set_paths, source)
        raise ConfigError(problems, study=source) from None
    problems = check_study(study)
    if problems:
        raise ConfigError([_locate(p, lines or {}, set_paths, source) for p in problems],
                          study=source)
    return study


def _locate(problem: Problem, lines: dict[tuple[str, ...], int],
            set_paths: set[tuple[str, ...]], source: str) -> Problem:
    """Give a consistency problem its file line (or mark it as coming from --set)."""
    loc = tuple(problem.path.split(".")) if problem.path else ()
    if any(loc[: len(p)] == p for p in set_paths):
        return Problem(problem.path, problem.value, problem.expected, None, "--set")
    line = next((lines[loc[:i]] for i in range(len(loc), 0, -1) if loc[:i] in lines), None)
    return Problem(problem.path, problem.value, problem.expected, line, source)


def load_study(path: str | Path, overrides: Iterable[str] = ()) -> Study:
    """Read, override and validate a study file.

    Parameters
    ----------
    path : the YAML study file
    overrides : ``dotted.key=value`` strings (the CLI's ``--set``), validated like the file

    Raises
    ------
    ConfigError : every problem found, with key path, value, expectation and line
    """
    data, lines = read_yaml(path)
    return validate_study(data, overrides=overrides, lines=lines, source=str(path))


def data_dir() -> Path:
    """The reference data folder (``data/`` of the repository, bundled in the wheel)."""
    here = Path(__file__).resolve().parent
    for candidate in (here / "_bundled" / "data", here.parent / "data"):
        if candidate.is_dir():
            return candidate
    raise ConfigError([Problem("", "data", "the bundled data folder is missing from this "
                               "installation")])


def train_presets() -> list[str]:
    """Names of the rolling-stock presets in ``data/trains``."""
    return sorted(p.stem for p in (data_dir() / "trains").glob("*.yaml"))


def technology_presets() -> list[str]:
    """Names of the storage technology presets in ``data/technologies``."""
    return sorted(p.stem for p in (data_dir() / "technologies").glob("*.yaml"))


def _resolve_technologies(data: dict) -> dict:
    """``sizing.technologies: [{preset: NAME, ...}]`` -> the preset's keys, overridden by
    the study's own; no ``technologies`` key -> the supercapacitor preset."""
    sizing = data.get("sizing")
    if not isinstance(sizing, dict):
        return data
    techs = sizing.get("technologies", [{"preset": "supercapacitor"}])
    if not isinstance(techs, list):
        return data
    names = technology_presets()
    out, problems = [], []
    for k, tech in enumerate(techs):
        if not isinstance(tech, dict) or "preset" not in tech:
            out.append(tech)
            continue
        name = tech["preset"]
        if not isinstance(name, str) or name not in names:
            problems.append(Problem(f"sizing.technologies.{k}.preset", name,
                                    "one of the presets in data/technologies: "
                                    + ", ".join(names)))
            continue
        preset, _ = read_yaml(data_dir() / "technologies" / f"{name}.yaml")
        out.append({**preset, **{key: v for key, v in tech.items() if key != "preset"}})
    if problems:
        raise ConfigError(problems)
    return {**data, "sizing": {**sizing, "technologies": out}}


def resolve_presets(data: dict) -> dict:
    """Replace ``train: {preset: NAME, ...}`` (and each ``sizing.technologies`` entry with
    a ``preset``) by the preset's keys, the study's own keys taking precedence (so a study
    can override any preset value)."""
    data = _resolve_technologies(data)
    train = data.get("train")
    if not isinstance(train, dict) or "preset" not in train:
        return data
    name = train["preset"]
    names = train_presets()
    if not isinstance(name, str) or name not in names:
        raise ConfigError([Problem("train.preset", name, "one of the presets in data/trains: "
                                   + ", ".join(names))])
    preset, _ = read_yaml(data_dir() / "trains" / f"{name}.yaml")
    merged = {**preset, **{k: v for k, v in train.items() if k != "preset"}}
    merged = drop_replaced(merged, list(train))  # a study's effort table drops the envelope
    for group in ALTERNATIVE_KEYS:  # the study's spelling of a quantity wins
        given = group & set(train)
        if given:
            for other in group - given:
                merged.pop(other, None)
    return {**data, "train": merged}


def bundled_config(name: str) -> Path:
    """A study bundled with essize (``configs/NAME``, in the wheel under _bundled)."""
    here = Path(__file__).resolve().parent
    for candidate in (here / "_bundled" / "configs" / name, here.parent / "configs" / name):
        if candidate.is_file():
            return candidate
    raise ConfigError([Problem("", name, "the bundled study is missing from this "
                               "installation; pass a STUDY file")])


def default_study_path() -> Path:
    """The bundled paper case (the default of ``essize regen`` and ``essize paper``)."""
    return bundled_config("paper-case.yaml")


def default_run_study_path() -> Path:
    """The bundled default study of ``essize run``: the example metro, the whole
    pipeline from timetable to sizing."""
    return bundled_config("example-metro.yaml")


def study_with(study: Study, changes: dict[str, Any]) -> Study:
    """A copy of ``study`` with dotted-key changes (``{"train.mass_t": 760}``), validated
    like a study file (so a sweep can never build an impossible study). A value of None
    removes the key (its default applies)."""
    data = study.model_dump(exclude_none=True)
    if "train.preset" in changes:   # another preset is another train: start from it
        data["train"] = {}
    problems = []
    paths: set[tuple[str, ...]] = set()
    for key, value in changes.items():
        path = tuple(key.split("."))
        problem = set_path(data, path, value, source="change")
        if problem is not None:
            problems.append(problem)
        paths.add(path)
    name = study.name or "<study>"
    if problems:
        raise ConfigError(problems, study=name)
    data = resolve_presets(data)
    try:
        variant = Study.model_validate(data)
    except ValidationError as exc:
        problems = _problems_from_validation(exc, {}, paths, name, set_label="change")
        raise ConfigError(problems, study=name) from None
    problems = check_study(variant)
    if problems:
        raise ConfigError(problems, study=name)
    return variant
