"""Numbers and labels for people: one place for every table of every output (terminal
tables, report.html, report.md). CSV and JSON keep the snake_case keys and full precision;
only what a person reads goes through here.

The quantity of a value is read from its key's unit suffix (the project's rule: the unit in
every key, ``recovered_mwh_per_year``, ``capital_eur``, ``inverter_on_voltage_v``), and
sets how many decimals it gets:

- money totals (``_eur``, ``_eur_per_year``): whole euros;
- prices (``_eur_per_kwh``, ``_eur_per_kw``...): three significant digits;
- percentages (``_pct``), voltages (``_v``) and years (``_years``): one decimal;
- energies, powers and most other physical quantities: four significant digits, at most
  three decimals (``12.09 kWh``, ``2,226 kW``, ``96.69 MWh/yr``);
- a column of a table gets the decimals of its largest value, so that it lines up.

Thousands are separated by commas; halves round away from zero (1,234.5 -> 1,235); no
exponent notation for any magnitude below 1e15.
Numerical noise is shown as 0: a value whose magnitude is below :data:`NOISE_ABS` (in the
quantity's own unit) or below :data:`NOISE_REL` times the largest magnitude of its column
(round-off of the solvers and of the network's load flow, e.g. 3.9e-16 kWh/h of
surplus). NaN and None are shown as :data:`MISSING` ("-"), with the reason in a note
(:func:`format_frame`); a payback that never comes is shown as "never".
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from decimal import ROUND_HALF_UP, Decimal

import numpy as np
import pandas as pd

NOISE_ABS = 1e-9   # below this magnitude (in the quantity's unit) a value is noise: 0
NOISE_REL = 1e-9   # ... or below this fraction of the largest magnitude of its column
MISSING = "-"      # NaN or None
_HUGE = 1e15       # beyond this, exponent notation (no ordinary quantity gets there)

NOISE_NOTE = (f"Values below {NOISE_ABS:g} in their unit, or below {NOISE_REL:g} of the "
              f"largest value of their column, are numerical round-off and shown as 0. "
              f"'{MISSING}' marks a value that does not exist for that row (the reason is "
              f"given under the table).")


@dataclass(frozen=True)
class Unit:
    """How to show one quantity: its unit's text and its decimals (``decimals`` fixed, or
    ``sig`` significant digits and at most ``max_decimals``)."""

    text: str
    decimals: int | None = None
    sig: int = 4
    max_decimals: int = 3


_MONEY = Unit("EUR", decimals=0)
_PRICE = Unit("EUR/kWh", sig=3, max_decimals=4)
_PCT = Unit("%", decimals=1)
_V = Unit("V", decimals=1)
_YR = Unit("yr", decimals=1)
_COUNT = Unit("-", decimals=0)
_PLAIN = Unit("", sig=4, max_decimals=3)

# key suffix -> unit; the longest suffix that matches wins
UNITS: dict[str, Unit] = {
    "_eur": _MONEY,
    "_eur_per_year": Unit("EUR/yr", decimals=0),
    "_eur_per_yr": Unit("EUR/yr", decimals=0),
    "_eur_per_kwh": _PRICE,
    "_eur_per_mwh": Unit("EUR/MWh", sig=3, max_decimals=2),
    "_eur_per_kw": Unit("EUR/kW", sig=3, max_decimals=2),
    "_eur_per_kw_year": Unit("EUR/kW/yr", sig=3, max_decimals=2),
    "_eur_per_kwh_year": Unit("EUR/kWh/yr", sig=3, max_decimals=2),
    "_pct": _PCT,
    "_pct_per_year": Unit("%/yr", decimals=1),
    "_v": _V,
    "_kv": Unit("kV", sig=4, max_decimals=3),
    "_a": Unit("A", sig=4, max_decimals=1),
    "_ka": Unit("kA", sig=4, max_decimals=3),
    "_ohm": Unit("Ω", sig=4, max_decimals=4),
    "_ohm_per_km": Unit("Ω/km", sig=4, max_decimals=4),
    "_kwh": Unit("kWh"),
    "_mwh": Unit("MWh"),
    "_gwh": Unit("GWh"),
    "_kwh_per_h": Unit("kWh/h"),
    "_kwh_per_day": Unit("kWh/day"),
    "_kwh_per_year": Unit("kWh/yr"),
    "_mwh_per_year": Unit("MWh/yr"),
    "_kw": Unit("kW"),
    "_mw": Unit("MW"),
    "_w": Unit("W"),
    "_years": _YR,
    "_year": _YR,
    "_yr": _YR,
    "_h": Unit("h", sig=3, max_decimals=2),
    "_min": Unit("min", sig=3, max_decimals=1),
    "_s": Unit("s", sig=4, max_decimals=2),
    "_km": Unit("km", sig=4, max_decimals=3),
    "_m": Unit("m", sig=4, max_decimals=1),
    "_mps": Unit("m/s", sig=3, max_decimals=2),
    "_mps2": Unit("m/s²", sig=3, max_decimals=3),
    "_kmh": Unit("km/h", sig=3, max_decimals=1),
    "_n": Unit("N", sig=4, max_decimals=0),
    "_kn": Unit("kN", sig=4, max_decimals=2),
    "_t": Unit("t", sig=4, max_decimals=1),
    "_deg": Unit("°", sig=3, max_decimals=2),
    "_per_h": Unit("1/h", sig=3, max_decimals=2),
}

# keys without a unit suffix (older JSON keys of the sizing, counts)
KEY_UNITS: dict[str, Unit] = {
    "capital_cost": _MONEY,
    "annualised_cost": Unit("EUR/yr", decimals=0),
    "annual_saving": Unit("EUR/yr", decimals=0),
    "net_annual_benefit": Unit("EUR/yr", decimals=0),
    "iterations": _COUNT,
    "problems": _COUNT,
    "trains_in_service": _COUNT,
    "days_per_year": Unit("d/yr", sig=4, max_decimals=1),
    "residual_relative": _COUNT,
    "residual_ac_relative": _COUNT,
    "scale": Unit("-", sig=4, max_decimals=3),
    "hours": Unit("h", sig=3, max_decimals=2),
}

# explicit labels of known keys (the generic rule: words of the key, its unit in brackets)
LABELS: dict[str, str] = {
    "alternative": "Alternative", "site": "Site", "period": "Period",
    "scenario": "Scenario", "technology": "Technology", "quantity": "Quantity",
    "term": "Term", "note": "Note", "best": "Best alternative", "value": "Value",
    "unit": "Unit",
    "energy_kwh": "E [kWh]", "power_kw": "P [kW]", "inverter_kw": "Inverter [kW]",
    "recovered_mwh_per_year": "Recovered [MWh/yr]",
    "capital_eur": "Capital [EUR]", "capital_cost": "Capital [EUR]",
    "annualised_cost_eur": "Annualised cost [EUR/yr]",
    "annualised_cost": "Annualised cost [EUR/yr]",
    "annual_saving_eur": "Annual saving [EUR/yr]", "annual_saving": "Annual saving [EUR/yr]",
    "net_benefit_eur": "Net benefit [EUR/yr]", "net_annual_benefit": "Net benefit [EUR/yr]",
    "net_benefit_eur_per_year": "Net benefit [EUR/yr]",
    "npv_eur": "NPV [EUR]", "payback_years": "Payback [yr]",
    "netted_mwh_per_year": "Netted by other trains [MWh/yr]",
    "ess_charge_above_v": "ESS charge-above [V]",
    "ess_discharge_below_v": "ESS discharge-below [V]",
    "inverter_on_voltage_v": "Inverter on-voltage [V]",
    "simulated_mwh_per_year": "Simulated recovered [MWh/yr]",
    "predicted_mwh_per_year": "Predicted recovered [MWh/yr]",
    "simulated_net_benefit_eur_per_year": "Simulated net benefit [EUR/yr]",
    "predicted_net_benefit_eur_per_year": "Predicted net benefit [EUR/yr]",
    "difference_pct": "Difference, recovered [%]",
    "net_benefit_difference_pct": "Difference, net benefit [%]",
    "delivered_mwh_per_year": "Delivered by the devices [MWh/yr]",
    "predicted_burnt_reduction_mwh_per_year": "Predicted fall in burnt energy [MWh/yr]",
    "burnt_reduction_mwh_per_year": "Fall in burnt energy [MWh/yr]",
    "losses_reduction_mwh_per_year": "Fall in conductor losses [MWh/yr]",
    "substation_losses_reduction_mwh_per_year": "Fall in substation losses [MWh/yr]",
    "curtailed_reduction_mwh_per_year": "Fall in curtailed traction [MWh/yr]",
    "drawn_reduction_mwh_per_year": "Fall in energy drawn (AC) [MWh/yr]",
    "returned_mwh_per_year": "Returned by inverters [MWh/yr]",
    "predicted_peak_reduction_kw": "Predicted fall in metered peak [kW]",
    "metered_peak_reduction_kw": "Fall in metered peak [kW]",
    "iterations": "Iterations [-]",
    "regenerated_mwh_per_year": "Regenerated [MWh/yr]",
    "burnt_mwh_per_year": "Burnt in resistors [MWh/yr]",
    "burnt_share_pct": "Burnt share of regenerated [%]",
    "substations_mwh_per_year": "Substations, DC output [MWh/yr]",
    "substations_ac_mwh_per_year": "Substations, AC side [MWh/yr]",
    "substation_losses_mwh_per_year": "Substation losses [MWh/yr]",
    "losses_mwh_per_year": "Conductor losses [MWh/yr]",
    "run_regen_share_pct": "Regenerated share of the run [%]",
    "verification_difference_pct": "Verification difference, recovered [%]",
    "days_per_year": "Days a year [d/yr]",
    "hours": "Service hours a day [h]", "start_s": "Start [s of day]",
    "end_s": "End [s of day]", "window_h": "Simulated window [h]", "dt_s": "Time step [s]",
    "scale": "Window scale [-]",
    "substations_kwh_per_h": "Substations, DC output [kWh/h]",
    "substations_ac_kwh_per_h": "Substations, AC side [kWh/h]",
    "returned_ac_kwh_per_h": "Returned to AC [kWh/h]",
    "substation_losses_kwh_per_h": "Substation losses [kWh/h]",
    "losses_kwh_per_h": "Conductor losses [kWh/h]",
    "resistor_kwh_per_h": "Burnt in resistors [kWh/h]",
    "regenerated_kwh_per_h": "Regenerated [kWh/h]",
    "traction_kwh_per_h": "Traction [kWh/h]",
    "curtailed_kwh_per_h": "Curtailed traction [kWh/h]",
    "max_substation_kw": "Peak substation load [kW]",
    "max_substation_load_pct": "Peak substation load [% of rating]",
    "max_substation_1min_load_pct": "Peak 1-min substation load [% of rating]",
    "min_train_voltage_v": "Lowest train voltage [V]",
    "max_train_voltage_v": "Highest train voltage [V]",
    "curtailed_pct": "Curtailed share of traction [%]",
    "surplus_kwh_per_h": "Surplus [kWh/h]", "demand_kwh_per_h": "Demand [kWh/h]",
    "peak_surplus_kw": "Peak surplus [kW]",
    # energy balance terms (per average service day)
    "substations_kwh": "Substations, DC output [kWh]",
    "substations_ac_kwh": "Substations, AC side [kWh]",
    "returned_ac_kwh": "Returned to AC by inverters [kWh]",
    "substation_losses_kwh": "Substation losses [kWh]",
    "trains_net_kwh": "Trains, net (traction - regenerated) [kWh]",
    "losses_kwh": "Conductor losses [kWh]", "resistor_kwh": "Burnt in resistors [kWh]",
    "ess_charge_kwh": "ESS charge [kWh]", "ess_discharge_kwh": "ESS discharge [kWh]",
    "residual_relative": "Residual of the DC balance (relative) [-]",
    "residual_ac_relative": "Residual of the AC balance (relative) [-]",
    "kwh_per_day": "Per average service day [kWh]",
}

_WORDS = {"ess": "ESS", "ac": "AC", "dc": "DC", "npv": "NPV", "soc": "SoC", "pv": "PV",
          "ss": "SS", "en": "EN", "id": "ID", "inv": "inverter", "max": "max", "min": "min"}

ALTERNATIVE_NAMES = ("none", "ess", "reversible", "both")   # key prefixes of key_results

# label columns: text, no unit
LABEL_COLUMNS = frozenset({"alternative", "site", "period", "scenario", "technology",
                           "quantity", "term", "note", "best", "unit", "run", "status",
                           "error", "station", "direction", "from", "to", "parameter",
                           "name", "variant_id", "key", "claim", "where", "verdict"})


def unit_suffix(key: str) -> str | None:
    """The longest unit suffix of ``key`` (or None)."""
    best = None
    for suffix in UNITS:
        if key.endswith(suffix) and len(key) > len(suffix) and (
                best is None or len(suffix) > len(best)):
            best = suffix
    return best


def unit_of(key: str | None) -> Unit:
    """The unit (and decimals) of a key; a plain number for an unknown key."""
    if key is None:
        return _PLAIN
    key = str(key)
    if key in KEY_UNITS:
        return KEY_UNITS[key]
    suffix = unit_suffix(key)
    return UNITS[suffix] if suffix is not None else _PLAIN


def label(key: str) -> str:
    """A human label with the unit in brackets: ``recovered_mwh_per_year`` ->
    "Recovered [MWh/yr]", ``capital_eur`` -> "Capital [EUR]"; the explicit :data:`LABELS`
    first, else the key's words (acronyms in capitals) and its unit suffix's unit."""
    key = str(key)
    if key in LABELS:
        return LABELS[key]
    alt, _, rest = key.partition("_")
    if alt in ALTERNATIVE_NAMES and rest:
        return f"{alt}: {label(rest)}"
    suffix = unit_suffix(key)
    stem = key[: -len(suffix)] if suffix else key
    words = [_WORDS.get(w, w) for w in stem.replace("-", "_").split("_") if w]
    text = " ".join(words) if words else key
    text = text[:1].upper() + text[1:]
    unit = (KEY_UNITS[key].text if key in KEY_UNITS
            else UNITS[suffix].text if suffix else "")
    return f"{text} [{unit}]" if unit else text


def is_missing(value: object) -> bool:
    """None, NaN or pandas' NA."""
    if value is None:
        return True
    try:
        return bool(pd.isna(value))
    except (TypeError, ValueError):
        return False


def decimals(unit: Unit, scale: float) -> int:
    """Decimals of a value (or a column) whose largest magnitude is ``scale``."""
    if unit.decimals is not None:
        return unit.decimals
    if not math.isfinite(scale) or scale <= 0:
        return 0
    return int(min(max(unit.sig - 1 - math.floor(math.log10(scale)), 0), unit.max_decimals))


def number(value: object, key: str | None = None, *, scale: float | None = None,
           places: int | None = None) -> str:
    """``value`` for people (see the module docstring): thousands separators, the
    decimals of its quantity (from ``key``'s unit suffix), noise as 0, NaN and None as
    "-", a payback (``key`` ending in ``payback_years``) of None or infinity as "never".

    ``scale``: the largest magnitude of the value's column (noise is relative to it);
    ``places``: decimals to use (a column's; trailing zeros kept). Without ``places`` a
    single value drops trailing zeros of its significant digits (``0.15``, not
    ``0.150``). Strings pass through; booleans are "yes" / "no"; integers get separators.
    """
    never = key is not None and str(key).endswith("payback_years")
    if is_missing(value):
        return "never" if never else MISSING
    if isinstance(value, bool | np.bool_):
        return "yes" if value else "no"
    if isinstance(value, str):
        return value
    if isinstance(value, int | np.integer):
        return f"{int(value):,}"
    try:
        x = float(value)          # type: ignore[arg-type]
    except (TypeError, ValueError):
        return str(value)
    if math.isinf(x):
        return "never" if never else ("∞" if x > 0 else "-∞")
    unit = unit_of(key)
    if abs(x) < NOISE_ABS or (scale is not None and abs(x) < NOISE_REL * scale):
        x = 0.0
    if abs(x) >= _HUGE:
        return f"{x:.3e}"
    d = places if places is not None else decimals(unit, abs(x))
    # half away from zero on the shortest decimal form (1,234.5 -> 1,235; 2.675 -> 2.68)
    text = f"{Decimal(repr(x)).quantize(Decimal(1).scaleb(-d), rounding=ROUND_HALF_UP):,.{d}f}"
    if places is None and unit.decimals is None and "." in text:
        text = text.rstrip("0").rstrip(".")
    if text.startswith("-") and not any(c in "123456789" for c in text):
        text = text[1:]                       # no "-0", no "-0.00"
    return text


def column(values: Iterable[object], key: str | None = None) -> list[str]:
    """A column of values with the decimals of its largest magnitude (more where a smaller
    value would otherwise lose its first significant digit, up to the quantity's most) and
    noise relative to it (:func:`number`)."""
    values = list(values)
    finite = [abs(float(v)) for v in values
              if not is_missing(v) and not isinstance(v, str | bool | np.bool_)
              and isinstance(v, int | float | np.number) and math.isfinite(float(v))]
    scale = max(finite, default=0.0)
    unit = unit_of(key)
    shown = scale if scale >= NOISE_ABS else 0.0
    places = decimals(unit, shown) if shown > 0 else (unit.decimals or 0)
    small = [v for v in finite if v >= max(NOISE_ABS, NOISE_REL * scale)]
    if unit.decimals is None and small and min(small) < 1:
        # every value that is not noise keeps at least its first significant digit
        need = [-math.floor(math.log10(v)) for v in small]
        places = max([places, *(n for n in need if n <= unit.max_decimals)])
    def show(places: int) -> list[str]:
        return [number(v, key, scale=scale, places=places)
                if isinstance(v, float | np.floating) and not is_missing(v)
                and math.isfinite(v) else number(v, key, scale=scale) for v in values]

    out = show(places)
    floats = [i for i, v in enumerate(values) if isinstance(v, float | np.floating)]
    while unit.decimals is None and places > 0 and floats and all(
            out[i].endswith("0") and "." in out[i] for i in floats
            if out[i] not in (MISSING, "never", "∞", "-∞")):
        places -= 1                   # no trailing zeros that every value shares
        out = show(places)
    return out


# --------------------------------------------------------------------------------------
# tables


@dataclass
class Table:
    """A table for people: headers, rows of strings, which columns are numeric (right
    aligned), notes (the reasons for "-" and anything a reader needs)."""

    columns: list[str]
    rows: list[list[str]]
    numeric: list[bool]
    notes: list[str] = field(default_factory=list)
    title: str = ""

    def to_frame(self) -> pd.DataFrame:
        return pd.DataFrame(self.rows, columns=self.columns)

    def to_markdown(self) -> str:
        """A GitHub-flavoured Markdown table (numbers right aligned), notes below."""
        def esc(text: str) -> str:
            return str(text).replace("|", "\\|").replace("\n", " ")

        head = "| " + " | ".join(esc(c) for c in self.columns) + " |"
        rule = "|" + "|".join("---:" if n else ":---" for n in self.numeric) + "|"
        body = ["| " + " | ".join(esc(c) for c in row) + " |" for row in self.rows]
        text = "\n".join([head, rule, *body])
        return text + "".join(f"\n\n{esc(n)}" for n in self.notes)


def format_frame(frame: pd.DataFrame, *, title: str = "",
                 labels: Mapping[str, str] | None = None,
                 reasons: Mapping[str, str] | None = None) -> Table:
    """A :class:`Table` of ``frame``: each column formatted with :func:`column` by its
    key, headers as :func:`label` (or ``labels[key]``), "-" where a value is missing with
    ``reasons[key]`` (or a generic reason) in a note."""
    labels = labels or {}
    reasons = reasons or {}
    cols = [str(c) for c in frame.columns]
    cells = [column(frame[c].tolist(), c) for c in frame.columns]
    numeric = [pd.api.types.is_numeric_dtype(frame[c]) and not pd.api.types.is_bool_dtype(
        frame[c]) for c in frame.columns]
    heads = [labels.get(c, label(c)) for c in cols]
    why: dict[str, list[str]] = {}
    for c, head, col, raw in zip(cols, heads, cells, (frame[c] for c in frame.columns),
                                 strict=True):
        if any(v == MISSING for v in col) and raw.map(is_missing).any():
            why.setdefault(reasons.get(c, "not defined for that row"), []).append(head)
    notes = [f"'{MISSING}' in {' and '.join(heads)}: {reason}."
             for reason, heads in why.items()]
    rows = [list(r) for r in zip(*cells, strict=True)] if cells else []
    return Table(heads, rows, numeric, notes, title)


def key_value(items: Iterable[tuple[str, object]], *, title: str = "",
              reasons: Mapping[str, str] | None = None) -> Table:
    """A table of (key, value) pairs: Quantity, Value, Unit; each value with its key's
    decimals, the key's label without the unit (which has its own column)."""
    reasons = reasons or {}
    rows, notes = [], []
    for key, value in items:
        head = label(key)
        name, unit = (head[: head.rindex(" [")], head[head.rindex(" [") + 2:-1]) \
            if head.endswith("]") and " [" in head else (head, "")
        text = number(value, key)
        if text == MISSING:
            notes.append(f"'{MISSING}' for {name}: {reasons.get(key, 'not defined here')}.")
        rows.append([name, text, unit])
    return Table(["Quantity", "Value", "Unit"], rows, [False, True, False], notes, title)


def transpose(table: Table, first: str = "Quantity") -> Table:
    """Rows become columns: the first column's values become the headers (a table with
    many columns and few rows fits the page this way)."""
    heads = [first, *(row[0] for row in table.rows)]
    rows = [[col, *(row[i] for row in table.rows)]
            for i, col in enumerate(table.columns) if i > 0]
    return Table(heads, rows, [False, *([True] * len(table.rows))], list(table.notes),
                 table.title)
