"""The controllers' voltage thresholds of a plan's devices: the defaults a plan gets
(:func:`controller_thresholds`), the span they move in and their moves (the
network-consistent sizing chooses them: :mod:`essize.sizing.coupling`,
:mod:`essize.sizing.search`)."""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING

import numpy as np

from essize.config import Study
from essize.errors import Problem
from essize.network import NetworkModel

if TYPE_CHECKING:
    from essize.sizing.alternative import AlternativeResult

THRESHOLD_STEP = 0.1       # a threshold's move, of the span from U_0 to U_max [-]
# the controllers' voltage measurement error by default, of the nominal voltage [-]
# (data/README.md: twice the class-0.5 voltage transducers of EN 50463's energy meters)
TOLERANCE_SHARE = 0.01


def threshold_tolerance(study: Study) -> float:
    """The controllers' voltage measurement error [V]: ``sizing.threshold_tolerance_v``,
    or ``TOLERANCE_SHARE`` of the nominal voltage (7.5 V at 750 V)."""
    given = study.sizing.threshold_tolerance_v if study.sizing is not None else None
    if given is not None:
        return float(given)
    return TOLERANCE_SHARE * float(study.supply.nominal_voltage_v)


def offset_thresholds(thresholds: tuple[float, float, float], offset_v: float,
                      span: tuple[float, float]) -> tuple[float, float, float]:
    """The thresholds (ESS charge, ESS discharge, inverter on) [V] as a controller whose
    measurement reads ``offset_v`` high acts on them: each lower by ``offset_v`` (it acts
    when the true voltage is that much below its setting), held below U_max (above it a
    setting does nothing more than at U_max) and the discharge 1 V below the charge."""
    top = span[1]
    charge, discharge, on_v = (min(t - offset_v, top) for t in thresholds)
    return charge, min(discharge, charge - 1.0), on_v


def controller_thresholds(study: Study) -> tuple[float, float, float]:
    """Voltage thresholds of the verification's devices [V]: ESS charge, ESS discharge,
    inverter on. Defaults (an essize choice): charge and inverter at a quarter of the way
    from the highest substation no-load voltage to the trains' regeneration limit (above
    what the substations can produce, so only regenerated power is taken; below where
    trains start burning); discharge at the nominal voltage."""
    model = NetworkModel.from_study(study)
    u0 = float(np.max(model.u0_v))
    u_top = model.u_regen_max_v
    sz = study.sizing
    charge = sz.ess_charge_above_v or u0 + 0.25 * (u_top - u0)
    inverter = sz.inverter_on_voltage_v or u0 + 0.25 * (u_top - u0)
    discharge = sz.ess_discharge_below_v or study.supply.nominal_voltage_v
    return charge, min(discharge, charge - 1.0), inverter


def threshold_range(study: Study) -> tuple[float, float]:
    """The span the controller thresholds move in [V]: from the highest no-load voltage
    U_0 to the regeneration limit U_max."""
    model = NetworkModel.from_study(study)
    return float(np.max(model.u0_v)), float(model.u_regen_max_v)


ALLOW_BELOW_NO_LOAD = "--allow-below-no-load"   # the option that accepts a threshold below U_0


def threshold_problem(path: str, value: float | None, span: tuple[float, float],
                      allow_below_no_load: bool = False, *, upper_only: bool = False
                      ) -> Problem | None:
    """The problem of a controller threshold [V] outside the span it may take, [U_0, U_max]
    (:func:`threshold_range`), or None.

    Above U_max (the trains' regeneration limit) the trains' braking choppers burn the
    energy before the device takes any. Below U_0 (the highest substation no-load
    voltage) an inverter returns, and an ESS charging there stores, the rectifiers' own
    power from the AC side; that is refused unless ``allow_below_no_load``.
    ``upper_only``: a discharge threshold, which sits below U_0 by design (at the nominal
    voltage by default), is held to U_max only."""
    if value is None:
        return None
    u0, top = span
    if value > top:
        return Problem(path, value, f"at most the trains' regeneration limit U_max = "
                       f"{top:g} V (supply.regen_max_voltage_v): above it the trains' "
                       "braking choppers burn the energy before the device takes any")
    if value < u0 and not (upper_only or allow_below_no_load):
        return Problem(path, value, f"at least the highest substation no-load voltage U_0 = "
                       f"{u0:.1f} V: below it the device takes the rectifiers' own power "
                       f"(accepted, with a warning, by {ALLOW_BELOW_NO_LOAD})")
    return None


def below_no_load_warning(path: str, value: float, u0: float) -> str:
    """The warning for a threshold below U_0 accepted by ``--allow-below-no-load``."""
    return (f"{path} = {value:g} V is below the highest substation no-load voltage U_0 = "
            f"{u0:.1f} V: the device takes the rectifiers' own power as well as regenerated "
            "power, and its figures count both")


def sizing_thresholds(study: Study) -> list[tuple[str, float | None, bool]]:
    """The study's own controller thresholds as (key, value [V], upper_only):
    ``sizing.ess_charge_above_v``, ``sizing.ess_discharge_below_v`` (held to U_max only)
    and ``sizing.inverter_on_voltage_v``; empty without a sizing block."""
    sz = study.sizing
    if sz is None:
        return []
    return [("sizing.ess_charge_above_v", sz.ess_charge_above_v, False),
            ("sizing.ess_discharge_below_v", sz.ess_discharge_below_v, True),
            ("sizing.inverter_on_voltage_v", sz.inverter_on_voltage_v, False)]


def sizing_threshold_problems(study: Study, allow_below_no_load: bool = False
                              ) -> list[Problem]:
    """The study's own controller thresholds (:func:`sizing_thresholds`) within their span
    (:func:`threshold_problem`); none without a sizing or a supply block."""
    if study.supply is None or not study.supply.substations:
        return []
    span = threshold_range(study)
    found = [threshold_problem(key, value, span, allow_below_no_load, upper_only=upper)
             for key, value, upper in sizing_thresholds(study)]
    return [p for p in found if p is not None]


def threshold_trials(alt: AlternativeResult,
                     labels: dict[str, tuple[str | None, str | None]],
                     span: tuple[float, float], step: float) -> list[AlternativeResult]:
    """``alt`` with each threshold its devices use (inverter on; ESS charge, discharge)
    moved ``step`` [V] up and down, one at a time, and held to its range where the step
    would leave it (a threshold already at a bound is not tried beyond it): the inverter's
    on-voltage and the ESS's charge threshold between U_0 + 1 V and U_max - 1 V (below
    U_0 an inverter would return the rectifiers' own power), the discharge threshold at
    most 1 V below the charge threshold. (The net benefit often rises steeply towards
    U_0: on the tests' small line an inverter's on-voltage 0.5 V lower earned 1.3 % more,
    so a step that would cross the bound stops at it rather than not being taken.)"""
    u0, top = span
    uses_inv = any(sub is not None for sub, _ in labels.values())
    uses_ess = any(e is not None for _, e in labels.values())
    out = []
    for k in ([2] if uses_inv else []) + ([0, 1] if uses_ess else []):
        for sign in (1.0, -1.0):
            thr = list(alt.thresholds)
            lo, hi = (u0 + 1.0, top - 1.0) if k != 1 else (-math.inf, thr[0] - 1.0)
            moved = min(max(thr[k] + sign * step, lo), hi)
            if abs(moved - thr[k]) < 1e-9:
                continue
            thr[k] = moved
            out.append(dataclasses.replace(alt, thresholds=tuple(thr)))
    return out
