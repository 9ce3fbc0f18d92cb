"""The controllers' voltage thresholds of a plan's devices: the defaults a plan gets
(:func:`controller_thresholds`), the span they move in and their moves (the
network-consistent sizing chooses them: :mod:`essize.sizing.coupling`,
:mod:`essize.sizing.search`)."""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np

from essize.config import Study
from essize.network import NetworkModel

if TYPE_CHECKING:
    from essize.sizing.alternative import AlternativeResult

THRESHOLD_STEP = 0.1       # a threshold's move, of the span from U_0 to U_max [-]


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


def threshold_trials(alt: AlternativeResult,
                     labels: dict[str, tuple[str | None, str | None]],
                     span: tuple[float, float], step: float) -> list[AlternativeResult]:
    """``alt`` with each threshold its devices use (inverter on; ESS charge, discharge)
    moved ``step`` [V] up and down, one at a time, where it stays in range: the
    inverter's on-voltage and the ESS's charge threshold between U_0 + 1 V and U_max - 1
    V (below U_0 an inverter would return the rectifiers' own power), the discharge
    threshold at least 1 V below the charge threshold."""
    u0, top = span
    uses_inv = any(sub is not None for sub, _ in labels.values())
    uses_ess = any(e is not None for _, e in labels.values())
    out = []
    for k in ([2] if uses_inv else []) + ([0, 1] if uses_ess else []):
        for sign in (1.0, -1.0):
            thr = list(alt.thresholds)
            thr[k] += sign * step
            if (u0 + 1.0 <= thr[0] <= top - 1.0 and u0 + 1.0 <= thr[2] <= top - 1.0
                    and thr[1] <= thr[0] - 1.0):
                out.append(dataclasses.replace(alt, thresholds=tuple(thr)))
    return out
