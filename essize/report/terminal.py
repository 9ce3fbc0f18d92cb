"""Reports: terminal tables (rich), CSV files and plots. The library computes; this module
only formats and writes."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd
from rich.console import Group
from rich.table import Table
from rich.text import Text

from essize import fmt
from essize.outputs import safe_name, write_file_atomic
from essize.regen import PHASES, RegenResult
from essize.report.decision import INVEST_MIN, verification_table

if TYPE_CHECKING:
    from essize.network import NetworkRun
    from essize.paper import PaperReproduction
    from essize.plans import PlanEvaluation
    from essize.profiles import ProfileResult
    from essize.sizing import SizingResult
    from essize.timetable import TimetableResult

SERIES_COLUMNS = ("t_s", "phase", "v_mps", "a_mps2", "force_n", "p_mech_kw",
                  "p_friction_kw", "p_elec_kw")


def regen_table(result: RegenResult, name: str) -> Group:
    """The three phases of a run: energy, peak power, duration, distance; share below."""
    t = Table(title=f"{name}: regenerative energy ({result.convention} convention)",
              title_justify="left")
    for col in ("phase", "energy [kWh]", "peak power [kW]", "time [s]", "distance [m]"):
        _column(t, col, col != "phase")
    if result.closed_form_kwh is not None:
        _column(t, "closed form [kWh]", True)
    for phase in PHASES:
        p = result.phases[phase]
        # the paper's precision (Table III: 4 decimals of kWh), with thousands separators
        row = [phase, f"{p.energy_kwh + 0.0:,.4f}", f"{p.peak_power_kw + 0.0:,.1f}",
               f"{p.duration_s:,.2f}", f"{p.distance_m:,.1f}"]
        if result.closed_form_kwh is not None:
            row.append(f"{result.closed_form_kwh[phase] + 0.0:,.4f}")
        t.add_row(*row)
    return Group(t, Text(_regen_caption(result)))


def _regen_caption(result: RegenResult) -> str:
    lines = [f"regenerated share E_braking / (E_powering + E_coasting + E_braking), "
             f"on magnitudes: {result.regen_share_pct:.2f} %",
             f"returned at the pantograph over the run: {result.regenerated_kwh:.4f} kWh; "
             f"friction braking: {result.friction_kwh:.4f} kWh"]
    if result.closed_form_rel_diff is not None:
        lines.append(f"numeric vs closed form (eq. 22/25): max relative difference "
                     f"{result.closed_form_rel_diff:.1e}")
    else:
        lines.append("closed forms not shown: an electric-brake limit is set "
                     "(eq. 22/25 do not cover it)")
    lines.append("energies signed: negative = returned to the supply")
    return "\n".join(lines)


def write_series_csv(series: pd.DataFrame, path: str | Path, option: str = "--csv") -> Path:
    """Write a run's time series to CSV atomically (no half-written file)."""
    cols = [c for c in SERIES_COLUMNS if c in series.columns]
    return write_file_atomic(path, lambda tmp: series[cols].to_csv(tmp, index=False,
                                                                    float_format="%.6g"),
                             option)


def _column(table: Table, header: str, numeric: bool, cells: list[str] | None = None) -> None:
    """A column whose header wraps (folds a long word) instead of being cut to "...", and
    whose numbers are never broken (its minimum width: its widest cell; a text column's at
    most 18 characters). The header is plain text (its "[unit]" is not rich markup)."""
    width = max((len(c) for c in cells), default=0) if cells else None
    if width is not None and not numeric:
        width = min(width, 18)
    table.add_column(Text(header), justify="right" if numeric else "left", overflow="fold",
                     min_width=width)


def _fmt(x: object, key: str | None = None) -> str:
    """One value for people (:func:`essize.fmt.number`)."""
    return fmt.number(x, key)


def paper_tables(rep: PaperReproduction) -> list[Table]:
    """Table III and the published claims, each beside essize's values in both
    conventions, with a verdict; the reasons for disagreements are numbered notes."""
    notes: list[str] = []

    def verdict(agrees: bool, note: str) -> str:
        if not note:
            return "agrees" if agrees else "DIFFERS"
        if note not in notes:
            notes.append(note)
        return f"{'agrees' if agrees else 'DIFFERS'} ({notes.index(note) + 1})"

    t3 = Table(title=Text("Table III: regenerated share E_regen / E_T [%], first to last "
                          "value of each range"), title_justify="left")
    for col in ("parameter", "published", "paper convention [%]", "physical convention [%]",
                "verdict"):
        _column(t3, col, False)
    for row in rep.table_iii.itertuples():
        t3.add_row(row.parameter, row.published,
                   f"{row.paper_first_pct:.2f} to {row.paper_last_pct:.2f}",
                   f"{row.physical_first_pct:.2f} to {row.physical_last_pct:.2f}",
                   verdict(row.agrees, row.note))
    from essize.paper import paper_study

    case = ("Table II case" if rep.study == paper_study()
            else "a VARIANT of the Table II case (--set): the published values are for Table II")
    t3.title = Text(f"{t3.title}; {case}")
    claims = Table(title=f"Published claims (docs/paper-notes.md; paper-notes N = its item N); "
                   f"{case}", title_justify="left")
    for col in ("claim", "where", "published", "paper", "physical", "unit", "verdict"):
        _column(claims, col, col in {"paper", "physical"})
    for row in rep.claims.itertuples():
        claims.add_row(row.claim, row.where, row.published, _fmt(row.paper),
                       _fmt(row.physical), row.unit, verdict(row.agrees, row.note))
    tables = [t3, claims]
    if not rep.circuit.empty:
        circuit = Table(title="Fig. 6 on the Section IV circuit: eq. 24 against the "
                        "single train simulated on the Table I network", title_justify="left")
        for col in ("quantity", "eq. 24", "circuit", "unit", "verdict"):
            _column(circuit, col, col in {"eq. 24", "circuit"})
        for row in rep.circuit.itertuples():
            circuit.add_row(row.quantity, "" if row.eq24 != row.eq24 else _fmt(row.eq24),
                            _fmt(row.circuit), row.unit,
                            row.note if row.agrees is None
                            else verdict(bool(row.agrees), row.note))
        tables.append(circuit)
    tables[-1].caption = "\n".join(f"({i}) {n}" for i, n in enumerate(notes, 1))
    tables[-1].caption_justify = "left"
    return tables


def _rows(table: Table, frame: pd.DataFrame, columns: dict[str, str]) -> Table:
    """The columns ``columns`` (key -> header) of ``frame``, each formatted by its key
    (:func:`essize.fmt.column`: the decimals of its quantity, noise as 0, "-" for NaN)."""
    cells = {key: fmt.column(frame[key].tolist(), key) for key in columns}
    missing = []
    for key, col in columns.items():
        numeric = pd.api.types.is_numeric_dtype(frame[key])
        _column(table, col, numeric, cells[key])
        if fmt.MISSING in cells[key] and frame[key].isna().any():
            missing.append(col)
    for i in range(len(frame)):
        table.add_row(*(cells[key][i] for key in columns))
    if missing:
        table.caption = (f"{fmt.MISSING}: not defined for that row ({', '.join(missing)})"
                         + (f"\n{table.caption}" if table.caption else ""))
        table.caption_justify = "left"
    return table


def _transposed(table: Table, frame: pd.DataFrame, columns: dict[str, str]) -> Table:
    """``frame``'s quantities ``columns`` (key -> label with unit) as rows, one column per
    period (its ``period`` column), each row formatted by its key
    (:func:`essize.fmt.column`)."""
    periods = [str(p) for p in frame["period"]]
    rows = {key: fmt.column(frame[key].tolist(), key) for key in columns}
    table.min_width = len(str(table.title or ""))      # the title on one line
    _column(table, "quantity", False, list(columns.values()))
    for p, k in zip(periods, range(len(periods)), strict=True):
        _column(table, p, True, [rows[key][k] for key in columns])
    for key, label in columns.items():
        table.add_row(Text(label), *rows[key])   # plain text: "[kWh/h]" is no markup
    if any(fmt.MISSING in cells for cells in rows.values()):
        table.caption = f"{fmt.MISSING}: no value (no train in service, or no rating given)"
        table.caption_justify = "left"
    return table


def _residual(x: float) -> str:
    """A relative residual of a balance: below the noise threshold as "< 1e-09"."""
    return f"< {fmt.NOISE_REL:g}" if abs(x) < fmt.NOISE_REL else f"{x:.1e}"


def timetable_tables(result: TimetableResult, period: str) -> list[Table]:
    """Periods; interstations and stations of one period."""
    periods = _rows(Table(title="Service periods", title_justify="left"), result.periods, {
        "name": "period", "start_hhmm": "from", "end_hhmm": "to", "headway_s": "headway [s]",
        "trains_in_service": "trains [-]", "trip_time_up_s": "trip up [s]",
        "trip_time_down_s": "trip down [s]", "min_headway_s": "min headway [s]",
        "regenerated_kwh_per_h": "regenerated [kWh/h]"})
    inter = result.interstations[result.interstations["period"] == period]
    runs = _rows(Table(title=f"Interstations, {period} (energies at the pantograph; braking "
                       "negative = returned)", title_justify="left"), inter, {
        "direction": "dir", "from": "from", "to": "to", "distance_m": "distance [m]",
        "run_time_s": "run [s]", "top_speed_mps": "top speed [m/s]", "mass_t": "mass [t]",
        "traction_kwh": "traction [kWh]", "braking_kwh": "braking [kWh]",
        "friction_kwh": "friction [kWh]"})
    st = result.stations[result.stations["period"] == period]
    stations = _rows(Table(title=f"Stations, {period}: energy returned on the run in, per "
                           "arriving train", title_justify="left"), st, {
        "station": "station", "km": "chainage [km]", "regenerated_kwh_up": "up [kWh]",
        "regenerated_kwh_down": "down [kWh]", "regenerated_kwh_per_h": "both [kWh/h]"})
    return [periods, runs, stations]


def write_timetable_outputs(result: TimetableResult, out_dir: str | Path) -> list[Path]:
    """Fleet time series (CSV, one per fleet), the tables (CSV) and a speed/power plot of
    the first period's up trip; written atomically into ``out_dir``."""
    from essize.outputs import atomic_dir
    from essize.plots import plot_trip

    out_dir = Path(out_dir)
    names = []
    with atomic_dir(out_dir) as tmp:
        for name, fleet in result.fleets.items():
            file = f"fleet_{safe_name(name)}.csv"       # a period's name: the user's text
            fleet.to_frame().to_csv(tmp / file, index=False, float_format="%.6g")
            names.append(file)
        for table in ("interstations", "stations", "periods"):
            getattr(result, table).to_csv(tmp / f"{table}.csv", index=False)
            names.append(f"{table}.csv")
        period = result.study.timetable.periods[0].name
        plot_trip(result.trips[(period, "up")], result.study, tmp / "trip_up.png",
                  f"{period}, up direction")
        names.append("trip_up.png")
    return [out_dir / n for n in names]


def profile_tables(result: ProfileResult) -> list[Table]:
    """Per period: energies and voltages; per site: recoverable surplus and peak; the
    energy balance over the day."""
    several = len(result.scenarios) > 1
    frame, unit = result.periods, "kWh/h"
    if result.single_run:          # the paper's single train: energies over the run
        frame = frame.copy()
        per_h = [c for c in frame.columns if c.endswith("_kwh_per_h")]
        frame[per_h] = frame[per_h].mul(frame["window_h"], axis=0)
        unit = "kWh"
    title = ("Network over the single run (energies in kWh over the run)"
             if result.single_run else "Network per period (per hour of service)")
    columns = {
        "substations_ac_kwh_per_h": f"substations, AC side [{unit}]",
        "regenerated_kwh_per_h": f"regenerated [{unit}]",
        "resistor_kwh_per_h": f"burnt in resistors [{unit}]",
        "burnt_share_pct": "burnt share of regenerated [%]",
        "losses_kwh_per_h": f"conductor losses [{unit}]",
        "curtailed_pct": "curtailed traction [% of traction]",
        # the highest substation load: against the ratings where there are, else in kW
        **({"max_substation_load_pct": "peak substation load [% of rating]",
            "max_substation_1min_load_pct": "peak 1-min substation load [% of rating]"}
           if frame["max_substation_load_pct"].notna().any()
           else {"max_substation_kw": "peak substation load [kW]"}),
        "min_train_voltage_v": "lowest train voltage [V]",
        "max_train_voltage_v": "highest train voltage [V]"}
    if several:
        columns = {"days_per_year": "days a year [d/yr]", **columns}
    # transposed, one table per scenario (quantities down, periods across): as wide as the
    # periods, not as the quantities, so it fits a terminal
    tables: list[Table] = []
    groups = frame.groupby("scenario", sort=False) if several else [(None, frame)]
    for scenario, part in groups:
        head = title if scenario is None else f"{title}: scenario {scenario}"
        tables.append(_transposed(Table(title=head, title_justify="left"), part, columns))
    summ = result.site_summary()
    wide = summ.pivot_table(index="site", columns="period", values="surplus_kwh_per_h",
                            sort=False)
    peak = summ.groupby("site", sort=False)["peak_surplus_kw"].max()
    weighted = " (scenarios weighted by their days)" if several else ""
    sites = Table(title=Text(f"Surplus a receptive device would absorb, per site [kWh/h]"
                             f"{weighted}"), title_justify="left")
    if result.single_run:
        wide = wide.mul(float(result.periods["window_h"].iloc[0]))
        sites = Table(title=Text("Surplus a receptive device would absorb, per site [kWh "
                                 "over the run]"), title_justify="left")
    per = "kWh" if result.single_run else "kWh/h"
    cols = [fmt.column(wide[p].astype(float).tolist(), "surplus_kwh_per_h")
            for p in wide.columns]
    peaks = fmt.column([float(peak[s]) for s in wide.index], "peak_surplus_kw")
    _column(sites, "site", False)
    for p, cells in zip(wide.columns, cols, strict=True):
        _column(sites, f"{p} [{per}]", True, cells)
    _column(sites, "peak [kW]", True, peaks)
    for i, site in enumerate(wide.index):
        sites.add_row(str(site), *(c[i] for c in cols), peaks[i])
    eb = result.annual.day_balance_kwh
    over = ("the run" if result.single_run else
            f"{'an average' if several else 'the'} service day")
    head = (f"Energy balance over {over} (burnt share {result.burnt_share_pct():.2f} % of "
            f"regenerated)")
    balance = Table(title=head, title_justify="left", min_width=len(head))  # title unwrapped
    keys = ("substations_ac_kwh", "returned_ac_kwh", "substation_losses_kwh",
            "substations_kwh", "trains_net_kwh", "losses_kwh", "resistor_kwh",
            "ess_charge_kwh", "ess_discharge_kwh")
    cells = [fmt.number(eb[k], k) for k in keys] + [
        _residual(eb["residual_relative"]), _residual(eb["residual_ac_relative"])]
    terms = ("substations, AC side [kWh]", "returned to AC [kWh]", "substation losses [kWh]",
             "substations, DC side [kWh]", "trains, net [kWh]", "conductor losses [kWh]",
             "burnt in resistors [kWh]", "ESS charge [kWh]", "ESS discharge [kWh]",
             "residual, DC side [-]", "residual, AC side [-]")
    _column(balance, "term", False, list(terms))
    _column(balance, "value", True, cells)
    for term, cell in zip(terms, cells, strict=True):
        balance.add_row(Text(term), cell)
    tables += [sites, balance]
    outages = [r for r in result.scenarios.itertuples() if r.out_of_service]
    if outages:
        out = Table(title="Outage scenarios (substations out of service)",
                    title_justify="left")
        for col in ("scenario", "days [d/yr]", "out of service", "tracks there"):
            _column(out, col, False)
        for r in outages:
            for o in r.out_of_service:
                out.add_row(str(r.scenario), fmt.number(r.days_per_year, "days_per_year"),
                            o["substation"],
                            "still bonded (busbar, feeder breakers closed)"
                            if o["tracks_bonded"] else "not bonded")
        tables.append(out)
    return tables


def write_profile_outputs(result: ProfileResult, out_dir: str | Path) -> list[Path]:
    """profiles.csv (scenario, site, period, t_s, surplus_kw, demand_kw), per-site and per-period
    summaries, both energy balances per average day and per scenario (energy_balance.csv:
    scenario "all" or its name, term, kwh_per_day), the network time series of every run,
    and plots; written atomically."""
    from essize.outputs import atomic_dir
    from essize.plots import plot_network

    out_dir = Path(out_dir)
    names = []
    with atomic_dir(out_dir) as tmp:
        result.profiles.to_csv(tmp / "profiles.csv", index=False, float_format="%.6g")
        result.summary().to_csv(tmp / "sites.csv", index=False)
        result.periods.to_csv(tmp / "periods.csv", index=False)
        balances = {"all": result.annual.day_balance_kwh,
                    **{str(n): result.scenario_balance(str(n))
                       for n in result.scenarios["scenario"]}}
        pd.DataFrame([{"scenario": n, "term": k, "kwh_per_day": v}
                      for n, eb in balances.items() for k, v in eb.items()]).to_csv(
            tmp / "energy_balance.csv", index=False)
        names += ["profiles.csv", "sites.csv", "periods.csv", "energy_balance.csv"]
        for key, run in result.runs.items():
            name = safe_name(key)       # "scenario/period", the user's names
            scenario = key.split("/")[0] if "/" in key else None
            network_frame(run).to_csv(tmp / f"network_{name}.csv", index=False,
                                      float_format="%.6g")
            plot_network(run, result, tmp / f"network_{name}.png", scenario)
            names += [f"network_{name}.csv", f"network_{name}.png"]
    return [out_dir / n for n in names]


def network_frame(run: NetworkRun) -> pd.DataFrame:
    """Per step: substation powers and voltages, trains' lowest and highest voltage,
    burnt, curtailed and lost power, ESS power (wide table)."""
    res = run.result
    cols: dict[str, object] = {"t_s": run.t_s}
    for k, name in enumerate(run.model.names):
        cols[f"{name} p_kw"] = res.p_sub_w[:, k] / 1e3
        cols[f"{name} p_ac_kw"] = res.p_sub_ac_w[:, k] / 1e3
        cols[f"{name} v"] = res.v_sub_v[:, k]
    active = np.isfinite(run.km)
    with np.errstate(all="ignore"):
        cols["train_v_min"] = np.where(active, res.v_train_v, np.inf).min(axis=1)
        cols["train_v_max"] = np.where(active, res.v_train_v, -np.inf).max(axis=1)
    cols["resistor_kw"] = res.p_resistor_w.sum(axis=1) / 1e3
    cols["curtailed_kw"] = res.p_curtailed_w.sum(axis=1) / 1e3
    cols["losses_kw"] = res.p_loss_w / 1e3
    if run.model.ess is not None:
        for k, name in enumerate(run.model.ess.names):
            cols[f"{name} p_kw"] = res.p_ess_w[:, k] / 1e3
            cols[f"{name} kwh"] = res.e_ess_j[:, k] / 3.6e6
    return pd.DataFrame(cols)


def rich_table(table: fmt.Table) -> Table:
    """A terminal table of an :class:`essize.fmt.Table` (its notes as the caption)."""
    t = Table(title=Text(table.title), title_justify="left")
    for i, col in enumerate(table.columns):
        _column(t, col, table.numeric[i], [r[i] for r in table.rows])
    for row in table.rows:
        t.add_row(*(Text(c) for c in row))
    if table.notes:
        t.caption = Text("\n".join(table.notes))
        t.caption_justify = "left"
    return t


def sizing_tables(result: SizingResult) -> list[Table]:
    """Per alternative: totals; per alternative and site with an investment: sizes,
    recovered energy, costs; the verification in the network."""
    alts = Table(title=f"Alternatives (best: {result.best}; burnt without devices "
                 f"{fmt.number(result.burnt_mwh_per_year, 'burnt_mwh_per_year')} MWh/yr)",
                 title_justify="left")
    keys = ("recovered_mwh_per_year", "capital_eur", "annualised_cost_eur",
            "annual_saving_eur", "net_benefit_eur", "npv_eur", "payback_years")
    frame = pd.DataFrame([{k: getattr(a, k) for k in keys} for a in
                          result.alternatives.values()])
    frame["payback_years"] = [np.nan if a.payback_years is None else a.payback_years
                              for a in result.alternatives.values()]
    cells = {k: fmt.column(frame[k].tolist(), k) for k in keys}
    _column(alts, "alternative", False)
    for k in keys:
        _column(alts, fmt.label(k), True, cells[k])
    for i, alt in enumerate(result.alternatives.values()):
        if alt.capital_eur <= 0:
            cells["payback_years"][i] = fmt.MISSING          # nothing to pay back
    for i, name in enumerate(result.alternatives):
        alts.add_row(name + (" (best)" if name == result.best else ""),
                     *(cells[k][i] for k in keys))
    notes = [f"{n}: {a.note}" for n, a in result.alternatives.items() if a.note]
    if fmt.MISSING in cells["payback_years"]:
        notes.insert(0, f"{fmt.MISSING} payback: no capital to pay back")
    if notes:
        alts.caption = "\n".join(notes)
        alts.caption_justify = "left"
    frame = result.table()
    if not frame.empty:
        frame = frame[(frame["energy_kwh"] >= INVEST_MIN) | (frame["power_kw"] >= INVEST_MIN)
                      | (frame["inverter_kw"] >= INVEST_MIN)]
    sites = Table(title="Sizes per alternative and site (sites with an investment)",
                  title_justify="left")
    if frame.empty:
        sites.add_column("no site gets a device in any alternative")
    else:
        _rows(sites, frame, {k: fmt.label(k) for k in (
            "alternative", "site", "energy_kwh", "power_kw", "inverter_kw",
            "recovered_mwh_per_year", "capital_eur", "annual_saving_eur")})
    tables = [alts, sites]
    v = result.verification
    ver = verification_table(v) if v is not None else None
    if ver is not None:
        tables.append(rich_table(ver))
    elif v is not None and v.get("note"):
        tables.append(Text(f"Verification in the network: {v['note']}"))
    s = result.solver
    tables.append(Text(f"solver {s['name']}: {s['problems']} programs, status "
                       f"{s['status']}, {fmt.number(s['iterations'])} iterations, "
                       f"{fmt.number(s['solve_time_s'], 'solve_time_s')} s solving, "
                       f"{fmt.number(s['build_time_s'], 'build_time_s')} s building"))
    return tables


def write_sizing_outputs(result: SizingResult, out_dir: str | Path) -> list[Path]:
    """sizes.csv (alternative, site, sizes, energies, costs), alternatives.csv,
    sizing.json and the plan of every alternative that invests (plans/NAME.yaml, for
    ``essize evaluate``); written atomically."""
    import json

    from essize.outputs import atomic_dir
    from essize.plans import plan_of, plan_yaml

    out_dir = Path(out_dir)
    names = ["sizes.csv", "alternatives.csv", "sizing.json"]
    with atomic_dir(out_dir) as tmp:
        result.table().to_csv(tmp / "sizes.csv", index=False, float_format="%.6g")
        for name, alt in result.alternatives.items():   # each plan that invests
            plan = plan_of(result.study, alt)
            if not plan.is_empty:
                (tmp / "plans").mkdir(exist_ok=True)
                (tmp / "plans" / f"{name}.yaml").write_text(plan_yaml(plan), encoding="utf-8")
                names.append(f"plans/{name}.yaml")
        d = result.to_dict()
        alts = pd.DataFrame([{"alternative": k, **{key: v for key, v in a.items()
                                                   if key != "sites"}}
                             for k, a in d["alternatives"].items()])
        alts.to_csv(tmp / "alternatives.csv", index=False, float_format="%.6g")
        (tmp / "sizing.json").write_text(json.dumps(d, indent=2, allow_nan=False) + "\n",
                                         encoding="utf-8")
    return [out_dir / n for n in names]


def evaluation_table(ev: PlanEvaluation, title: str) -> Table:
    """A plan's simulated energies and its economics (``essize evaluate``)."""
    t = Table(title=f"Plan {title} in the network", title_justify="left")
    t.add_column("quantity")
    t.add_column("value", justify="right")
    t.add_column("unit")
    rows = [("capital", ev.capital_eur, "EUR"),
            ("annualised cost", ev.annualised_cost_eur_per_year, "EUR/yr"),
            ("annual saving (AC side)", ev.annual_saving_eur_per_year, "EUR/yr"),
            ("net annual benefit", ev.net_benefit_eur_per_year, "EUR/yr"),
            ("NPV over the project life", ev.npv_eur, "EUR"),
            ("recovered: fall in energy drawn + returned", ev.recovered_mwh_per_year,
             "MWh/yr"),
            ("fall in energy drawn from the grid", ev.drawn_reduction_mwh_per_year, "MWh/yr"),
            ("returned by inverters", ev.returned_mwh_per_year, "MWh/yr"),
            ("delivered by the devices", ev.delivered_mwh_per_year, "MWh/yr"),
            ("fall in burnt energy", ev.burnt_reduction_mwh_per_year, "MWh/yr"),
            ("fall in conductor losses", ev.losses_reduction_mwh_per_year, "MWh/yr"),
            ("fall in substation losses", ev.substation_losses_reduction_mwh_per_year,
             "MWh/yr"),
            ("fall in curtailed traction", ev.curtailed_reduction_mwh_per_year, "MWh/yr"),
            ("saved by bonding the tracks at the ESS sites (not counted above)",
             ev.bonding_mwh_per_year, "MWh/yr"),
            ("discounted payback", ev.payback_years, "yr")]
    key = {"EUR": "x_eur", "EUR/yr": "x_eur_per_year", "MWh/yr": "x_mwh_per_year",
           "yr": "payback_years"}
    for label, value, unit in rows:
        t.add_row(label, fmt.number(value, key[unit]), unit)
    return t


def write_evaluation(ev: PlanEvaluation, out_dir: str | Path) -> list[Path]:
    """evaluation.json, evaluation.csv (one row) and plan.yaml; written atomically."""
    import json

    from essize.outputs import atomic_dir
    from essize.plans import plan_yaml

    out_dir = Path(out_dir)
    d = ev.to_dict()
    with atomic_dir(out_dir) as tmp:
        (tmp / "evaluation.json").write_text(json.dumps(d, indent=2, allow_nan=False) + "\n",
                                             encoding="utf-8")
        pd.DataFrame([{k: v for k, v in d.items() if not isinstance(v, dict)}]).to_csv(
            tmp / "evaluation.csv", index=False, float_format="%.6g")
        (tmp / "plan.yaml").write_text(plan_yaml(ev.plan), encoding="utf-8")
    return [out_dir / n for n in ("evaluation.json", "evaluation.csv", "plan.yaml")]
