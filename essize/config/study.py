"""The whole study: every block together."""

from __future__ import annotations

from pydantic import Field

from essize.config.base import StrictModel
from essize.config.driving import Driving
from essize.config.limits import DEFAULT_LIMITS, Limits
from essize.config.line import Line
from essize.config.scenarios import DEFAULT_SCENARIO, Scenario
from essize.config.sizing import Sizing
from essize.config.supply import Supply
from essize.config.timetable import Timetable
from essize.config.train import Environment, Run, Train


class Study(StrictModel):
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
    limits: Limits | None = Field(
        None, description="what the study may allocate (default: Limits())")

    @property
    def scenario_list(self) -> list[Scenario]:
        """The scenarios, or the default one (the study as given, every day of the year)."""
        return list(self.scenarios) if self.scenarios else [DEFAULT_SCENARIO]

    @property
    def limit(self) -> Limits:
        """The study's ``limits`` block, or the defaults."""
        return self.limits or DEFAULT_LIMITS
