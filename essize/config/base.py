"""Building blocks of the config models: the strict base model, constrained number types and
the keys with alternative spellings."""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field

Convention = Literal["physical", "paper"]
CONVENTIONS: tuple[Convention, ...] = ("physical", "paper")

Efficiency = Annotated[float, Field(gt=0.0, le=1.0)]
Positive = Annotated[float, Field(gt=0.0)]
NonNegative = Annotated[float, Field(ge=0.0)]


class StrictModel(BaseModel):
    """Base of all config models: strict types, no unknown keys, immutable, finite numbers."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)


def limit_si(value_k: float | None) -> float:
    """A limit given in kN or kW, in N or W; ``inf`` when not set."""
    return math.inf if value_k is None else value_k * 1e3


Km = Annotated[float, Field(ge=-1000.0, le=10000.0)]
LoadFactor = Annotated[float, Field(ge=0.0, le=2.0)]


Fraction = Annotated[float, Field(ge=0.0, le=1.0)]


# Keys that say the same thing in other units: a study gives one of each group.
ALTERNATIVE_KEYS: tuple[frozenset[str], ...] = (
    frozenset({"gradient_deg", "gradient_permille"}),
    frozenset({"max_speed_mps", "max_speed_kmh"}),
    frozenset({"v_max_mps", "v_max_kmh"}),
)
