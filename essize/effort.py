"""Tractive- and braking-effort curves F(v) as rolling-stock data sheets give them (issue #14).

A data sheet gives the tractive effort at the wheel as a table of (speed, force) points,
read as piecewise linear in speed; the electric brake likewise. A table starts at standstill
(0 km/h), its speeds rise strictly, its forces are >= 0, and it either covers the train's
maximum speed or its last point states the rule beyond it:

- ``beyond: constant_power``: F(v) = F_n v_n / v for v > v_n (the power of the last point
  held, the usual field-weakening region of a drive);
- ``beyond: zero``: F(v) = 0 for v > v_n.

Given, a table replaces the train's force/power envelope (``max_traction_force_kn`` and
``max_traction_power_kw``, or ``max_electric_brake_force_kn`` and
``max_electric_brake_power_kw``) in every stage; giving both is an error.

Keys carry their units (km/h, kN); inside the code every table is in SI (m/s, N)
(:class:`EffortTable`). The envelope the table replaces is

    F_max(v) = min(F_force, P_max / v)   [N]   (force limit up to the base speed, then power)

(Goodman 2008, paper ref. [10]; the form this tool used before the tables), so the functions
here return either, and the stages call them without asking which the train has.

This module depends on pydantic and essize.errors only (essize.config imports it).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Annotated, Any, Literal

import numpy as np
from numpy.typing import ArrayLike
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


@dataclass(frozen=True)
class EffortTable:
    """An effort table in SI: speeds [m/s] strictly rising from 0, forces [N] >= 0, and the
    rule above the last speed (``constant_power``, ``zero``, or ``hold``: the last force,
    for a table that covers the train's maximum speed, so it is never used above it)."""

    speed_mps: np.ndarray
    force_n: np.ndarray
    beyond: str = "hold"

    @classmethod
    def from_points(cls, points: Sequence[EffortPoint]) -> EffortTable:
        """The table of ``points`` (km/h, kN) in m/s and N."""
        return cls(np.array([p.speed_kmh * KMH for p in points]),
                   np.array([p.force_kn * 1e3 for p in points]),
                   points[-1].beyond or "hold")

    def force(self, v_mps: ArrayLike) -> np.ndarray:
        """F(v) [N]: linear interpolation between the points, v [m/s] >= 0; above the last
        point F_n v_n / v (constant_power), 0 (zero) or F_n (hold)."""
        v = np.asarray(v_mps, dtype=float)
        inside = np.interp(v, self.speed_mps, self.force_n)
        v_n, f_n = self.speed_mps[-1], self.force_n[-1]
        if self.beyond == "constant_power":
            out = f_n * v_n / np.maximum(v, v_n)
            return np.where(v > v_n, out, inside)
        if self.beyond == "zero":
            return np.where(v > v_n, 0.0, inside)
        return inside


def envelope_force(v_mps: ArrayLike, max_force_n: float, max_power_w: float) -> np.ndarray:
    """F_max(v) = min(F_force, P_max / v) [N]: the force limit up to the base speed
    P_max / F_force, then the power limit (Goodman 2008, paper ref. [10]); v [m/s] >= 0,
    ``inf`` limits for none. At standstill the force limit alone."""
    v = np.asarray(v_mps, dtype=float)
    return np.minimum(max_force_n, max_power_w / np.maximum(v, 1e-12))  # no 0-division


def traction_force_function(train: Any) -> Callable[[np.ndarray], np.ndarray]:
    """v [m/s] -> the largest tractive force at the wheel [N]: the train's
    ``tractive_effort_curve`` when given, else its envelope (``inf`` when unlimited)."""
    if train.tractive_effort_curve is not None:
        return EffortTable.from_points(train.tractive_effort_curve).force
    f_max, p_max = train.max_traction_force_n, train.max_traction_power_w
    return lambda v: envelope_force(v, f_max, p_max)


def electric_brake_force_function(train: Any) -> Callable[[np.ndarray], np.ndarray]:
    """v [m/s] -> the largest electric-brake force at the wheel [N] (a magnitude): the
    train's ``electric_brake_effort_curve`` when given, else its envelope (``inf`` when
    unlimited). Braking force beyond it is the friction brake's."""
    if train.electric_brake_effort_curve is not None:
        return EffortTable.from_points(train.electric_brake_effort_curve).force
    f_max, p_max = train.max_electric_brake_force_n, train.max_electric_brake_power_w
    return lambda v: envelope_force(v, f_max, p_max)


def traction_speed_cap_mps(train: Any) -> float:
    """The highest speed the drive reaches under power [m/s]: the last point's speed of a
    tractive table with ``beyond: zero`` (the force falls from F_n to 0 there, so the train
    holds v_n, traction balancing the resistance, as at a speed limit), else ``inf``."""
    curve = train.tractive_effort_curve
    if curve is None or curve[-1].beyond != "zero":
        return math.inf
    return curve[-1].speed_kmh * KMH


def traction_force_n(train: Any, v_mps: ArrayLike) -> np.ndarray:
    """The largest tractive force at the wheel at speed v [N] (table or envelope)."""
    return traction_force_function(train)(np.asarray(v_mps, dtype=float))


def electric_brake_force_n(train: Any, v_mps: ArrayLike) -> np.ndarray:
    """The largest electric-brake force at the wheel at speed v [N] (table or envelope)."""
    return electric_brake_force_function(train)(np.asarray(v_mps, dtype=float))


def sample_envelope(max_force_kn: float, max_power_kw: float, max_speed_kmh: float,
                    step_kmh: float = 1.0) -> list[dict[str, float]]:
    """Points ``{speed_kmh, force_kn}`` of the envelope min(F, P / v) every ``step_kmh``
    from 0 to ``max_speed_kmh`` with the base speed P / F among them (so that the linear
    table is the envelope at the points and its chords between them): a table for tests
    and benchmarks built from an envelope."""
    base_kmh = max_power_kw / max_force_kn / KMH
    speeds = sorted({*np.arange(0.0, max_speed_kmh, step_kmh).tolist(), max_speed_kmh,
                     *([base_kmh] if base_kmh < max_speed_kmh else [])})
    force = envelope_force(np.array(speeds) * KMH, max_force_kn * 1e3, max_power_kw * 1e3)
    return [{"speed_kmh": float(v), "force_kn": float(f) / 1e3}
            for v, f in zip(speeds, force, strict=True)]
