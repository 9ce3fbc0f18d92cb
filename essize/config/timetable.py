"""The ``timetable`` block: service periods, headways, load factors and clock times."""

from __future__ import annotations

import re
from typing import Annotated, Literal

from pydantic import Field

from essize.config.base import LoadFactor, NonNegative, StrictModel


class LoadProfile(StrictModel):
    """Load factors per interstation in travel order, one list per direction."""

    up: list[LoadFactor] | None = None
    down: list[LoadFactor] | None = None


class Period(StrictModel):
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


class Timetable(StrictModel):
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
