"""The ``train``, ``environment`` and ``run`` blocks: rolling stock (the paper's Table II),
site constants and the single run on the paper's trapezoidal profile."""

from __future__ import annotations

import math
from typing import Annotated

from pydantic import Field, model_validator

from essize.config.base import Convention, Efficiency, NonNegative, Positive, StrictModel, limit_si
from essize.config.effort_tables import BrakeEffortCurve, TractiveEffortCurve, check_train


class Train(StrictModel):
    """Rolling stock: the paper's Table II keys, extended for line studies.

    ``mass_t`` is the tare (empty) mass; passengers add ``load factor x passenger_capacity x
    passenger_mass_kg``. Resistance is either the paper's (``rolling_resistance``,
    ``drag_coefficient``, ``frontal_area_m2``, eq. 1-c, 1-d) or Davis coefficients
    (``davis_a_n`` + ``davis_b_n_per_mps`` v + ``davis_c_n_per_mps2`` v^2), not both.
    Traction and electric-brake envelopes: a force limit up to a base speed, then a power
    limit (base speed = power / force), or effort tables F(v) as data sheets give them
    (``tractive_effort_curve``, ``electric_brake_effort_curve``:
    essize.config.effort_tables). Keys carry their units; SI values are properties.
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
        return limit_si(self.max_traction_force_kn)

    @property
    def max_traction_power_w(self) -> float:
        """Traction power limit [W]; ``inf`` when unlimited."""
        return limit_si(self.max_traction_power_kw)

    @property
    def max_electric_brake_force_n(self) -> float:
        """Electric-brake force limit [N]; ``inf`` when unlimited."""
        return limit_si(self.max_electric_brake_force_kn)

    @property
    def max_electric_brake_power_w(self) -> float:
        """Electric-brake power limit [W]; ``inf`` when unlimited."""
        return limit_si(self.max_electric_brake_power_kw)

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


class Environment(StrictModel):
    """Physical constants of the site."""

    air_density_kgpm3: Positive = Field(1.225, description="air density rho [kg/m^3]")
    gravity_mps2: Positive = Field(9.81, description="gravitational acceleration g [m/s^2]")


class Run(StrictModel):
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
