"""The ``scenarios`` block: load and outage scenarios over the year."""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import Field

from essize.config.base import NonNegative, StrictModel


class Scenario(StrictModel):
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
