"""The ``line`` block: stations, gradients, speed limits and curves by chainage."""

from __future__ import annotations

import math
from typing import Annotated

from pydantic import Field, model_validator

from essize.config.base import Km, NonNegative, Positive, StrictModel


class _Segment(StrictModel):
    """A stretch of line between two chainages [km]."""

    from_km: Km = Field(description="start chainage [km]")
    to_km: Km = Field(description="end chainage [km]")


class Station(StrictModel):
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


class Line(StrictModel):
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
