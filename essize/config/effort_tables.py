"""The effort tables of a study's train, as keys: ``train.tractive_effort_curve`` and
``train.electric_brake_effort_curve``, each a table of (speed, force) points as
rolling-stock data sheets give them (speeds in km/h, forces at the wheel in kN).

A table starts at standstill (0 km/h), its speeds rise strictly, its forces are >= 0, and it
either covers the train's maximum speed or its last point states the rule beyond it
(``beyond: constant_power``: the power of the last point held; ``beyond: zero``). Given, a
table replaces the train's force/power envelope (``max_traction_force_kn`` and
``max_traction_power_kw``, or ``max_electric_brake_force_kn`` and
``max_electric_brake_power_kw``) in every stage; giving both is an error.

This module validates the keys only (pydantic and essize.errors); what a table means for the
train's force, F(v), is physics, in :mod:`essize.effort`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    ValidatorFunctionWrapHandler,
    WrapValidator,
)
from pydantic_core import PydanticCustomError

Beyond = Literal["constant_power", "zero"]
KMH = 1.0 / 3.6            # 1 km/h in m/s
TRACTIVE_KEY = "tractive_effort_curve"
BRAKE_KEY = "electric_brake_effort_curve"
TRACTION_ENVELOPE_KEYS = ("max_traction_force_kn", "max_traction_power_kw")
BRAKE_ENVELOPE_KEYS = ("max_electric_brake_force_kn", "max_electric_brake_power_kw")
#: the envelope keys each table replaces: a table given over a preset, by --set or by a
#: change drops them (``drop_replaced``, ``essize.config.set_path``)
REPLACES: dict[str, tuple[str, ...]] = {TRACTIVE_KEY: TRACTION_ENVELOPE_KEYS,
                                        BRAKE_KEY: BRAKE_ENVELOPE_KEYS}


class EffortPoint(BaseModel):
    """One row of an effort table: speed [km/h] and force at the wheel [kN]; on the last
    row only, ``beyond`` states the force above its speed."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)

    speed_kmh: Annotated[float, Field(ge=0.0)] = Field(description="speed v [km/h]")
    force_kn: Annotated[float, Field(ge=0.0)] = Field(
        description="force at the wheel F(v) [kN], >= 0")
    beyond: Beyond | None = Field(
        None, description="last point only: the force above its speed, constant_power "
        "(F = F_n v_n / v) or zero")


def _error(index: int, key: str, value: Any, message: str) -> dict:
    """A line error of pydantic at ``<index>.<key>`` of the table (so the Problem's key path
    is ``train.<curve>.<index>.<key>``). Messages stay lower case: the study's error report
    shows pydantic's custom messages lower-cased."""
    return {"type": PydanticCustomError("effort_curve", message), "loc": (index, key),
            "input": value}


def _raise(errors: list[dict]) -> None:
    if errors:
        raise ValidationError.from_exception_data("effort curve", errors)


def _number(x: Any) -> float | None:
    """A usable finite number of a raw row, else None (its own error is pydantic's)."""
    if isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x):
        return float(x)
    return None


def _rows(value: Sequence[Any]) -> list[tuple[float | None, float | None, Any]]:
    """(speed_kmh, force_kn, beyond) of each row, validated points or raw mappings."""
    rows: list[tuple[float | None, float | None, Any]] = []
    for item in value:
        if isinstance(item, EffortPoint):
            rows.append((item.speed_kmh, item.force_kn, item.beyond))
        elif isinstance(item, dict):
            rows.append((_number(item.get("speed_kmh")), _number(item.get("force_kn")),
                         item.get("beyond")))
        else:
            rows.append((None, None, None))
    return rows


def _table_errors(rows: list[tuple[float | None, float | None, Any]], starts: bool
                  ) -> list[dict]:
    """The table rules: first point at 0 km/h, speeds strictly rising, ``beyond`` on the
    last point only; ``starts``: a tractive table's force at standstill is > 0. Rows whose
    values are unusable are skipped (pydantic reports them)."""
    errors = []
    if not rows:
        return errors
    v0, f0, _ = rows[0]
    if v0 is not None and v0 != 0.0:
        errors.append(_error(0, "speed_kmh", v0,
                             "expected 0: a table starts at standstill (0 km/h)"))
    if starts and f0 is not None and f0 <= 0.0:
        errors.append(_error(0, "force_kn", f0, "expected a starting force > 0 at 0 km/h: "
                             "with none the train cannot start"))
    prev = v0
    for i in range(1, len(rows)):
        v = rows[i][0]
        if v is None:
            continue
        if prev is not None and not v > prev:
            errors.append(_error(i, "speed_kmh", v, f"expected a speed above the previous "
                                 f"point's {prev:g} km/h (speeds strictly rising)"))
        prev = v
    for i, (_, _, beyond) in enumerate(rows[:-1]):
        if beyond is not None:
            errors.append(_error(i, "beyond", beyond, "only the last point states the rule "
                                 "beyond the table (beyond: constant_power or zero)"))
    return errors


def _again(error: dict) -> dict:
    """A line error of pydantic's, as it can be raised again."""
    out = {"type": error["type"], "loc": tuple(error["loc"]), "input": error.get("input")}
    if error.get("ctx"):
        out["ctx"] = error["ctx"]
    return out


def _validate_table(value: Any, handler: ValidatorFunctionWrapHandler, starts: bool
                    ) -> list[EffortPoint]:
    """Validate the points, then the table rules; where points are bad, the rules are
    checked on the usable rows too, so that every problem is reported at once."""
    try:
        points = handler(value)
    except ValidationError as exc:
        if not isinstance(value, list | tuple):
            raise
        own = exc.errors()
        taken = {tuple(e["loc"]) for e in own}
        extra = [e for e in _table_errors(_rows(value), starts) if e["loc"] not in taken]
        if not extra:
            raise
        try:
            again = [_again(e) for e in own]
            ValidationError.from_exception_data("effort curve", again)
        except (KeyError, TypeError, ValueError):
            raise exc from None   # an error that cannot be raised again: pydantic's alone
        _raise(again + extra)
        raise
    _raise(_table_errors(_rows(points), starts))
    return points


def _check_tractive(value: Any, handler: ValidatorFunctionWrapHandler) -> list[EffortPoint]:
    return _validate_table(value, handler, starts=True)


def _check_brake(value: Any, handler: ValidatorFunctionWrapHandler) -> list[EffortPoint]:
    return _validate_table(value, handler, starts=False)


#: ``train.tractive_effort_curve``: at least two points, validated as a table
TractiveEffortCurve = Annotated[list[EffortPoint], Field(min_length=2),
                                WrapValidator(_check_tractive)]
#: ``train.electric_brake_effort_curve``: the same, with no starting force required
BrakeEffortCurve = Annotated[list[EffortPoint], Field(min_length=2),
                             WrapValidator(_check_brake)]


def check_train(train: Any) -> None:
    """The train-level rules of the tables (raised as pydantic line errors below ``train``):
    a table and the envelope it replaces not both given; a table covers the train's maximum
    speed or states the rule beyond its last point. Called by ``Train``'s model validator."""
    errors = []
    for key, envelope in REPLACES.items():
        points = getattr(train, key)
        if points is None:
            continue
        given = [k for k in envelope if getattr(train, k) is not None]
        if given:
            errors.append({"type": PydanticCustomError(   # shown as given, no value
                "value_error", "give {key} or {given}, not both: the table replaces the "
                "force/power envelope", {"key": key, "given": " and ".join(given)}),
                "loc": (key,), "input": points})
            continue
        last = points[-1]
        v_max_kmh = train.v_max_mps / KMH
        if last.beyond is None and last.speed_kmh < v_max_kmh - 1e-9:
            reach = (f"the train's maximum speed {v_max_kmh:g} km/h" if math.isfinite(v_max_kmh)
                     else "any speed (the train has no max_speed_kmh)")
            error = _error(len(points) - 1, "speed_kmh", last.speed_kmh,
                           f"expected a table reaching {reach}, or the rule beyond its last point "
                           "stated on it: beyond: constant_power or zero")
            errors.append({**error, "loc": (key, *error["loc"])})
    _raise(errors)


def drop_replaced(merged: dict, given: Sequence[str]) -> dict:
    """A preset merged with a study's train keys, without the preset's envelope keys where
    the study gives the table that replaces them (and not those keys itself). The other way
    round nothing is dropped: an envelope key over a preset's table is an error naming both
    (a table is the whole curve; one envelope key would not be), and ``null`` for the
    table removes it."""
    out = dict(merged)
    for key, envelope in REPLACES.items():
        if key in given:
            for k in envelope:
                if k not in given:
                    out.pop(k, None)
    return out
