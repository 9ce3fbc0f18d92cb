"""Tractive- and braking-effort curves F(v) as rolling-stock data sheets give them.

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

The tables' keys and their validation are in :mod:`essize.config.effort_tables`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from essize.config.effort_tables import KMH, EffortPoint

if TYPE_CHECKING:
    from essize.config import Train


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


def traction_force_function(train: Train) -> Callable[[np.ndarray], np.ndarray]:
    """v [m/s] -> the largest tractive force at the wheel [N]: the train's
    ``tractive_effort_curve`` when given, else its envelope (``inf`` when unlimited)."""
    if train.tractive_effort_curve is not None:
        return EffortTable.from_points(train.tractive_effort_curve).force
    f_max, p_max = train.max_traction_force_n, train.max_traction_power_w
    return lambda v: envelope_force(v, f_max, p_max)


def electric_brake_force_function(train: Train) -> Callable[[np.ndarray], np.ndarray]:
    """v [m/s] -> the largest electric-brake force at the wheel [N] (a magnitude): the
    train's ``electric_brake_effort_curve`` when given, else its envelope (``inf`` when
    unlimited). Braking force beyond it is the friction brake's."""
    if train.electric_brake_effort_curve is not None:
        return EffortTable.from_points(train.electric_brake_effort_curve).force
    f_max, p_max = train.max_electric_brake_force_n, train.max_electric_brake_power_w
    return lambda v: envelope_force(v, f_max, p_max)


def traction_speed_cap_mps(train: Train) -> float:
    """The highest speed the drive reaches under power [m/s]: the last point's speed of a
    tractive table with ``beyond: zero`` (the force falls from F_n to 0 there, so the train
    holds v_n, traction balancing the resistance, as at a speed limit), else ``inf``."""
    curve = train.tractive_effort_curve
    if curve is None or curve[-1].beyond != "zero":
        return math.inf
    return curve[-1].speed_kmh * KMH


def traction_force_n(train: Train, v_mps: ArrayLike) -> np.ndarray:
    """The largest tractive force at the wheel at speed v [N] (table or envelope)."""
    return traction_force_function(train)(np.asarray(v_mps, dtype=float))


def electric_brake_force_n(train: Train, v_mps: ArrayLike) -> np.ndarray:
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
