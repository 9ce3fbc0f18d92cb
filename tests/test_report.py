"""The report a planner forwards: numbers and labels for people (essize.fmt), the decision
paragraph first (essize.report.decision_text), report.html and report.md in their order,
no exponent notation, no noise, no NaN in any table, units in every header; on the small
three-station study of tests/test_sizing.py (one ESS site, about 2 s a run)."""

from __future__ import annotations

import io
import math
import re
from html.parser import HTMLParser
from pathlib import Path

import pandas as pd
import pytest
from hypothesis import given
from hypothesis import strategies as st

from essize import fmt

# --------------------------------------------------------------------------------------
# essize.fmt: hand-chosen values


@pytest.mark.parametrize(("value", "key", "text"), [
    (78867.31573861328, "capital_eur", "78,867"),
    (4862.110874168002, "net_benefit_eur_per_year", "4,862"),
    (-1361.6970752625057, "simulated_net_benefit_eur_per_year", "-1,362"),
    (96.69095487888285, "recovered_mwh_per_year", "96.69"),
    (41632.37, "regenerated_mwh_per_year", "41,632"),
    (12.09136725557171, "energy_kwh", "12.09"),
    (2225.864949434719, "power_kw", "2,226"),
    (0.5, "energy_kwh", "0.5"),
    (1234.5, "energy_kwh", "1,235"),               # halves away from zero
    (2.675, "energy_price_eur_per_kwh", "2.68"),   # on the decimal form, not binary
    (-0.5, "capital_eur", "-1"),
    (0.087, "energy_price_eur_per_kwh", "0.087"),
    (0.15, "export_price_eur_per_kwh", "0.15"),
    (5.832812639419431, "payback_years", "5.8"),
    (None, "payback_years", "never"),
    (math.inf, "ess_payback_years", "never"),
    (781.3297, "ess_charge_above_v", "781.3"),
    (750.0, "ess_discharge_below_v", "750.0"),
    (68.2938, "burnt_share_pct", "68.3"),
    (3.881e-16, "surplus_kwh_per_h", "0"),         # round-off: 0
    (-4.657e-13, "capital_eur", "0"),              # no "-0"
    (float("nan"), "max_substation_load_pct", "-"),
    (None, "difference_pct", "-"),
    (1234567.891, None, "1,234,568"),
    (16, "iterations", "16"),
    (True, None, "yes"),
    ("li-ion", "technology", "li-ion"),
])
def test_number_hand_chosen(value, key, text) -> None:
    assert fmt.number(value, key) == text


def test_column_lines_up_and_keeps_small_values() -> None:
    # the decimals of the largest, one more where a value would lose its first digit;
    # noise relative to the column is 0, NaN is "-"
    assert fmt.column([0.5, 12.09, 2225.9, 3.9e-16, float("nan")], "energy_kwh") == [
        "0.5", "12.1", "2,225.9", "0.0", "-"]
    assert fmt.column([5.27e-16, 5.118, 0.392, 78.29], "surplus_kwh_per_h") == [
        "0.00", "5.12", "0.39", "78.29"]
    # trailing zeros that every value shares are dropped; fixed decimals (V) are kept
    assert fmt.column([365.0, 248.0], "days_per_year") == ["365", "248"]
    assert fmt.column([750.0, 820.0], "max_train_voltage_v") == ["750.0", "820.0"]
    assert fmt.column([1e-7, 1000.0], "capital_eur") == ["0", "1,000"]
    assert fmt.column([4.0e-10 * 1e6, 1e6], "energy_kwh") == ["0", "1,000,000"]


@pytest.mark.parametrize(("key", "text"), [
    ("recovered_mwh_per_year", "Recovered [MWh/yr]"),
    ("capital_eur", "Capital [EUR]"),
    ("inverter_on_voltage_v", "Inverter on-voltage [V]"),
    ("capital_cost", "Capital [EUR]"),              # a JSON key without its unit
    ("net_annual_benefit", "Net benefit [EUR/yr]"),
    ("ess_capital_eur", "ess: Capital [EUR]"),      # per alternative (key_results)
    ("substations_ac_mwh_per_year", "Substations, AC side [MWh/yr]"),
    ("peak_dc_power_kw", "Peak DC power [kW]"),     # the generic rule
    ("soc_window_pct", "SoC window [%]"),
    ("site", "Site"),
])
def test_label(key: str, text: str) -> None:
    assert fmt.label(key) == text


@given(st.floats(1e-3, 1e12) | st.floats(-1e12, -1e-3),
       st.sampled_from([None, "capital_eur", "energy_kwh", "power_kw", "burnt_share_pct",
                        "recovered_mwh_per_year", "max_train_voltage_v", "payback_years",
                        "energy_price_eur_per_kwh", "peak_surplus_kw", "t_s"]))
def test_number_never_in_exponent_notation_and_reads_back(x: float, key: str | None
                                                          ) -> None:
    """Ordinary magnitudes: no "e" anywhere, and the text reads back (thousands
    separators removed) to the value within half its last shown digit."""
    text = fmt.number(x, key)
    assert "e" not in text.lower()
    assert re.fullmatch(r"-?\d{1,3}(,\d{3})*(\.\d+)?", text), text
    shown = float(text.replace(",", ""))
    places = len(text.split(".")[1]) if "." in text else 0
    assert abs(shown - x) <= 0.5 * 10.0 ** -places * (1 + 1e-9) + 1e-12 * abs(x)


@given(st.lists(st.floats(-1e9, 1e9, allow_nan=False), min_size=1, max_size=8),
       st.sampled_from(["energy_kwh", "capital_eur", "surplus_kwh_per_h", "difference_pct"]))
def test_column_has_one_number_of_decimals(values: list[float], key: str) -> None:
    cells = fmt.column(values, key)
    assert len(cells) == len(values)
    places = {len(c.split(".")[1]) if "." in c else 0 for c in cells}
    assert len(places) == 1
    assert not any("e" in c for c in cells)
    assert not any(c.startswith("-") and not c.strip("-0.,") for c in cells)   # no "-0"


def test_format_frame_headers_and_missing_notes() -> None:
    import pandas as pd

    frame = pd.DataFrame({"site": ["A", "B"], "energy_kwh": [1234.5, 3.9e-16],
                          "max_substation_load_pct": [float("nan"), 88.39]})
    t = fmt.format_frame(frame, reasons={"max_substation_load_pct": "no rating"})
    assert t.columns == ["Site", "E [kWh]", "Peak substation load [% of rating]"]
    assert t.rows == [["A", "1,235", "-"], ["B", "0", "88.4"]]   # half away from zero
    assert t.numeric == [False, True, True]
    assert t.notes == ["'-' in Peak substation load [% of rating]: no rating."]
    md = t.to_markdown().splitlines()
    assert md[:3] == ["| Site | E [kWh] | Peak substation load [% of rating] |",
                      "|:---|---:|---:|", "| A | 1,235 | - |"]


# --------------------------------------------------------------------------------------
# the report of a small study


def _small(**sizing) -> dict:
    from tests.test_sizing import small_line_data

    d = small_line_data()
    d["sizing"].update(sizing)
    return d


@pytest.fixture(scope="module")
def small_run():
    from essize.config import validate_study
    from essize.pipeline import run_study

    return run_study(validate_study(_small()))


@pytest.fixture(scope="module")
def small_report(small_run, tmp_path_factory) -> Path:
    from essize.report.document import write_run

    out = tmp_path_factory.mktemp("report") / "r"
    write_run(small_run, out)
    return out


def test_decision_states_the_plan_and_its_figures(small_run) -> None:
    from essize.report.decision import decision_text, devices_thresholds

    sz = small_run.sizing
    assert sz.best == "ess"
    alt = sz.alternatives["ess"]
    b = alt.sites["B"]
    charge, discharge, _ = devices_thresholds(sz, "ess")
    v = sz.verification
    text = decision_text(small_run)
    assert text.startswith("Build wayside energy storage (alternative 'ess'): ESS at 1 "
                           "site: B (supercapacitor ")
    share = 100 * alt.recovered_mwh_per_year / sz.burnt_mwh_per_year
    for fact in (f"{fmt.number(float(b.energy_kwh.sum()), 'energy_kwh')} kWh",
                 f"{fmt.number(float(b.power_kw.sum()), 'power_kw')} kW",
                 f"charging above {fmt.number(charge, 'x_v')} V",
                 f"discharging below {fmt.number(discharge, 'x_v')} V",
                 f"costs {fmt.number(alt.capital_eur, 'capital_eur')} EUR",
                 f"saves {fmt.number(alt.annual_saving_eur, 'x_eur_per_year')} EUR/yr",
                 f"net benefit is {fmt.number(alt.net_benefit_eur, 'x_eur')} EUR/yr",
                 f"NPV of {fmt.number(alt.npv_eur, 'npv_eur')} EUR",
                 f"pays back, discounted, in "
                 f"{fmt.number(alt.payback_years, 'payback_years')} years",
                 f"recovers {fmt.number(alt.recovered_mwh_per_year, 'x_mwh_per_year')} "
                 f"MWh/yr",
                 f"{fmt.number(share, 'share_pct')} % of the "
                 f"{fmt.number(sz.burnt_mwh_per_year, 'x_mwh_per_year')} MWh/yr",
                 f"{fmt.number(v['simulated_mwh_per_year'], 'x_mwh_per_year')} MWh/yr "
                 f"against {fmt.number(v['predicted_mwh_per_year'], 'x_mwh_per_year')}",
                 f"({fmt.number(v['difference_pct'], 'difference_pct')} %)",
                 f"net {fmt.number(v['simulated_net_benefit_eur_per_year'], 'x_eur')} "
                 f"EUR/yr against "
                 f"{fmt.number(v['predicted_net_benefit_eur_per_year'], 'x_eur')} EUR/yr"):
        assert fact in text, fact
    # the small study's ESS earns less in the network than predicted, below zero: said so
    assert v["simulated_net_benefit_eur_per_year"] < 0 < v["predicted_net_benefit_eur_per_year"]
    assert "does not confirm a net benefit" in text
    assert "e+" not in text
    assert "nan" not in text.lower()


def test_decision_names_the_inverters_and_their_on_voltage() -> None:
    """Cheap inverters (20 EUR/kW) at S2: the reversible plan is best; the paragraph names
    the site, its size and on-voltage; the plan table has the inverter's columns only."""
    from essize.config import validate_study
    from essize.pipeline import run_study
    from essize.report.decision import decision_text, devices_thresholds, plan_table

    result = run_study(validate_study(_small(
        inverter_sites=["S2"], alternatives=["none", "ess", "reversible", "both"],
        inverter={"cost_eur_per_kw": 20.0})))
    sz = result.sizing
    assert sz.best == "reversible"
    inv = sz.alternatives["reversible"].sites["S2"].inverter_kw
    on_v = devices_thresholds(sz, "reversible")[2]
    assert decision_text(result).startswith(
        f"Build reversible substations (alternative 'reversible'): inverter returning "
        f"braking energy to the AC grid at 1 site: S2 {fmt.number(inv, 'inverter_kw')} kW, "
        f"switching on above {fmt.number(on_v, 'x_v')} V. It costs "
        f"{fmt.number(sz.alternatives['reversible'].capital_eur, 'capital_eur')} EUR")
    t = plan_table(sz)
    assert t.columns == ["Site", "Technology", "Inverter [kW]", "Inverter on-voltage [V]",
                         "Recovered [MWh/yr]", "Capital [EUR]", "Annual saving [EUR/yr]"]
    assert t.rows[0][:4] == ["S2", "inverter", fmt.number(inv, "inverter_kw"),
                             fmt.number(on_v, "x_v")]


def test_decision_when_nothing_pays() -> None:
    from essize.config import validate_study
    from essize.pipeline import run_study
    from essize.report.decision import decision_text

    result = run_study(validate_study(_small(energy_price_eur_per_kwh=0.001,
                                             export_price_eur_per_kwh=0.001)))
    assert result.sizing.best == "none"
    text = decision_text(result)
    assert text.startswith("Build nothing: the best alternative is 'none'; none of those "
                           "studied (ess) earns more than it costs.")
    assert "energy at 0.001 EUR/kWh" in text
    assert "the optimum of every alternative is to build nothing" in text
    burnt = result.sizing.burnt_mwh_per_year
    assert f"{fmt.number(burnt, 'x_mwh_per_year')} MWh/yr that braking trains" in text


def test_decision_without_a_sizing_block() -> None:
    from essize.config import validate_study
    from essize.pipeline import run_study
    from essize.report.decision import decision_text

    d = _small()
    del d["sizing"]
    result = run_study(validate_study(d))
    k = result.key_results()
    text = decision_text(result)
    assert text.startswith("This study has no sizing block, so it sizes no device")
    assert (f"regenerate {fmt.number(k['regenerated_mwh_per_year'], 'x_mwh_per_year')} "
            f"MWh/yr") in text
    assert "The most surplus is at B" in text


class _Page(HTMLParser):
    """Tables (headers, cells) and the position of the first table and of #decision."""

    def __init__(self) -> None:
        super().__init__()
        self.tables: list[dict[str, list]] = []
        self.cell: list[str] | None = None
        self.kind = ""
        self.decision_at = self.first_table_at = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if a.get("id") == "decision" and self.decision_at is None:
            self.decision_at = self.getpos()
        if tag == "table":
            self.first_table_at = self.first_table_at or self.getpos()
            self.tables.append({"heads": [], "cells": []})
        if tag in ("th", "td"):
            self.cell, self.kind = [], tag

    def handle_data(self, data):
        if self.cell is not None:
            self.cell.append(data)

    def handle_endtag(self, tag):
        if tag in ("th", "td") and self.cell is not None:
            text = "".join(self.cell).strip()
            self.tables[-1]["heads" if self.kind == "th" else "cells"].append(text)
            self.cell = None


NOISE = re.compile(r"\d[eE][+-]?\d")         # exponent notation: 3.9e-16, 4.163e+04


def _headers_ok(heads: list[str]) -> list[str]:
    """The headers that have no unit and are no label column."""
    labels = {"Alternative", "Site", "Technology", "Period", "Quantity", "Unit", "Value",
              "Scenario", "Term"}
    if heads and heads[0] == "Quantity":
        return []         # a unit per row: in the quantity's label or in a Unit column
    return [h for h in heads if "[" not in h and h not in labels]


def test_report_html_leads_with_the_decision(small_run, small_report: Path) -> None:
    from essize.report.decision import decision_sentences

    html = (small_report / "report.html").read_text(encoding="utf-8")
    page = _Page()
    page.feed(html)
    assert page.decision_at is not None
    assert page.first_table_at is not None
    assert page.decision_at < page.first_table_at          # the decision before any table
    assert html.index('id="decision"') < html.index("<table")
    section = html[html.index('id="decision"'):html.index("</section>")]
    import html as html_mod

    first = decision_sentences(small_run)[0]
    assert f"<strong>{first}</strong>" in html_mod.unescape(section)    # escaped, whole
    assert len(page.tables) >= 8
    for t in page.tables:
        for cell in t["cells"] + t["heads"]:
            assert not NOISE.search(cell), cell
            assert "nan" not in cell.lower().split(), cell
            assert cell not in ("None", "inf", "null", "NaN"), cell   # "none": an alternative
        assert _headers_ok(t["heads"]) == [], t["heads"]
    # one stylesheet, inline; images as data URIs (self-contained)
    assert html.count("<style>") == 1
    assert "<link" not in html
    sources = re.findall(r"<img [^>]*src=\"([^\"]*)\"", html)
    pngs = sorted(p.name for p in small_report.glob("*.png"))
    assert len(pngs) >= 5             # trip, surplus x2, alternatives, state of charge...
    assert len(sources) == len(pngs)  # each plot embedded once
    assert all(s.startswith("data:image/png;base64,") for s in sources)
    # the appendix is collapsed
    assert html.index('id="appendix"') < html.index("<details>")


def test_report_md_order_and_tables(small_run, small_report: Path) -> None:
    from essize.report.decision import decision_text

    md = (small_report / "report.md").read_text(encoding="utf-8")
    heads = re.findall(r"^## (.+)$", md, flags=re.M)
    assert heads == ["Decision", "Alternatives", "Key plots", "Devices and sizes",
                     "Verification in the network", "Surplus at the chosen sites",
                     "The network without devices", "More plots",
                     "Appendix: full tables", "About this report"]
    # the decision paragraph right under its heading, as the library gives it
    assert md.split("## Decision\n\n", 1)[1].split("\n", 1)[0] == decision_text(small_run)
    assert md.index("## Decision") < md.index("|")           # before any table
    rows = [line for line in md.splitlines() if line.startswith("|")]
    assert len(rows) > 40
    for line in rows:
        cells = [c.strip() for c in line.strip("|").split("|")]
        for c in cells:
            assert not NOISE.search(c), line
            assert c not in ("None", "inf", "null", "NaN"), line
    # every header row: units or label columns
    for i, line in enumerate(rows[1:], 1):
        if set(line) <= set("|:-"):
            heads = [c.strip() for c in rows[i - 1].strip("|").split("|")]
            assert _headers_ok(heads) == [], heads
    # the key plots: the first three of essize.plots.report_plots, the rest after the
    # details; each plot once
    images = re.findall(r"!\[.*?\]\(([^()\s]+\.png)\)", md)   # alt text may hold [units]
    key = md.split("## Key plots", 1)[1].split("\n## ", 1)[0]
    more = md.split("## More plots", 1)[1].split("\n## ", 1)[0]
    assert re.findall(r"\]\(([^()\s]+\.png)\)", key) == images[:3]
    assert re.findall(r"\]\(([^()\s]+\.png)\)", more) == images[3:]
    assert sorted(images) == sorted(p.name for p in small_report.glob("*.png"))


def test_detail_tables_show_only_sites_that_invest(small_run) -> None:
    from essize.report.decision import plan_table, sizes_table

    sz = small_run.sizing
    plan = plan_table(sz)
    assert [r[0] for r in plan.rows] == ["B"]
    assert plan.columns[:4] == ["Site", "Technology", "E [kWh]", "P [kW]"]
    assert "Inverter [kW]" not in plan.columns                 # no inverter in the plan
    sizes = sizes_table(sz)
    assert [r[:2] for r in sizes.rows] == [["ess", "B"]]      # none invests nothing


def test_terminal_sizing_tables_have_units_and_no_exponents(small_run) -> None:
    from rich.console import Console

    from essize.report.terminal import profile_tables, sizing_tables

    console = Console(width=120, record=True, highlight=False)
    for t in [*profile_tables(small_run.profiles), *sizing_tables(small_run.sizing)]:
        console.print(t)
    text = console.export_text()
    assert "…" not in text                                     # no header cut
    assert not NOISE.search(text.replace("1e-09", "")), text
    for head in ("E [kWh]", "Capital [EUR]", "Payback [yr]"):
        assert head in text
    assert "[kWh/h]" in text                                   # not eaten as rich markup


def _rendered(table) -> str:
    from rich.console import Console

    console = Console(width=150, record=True, file=io.StringIO())
    console.print(table)
    return console.export_text()


def test_compare_and_sensitivity_tables_format_for_people() -> None:
    """The comparison and sensitivity tables (hand values): thousands separators, signed
    deltas, no exponent, labels with units, "-" for a missing figure."""
    from essize.compare import compare_table
    from essize.sensitivity import OUTPUTS, SensitivityResult, sensitivity_table

    frame = pd.DataFrame({"regenerated_mwh_per_year": [23012.4, 24662.7],
                          "burnt_share_pct": [6.3, 5.94], "best": ["none", "ess"],
                          "both_payback_years": [float("nan"), 12.04]},
                         index=["base", "2030"])
    text = _rendered(compare_table(frame))
    assert "Regenerated [MWh/yr]" in text
    assert "23,012" in text
    assert "24,663 (+1,650)" in text
    assert "6.3" in text
    assert "5.9 (-0.4)" in text
    assert "e+" not in text
    assert "e-" not in text
    rows = pd.DataFrame([{"key": "train.mass_t", "low": 180.0, "high": 220.0,
                          **{f"{o}_{side}": 12345.678 for o in OUTPUTS
                             for side in ("low", "high")},
                          **{f"{o}_swing": 1.0 for o in OUTPUTS}}])
    base = {"regenerated_mwh_per_year": 23012.4, "best": "reversible"}
    text = "\n".join(_rendered(t) for t in sensitivity_table(SensitivityResult(base, rows)))
    assert "Regenerated [MWh/yr]" in text
    assert "23,012" in text
    assert "180 : 220" in text
    assert "12,346 / 12,346" in text
    assert "e+" not in text


def test_a_screening_says_so_and_the_network_loop_does_not(small_run) -> None:
    """A plan sized on per-site profiles alone (here sizing.network_in_loop is empty) is
    called a screening in the decision; one sized with the network in the loop is not, and
    its tolerance band is stated."""
    from types import SimpleNamespace

    from essize.report.decision import _verification_words, decision_text

    text = decision_text(small_run)
    assert "was sized on per-site profiles alone (a screening" in text
    assert "size it with the network in the loop before deciding" in text
    v = {**small_run.sizing.verification, "network_in_loop": True, "iterations": 12,
         "threshold_band": {"tolerance_v": 7.5, "net_benefit_eur_per_year": 100.0,
                            "minus_edge_net_benefit_eur_per_year": 80.0,
                            "plus_edge_net_benefit_eur_per_year": 60.0,
                            "worst_net_benefit_eur_per_year": 60.0}}
    words = " ".join(_verification_words(
        SimpleNamespace(verification=v, best=small_run.sizing.best), recommended=True))
    assert "per-site profiles alone" not in words
    assert "sized with the network in the loop, 12 iterations" in words
    assert "off by 7.5 V" in words
    assert "it earns 80 and 60 EUR/yr" in words
    assert "the best of that worst case, 60 EUR/yr" in words


def test_the_verification_table_says_screening_and_band(small_run) -> None:
    """The verification table's notes: a screening called one; with the network in the
    loop no such note, and the tolerance band's edges."""
    from essize.report.decision import verification_table

    v = small_run.sizing.verification
    notes = " ".join(verification_table(v).notes)
    assert "Sized on per-site profiles alone (a screening" in notes
    looped = {**v, "network_in_loop": True, "iterations": 3, "iteration_log": [],
              "threshold_band": {"tolerance_v": 7.5,
                                 "minus_edge_net_benefit_eur_per_year": 1234.0,
                                 "plus_edge_net_benefit_eur_per_year": 987.0}}
    notes = " ".join(verification_table(looped).notes)
    assert "per-site profiles alone" not in notes
    assert "Sized with the network in the loop: 3 iterations" in notes
    assert "Across the controllers' tolerance (7.5 V" in notes
    assert "1,234 and 987 EUR/yr at the band's edges" in notes
