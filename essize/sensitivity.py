"""One-at-a-time sensitivity around a base case (the paper's Section V question for a whole
line): each ``--vary key=low:high`` is run at its low and high value with every other key
at the base; the swing of each result is ranked and drawn as a tornado."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd
from rich.table import Table

from essize.config import Study, parse_yaml_value, study_with
from essize.errors import ConfigError, Problem
from essize.progress import ProgressLike, prefixed

# the results whose swings are ranked (the first ranks the table)
OUTPUTS = ("regenerated_mwh_per_year", "burnt_mwh_per_year", "both_energy_kwh",
           "both_power_kw", "both_inverter_kw", "both_net_benefit_eur_per_year")


def parse_vary(items: list[str]) -> dict[str, tuple[Any, Any]]:
    """``key=low:high`` -> {key: (low, high)} (values read as YAML scalars)."""
    out: dict[str, tuple[Any, Any]] = {}
    problems = []
    for item in items:
        key, sep, rng = item.partition("=")
        low, colon, high = rng.partition(":")
        if not sep or not key or not colon or not low or not high:
            problems.append(Problem("--vary", item, "KEY=LOW:HIGH, e.g. "
                                    "train.mass_t=180:220"))
            continue
        try:       # as --set reads a value: 1e3 a number, non-finite ones refused
            lo = parse_yaml_value(low, key, "--vary")
            hi = parse_yaml_value(high, key, "--vary")
        except ConfigError:
            problems.append(Problem(f"--vary {key}", rng, "two finite numbers LOW:HIGH"))
            continue
        if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in (lo, hi)):
            problems.append(Problem(f"--vary {key}", rng, "two numbers LOW:HIGH"))
        elif key in out:
            problems.append(Problem(f"--vary {key}", rng, "each key varied once"))
        else:
            out[key] = (lo, hi)
    if problems:
        raise ConfigError(problems)
    if not out:
        raise ConfigError([Problem("--vary", [], "at least one KEY=LOW:HIGH")])
    return out


@dataclass(frozen=True)
class SensitivityResult:
    base: dict[str, Any]
    rows: pd.DataFrame      # key, low, high, and per output: low, high value and swing

    def ranked(self, output: str = OUTPUTS[0]) -> pd.DataFrame:
        return self.rows.sort_values(f"{output}_swing", key=abs, ascending=False)

    def to_dict(self) -> dict[str, Any]:
        return {"base": self.base, "ranked_by": OUTPUTS[0],
                "ranges": self.ranked().to_dict(orient="records")}


def sensitivity(base: Study, ranges: dict[str, tuple[Any, Any]], *, solver: str = "CLARABEL",
                progress: ProgressLike = None) -> SensitivityResult:
    """Run the base case and each key at its low and high value (sizing without
    verification); every variant is validated like a study file first, so a bad range
    fails before anything runs. ``progress`` (:mod:`essize.progress`; or a callable told
    the stage names): each run's stages, named ``[k/n] key = value: ...`` (``base case``
    for the first)."""
    from essize.pipeline import key_results

    variants = {(key, side): study_with(base, {key: value})
                for key, (lo, hi) in ranges.items() for side, value in (("low", lo),
                                                                         ("high", hi))}
    n = 1 + len(variants)
    ref = key_results(base, solver=solver, progress=prefixed(progress, f"[1/{n}] base case"))
    k = 1
    rows = []
    for key, (lo, hi) in ranges.items():
        row: dict[str, Any] = {"key": key, "low": lo, "high": hi}
        for side in ("low", "high"):
            k += 1
            step = prefixed(progress, f"[{k}/{n}] {key} = {lo if side == 'low' else hi}")
            res = key_results(variants[(key, side)], solver=solver, progress=step)
            for out in OUTPUTS:
                row[f"{out}_{side}"] = res.get(out)
        for out in OUTPUTS:
            if row[f"{out}_low"] is None or ref.get(out) is None:
                row[f"{out}_swing"] = 0.0
            else:
                row[f"{out}_swing"] = float(row[f"{out}_high"]) - float(row[f"{out}_low"])
        rows.append(row)
    return SensitivityResult({k: ref.get(k) for k in OUTPUTS}, pd.DataFrame(rows))


def sensitivity_table(result: SensitivityResult) -> list[Table]:
    """The base case, and the outputs at each input's low and high value, ranked; each
    figure formatted by its key (:func:`essize.fmt.number`)."""
    from rich.text import Text

    from essize import fmt

    t = Table(title=f"One-at-a-time sensitivity, ranked by the swing of "
              f"{fmt.label(OUTPUTS[0])}", title_justify="left")
    t.add_column("input")
    t.add_column("low : high", justify="right")
    for out in OUTPUTS:
        t.add_column(Text(f"{fmt.label(out)} low / high"), justify="right", overflow="fold")
    for row in result.ranked().to_dict(orient="records"):
        key = str(row["key"])
        leaf = key.rsplit(".", 1)[-1]
        t.add_row(key, f"{_num(row['low'], leaf)} : {_num(row['high'], leaf)}",
                  *(f"{_num(row[f'{o}_low'], o)} / {_num(row[f'{o}_high'], o)}"
                    for o in OUTPUTS))
    base = Table(title="Base case", title_justify="left")
    base.add_column("quantity")
    base.add_column("value", justify="right")
    for k, v in result.base.items():
        base.add_row(Text(fmt.label(k)), _num(v, k))
    return [base, t]


def _num(v: Any, key: str | None = None) -> str:
    """A figure for people (:func:`essize.fmt.number`, by its key); text as it is."""
    from essize import fmt

    if isinstance(v, int | float) or v is None:
        return fmt.number(v, key)
    return str(v)


def write_tornado(result: SensitivityResult, out_dir: str | Path) -> list[Path]:
    """sensitivity.csv and tornado.png (one panel per output, bars from low to high
    around the base), written atomically."""
    from essize.outputs import atomic_dir, check_replaceable
    from essize.plots import plot_tornado

    out_dir = Path(out_dir)
    check_replaceable(out_dir, "--out", "sensitivity.csv")  # an earlier one, or nothing
    with atomic_dir(out_dir, replace=True) as tmp:
        result.ranked().to_csv(tmp / "sensitivity.csv", index=False)
        plot_tornado(result, (*OUTPUTS[:2], OUTPUTS[5]), tmp / "tornado.png")
    return [out_dir / "sensitivity.csv", out_dir / "tornado.png"]
