"""The ``driving`` block: how trains are driven between stations."""

from __future__ import annotations

from typing import Annotated

from pydantic import Field, model_validator

from essize.config.base import Positive, StrictModel


class InterstationDriving(StrictModel):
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


class Driving(StrictModel):
    """How trains are driven: minimum time under the envelopes unless told otherwise."""

    coast_from_mps: Positive | None = Field(None, description="default coasting speed [m/s]")
    remotor_below_mps: Positive | None = Field(
        None, description="while coasting, power again below this speed [m/s]")
    position_step_m: Annotated[float, Field(gt=0.0, le=20.0)] = Field(
        5.0, description="position step of the run integration [m]")
    interstations: list[InterstationDriving] = Field(default_factory=list)
