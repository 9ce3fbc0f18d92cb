"""The report's plots (essize.plots) on a small study run once: three stations, two
periods, a weekday and an outage scenario, rated substations, an ESS chosen at B. Each
figure has a title, axis labels with units in brackets and its text inside the figure;
each PNG is written; the line diagram names every chosen device with its size."""

from __future__ import annotations

import re
from pathlib import Path

import matplotlib
import numpy as np
import pandas as pd
import pytest

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from essize import plots, results

PNG = b"\x89PNG\r\n\x1a\n"
UNIT = re.compile(r"\[[^\]]+\]")
KEY_PLOTS = ["line_diagram.png", "energy_balance.png", "alternatives.png"]


def _study_data() -> dict:
    from tests.test_sizing import small_line_data

    d = small_line_data()
    d["name"] = "plots-test"
    for s in d["supply"]["substations"]:
        s["rating_kw"] = 2000.0
    d["timetable"]["periods"].append({"name": "off-peak", "start_hhmm": "09:00",
                                      "end_hhmm": "16:00", "headway_s": 1200.0,
                                      "load_factor": 0.2})
    d["scenarios"] = [{"name": "weekday", "days_per_year": 300},
                      {"name": "S2 out", "days_per_year": 65, "out_of_service": ["S2"]}]
    d["sizing"]["inverter_sites"] = ["S2"]
    d["sizing"]["alternatives"] = ["none", "ess", "reversible", "both"]
    d["sizing"]["inverter"] = {"cost_eur_per_kw": 60.0}
    return d


@pytest.fixture(scope="module")
def result():
    from essize.config import validate_study
    from essize.pipeline import run_study

    res = run_study(validate_study(_study_data()))
    assert res.sizing.best == "ess"
    return res


@pytest.fixture(scope="module")
def written(result, tmp_path_factory) -> tuple[Path, list[tuple[str, str]], dict]:
    """report_plots into a folder; each figure checked (:func:`_problems`) as it is
    saved."""
    folder = tmp_path_factory.mktemp("plots")
    problems: dict[str, list[str]] = {}
    save = plots.style.save_figure

    def checked(fig, path, dpi=plots.DPI):
        problems[Path(path).name] = _problems(fig)
        return save(fig, path, dpi)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(plots.style, "save_figure", checked)
        made = plots.report_plots(result, folder)
    return folder, made, problems


def _texts_inside(fig) -> list[str]:
    """Every visible, non-empty text of a figure but its tick labels (titles, axis labels,
    annotations, legends) whose box leaves the figure, after a draw with the figure's own
    layout."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    box = fig.bbox
    # tick labels: by _tick_labels_outside (those of ticks beyond the view are not drawn)
    ticks = {id(t.label1) for ax in fig.axes for axis in (ax.xaxis, ax.yaxis)
             for t in axis.get_major_ticks()}
    out = []
    for t in fig.findobj(matplotlib.text.Text):
        if not t.get_visible() or not t.get_text().strip() or id(t) in ticks:
            continue
        e = t.get_window_extent(renderer)
        if (e.x0 < box.x0 - 1 or e.y0 < box.y0 - 1 or e.x1 > box.x1 + 1
                or e.y1 > box.y1 + 1):
            out.append(t.get_text())
    return out


def _tick_labels_outside(fig) -> list[str]:
    """The drawn tick labels (of ticks inside their axis' view) that leave the figure."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    box = fig.bbox
    bad = []
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            lo, hi = sorted(axis.get_view_interval())
            eps = 1e-9 * max(abs(lo), abs(hi), 1.0)
            for tick, loc in zip(axis.get_major_ticks(), axis.get_majorticklocs(),
                                 strict=False):
                lab = tick.label1
                if not (lo - eps <= loc <= hi + eps) or not lab.get_visible() \
                        or not lab.get_text():
                    continue
                e = lab.get_window_extent(renderer)
                if e.x0 < box.x0 - 1 or e.x1 > box.x1 + 1 or e.y0 < box.y0 - 1 \
                        or e.y1 > box.y1 + 1:
                    bad.append(lab.get_text())
    return bad


def _title(fig) -> str:
    sup = fig._suptitle.get_text() if fig._suptitle is not None else ""
    return sup or fig.axes[0].get_title()


def _problems(fig) -> list[str]:
    """What a report figure lacks: a title; an x and a y label; a unit in brackets in every
    y label (but "case", the energy balance's category axis); tick labels and other text
    inside the figure."""
    out = [] if _title(fig).strip() else ["no title"]
    xlabels = [ax.get_xlabel() for ax in fig.axes if ax.get_xlabel()]
    ylabels = [ax.get_ylabel() for ax in fig.axes if ax.get_ylabel()]
    if not xlabels or not ylabels:
        out.append("no x or no y label")
    out += [f"no unit: {y}" for y in ylabels if not UNIT.search(y) and y != "case"]
    out += [f"tick label outside: {t}" for t in _tick_labels_outside(fig)]
    out += [f"text outside: {t}" for t in _texts_inside(fig)]
    return out


def test_report_plots_lead_with_the_key_plots(written) -> None:
    folder, made, _ = written
    names = [n for n, _ in made]
    assert names[:3] == KEY_PLOTS
    assert names == ["line_diagram.png", "energy_balance.png", "alternatives.png",
                     "voltage_envelope.png", "substation_load.png", "surplus_per_site.png",
                     "soc.png", "surplus_profiles.png", "trip.png"]
    for name, caption in made:
        data = (folder / name).read_bytes()
        assert data[:8] == PNG, name
        assert len(data) > 10_000, name
        assert len(caption) > 30, caption
        assert UNIT.search(caption), caption
    # the state of charge keeps the caption the report looks for
    assert dict(made)["soc.png"].startswith("State of charge of the chosen ESS")


def test_report_pngs_are_readable_width(written) -> None:
    """About 1100 px wide (11 in at 100 dpi; bbox_inches="tight" trims or grows the
    margins a little)."""
    from PIL import Image

    folder, made, _ = written
    for name, _ in made:
        with Image.open(folder / name) as im:
            assert 950 <= im.size[0] <= 1300, (name, im.size)


def test_every_report_figure_has_title_units_and_text_inside(written) -> None:
    _, made, problems = written
    assert sorted(problems) == sorted(n for n, _ in made)
    assert problems == {n: [] for n, _ in made}


def test_line_diagram_names_each_chosen_device_with_its_size(result) -> None:
    devices = plots.chosen_devices(result)
    alt = result.sizing.alternatives["ess"]
    sol = alt.sites["B"]
    assert list(devices["site"]) == ["B"]
    assert devices["device"].tolist() == ["ESS"]
    assert devices["energy_kwh"].iloc[0] == pytest.approx(float(sol.energy_kwh.sum()))
    assert devices["power_kw"].iloc[0] == pytest.approx(float(sol.power_kw.sum()))
    assert devices["km"].iloc[0] == pytest.approx(1.2)
    fig = plots.line_diagram_figure(result)
    try:
        texts = [t for t in fig.axes[0].texts if t.get_text().startswith("ESS")]
        assert len(texts) == 1
        text = texts[0].get_text()
        e, p = float(sol.energy_kwh.sum()), float(sol.power_kw.sum())
        assert f"{e:,.0f} kWh" in text
        assert f"{p:,.0f} kW" in text
        assert texts[0].xy[0] == pytest.approx(1.2)          # at B
        assert text == f"ESS supercapacitor\n{e:,.0f} kWh, {p:,.0f} kW"
        # the plan's controller thresholds, once
        from essize.sizing import controller_thresholds

        charge, discharge, _ = (result.sizing.alternatives["ess"].thresholds
                                or controller_thresholds(result.study))
        notes = [t.get_text() for t in fig.axes[0].texts if t.get_text().startswith("Contr")]
        assert notes == [f"Controller: ESS charge above {charge:,.0f} V and discharge below "
                         f"{discharge:,.0f} V"]
        # stations and substations (with their ratings) by name
        names = " ".join(t.get_text() for t in fig.axes[0].texts)
        for n in ("A", "B", "C", "S1", "S2", "2,000 kW", "out of service in: S2 out"):
            assert n in names
        assert "surplus [MWh/yr]" in fig.axes[1].get_ylabel()
        assert fig.axes[2].get_ylabel() == "gradient [permille]"
        assert fig.axes[2].get_xlabel() == "chainage [km]"
    finally:
        plt.close(fig)


def test_line_diagram_of_the_reversible_plan_names_its_inverter(result) -> None:
    sol = result.sizing.alternatives["reversible"].sites["S2"]
    assert sol.inverter_kw > 100.0
    fig = plots.line_diagram_figure(result, "reversible")
    try:
        texts = [t for t in fig.axes[0].texts if t.get_text().startswith("inverter")]
        assert len(texts) == 1
        assert texts[0].get_text() == f"inverter\n{sol.inverter_kw:,.0f} kW"
        assert texts[0].xy[0] == pytest.approx(2.5)          # at S2
        assert _texts_inside(fig) == []
    finally:
        plt.close(fig)


def test_site_surplus_per_year_adds_up_the_scenarios_days(result) -> None:
    prof = result.profiles
    mwh = prof.annual.site_surplus_mwh_per_year
    # by hand: per scenario and period kWh/h x hours x days
    summ = prof.summary()
    total = 0.0
    for r in summ[summ["site"] == "B"].itertuples():
        row = prof.periods[(prof.periods["scenario"] == r.scenario)
                           & (prof.periods["period"] == r.period)].iloc[0]
        total += r.surplus_kwh_per_h * row.hours * row.days_per_year / 1e3
    assert mwh["B"] == pytest.approx(total)
    assert mwh["B"] > 0


def test_annual_energy_balance_closes(result) -> None:
    for prof in (result.profiles, result.sizing.verified):
        bal = prof.annual.balance_mwh
        sources = sum(bal[k] for k, _, _ in plots.BALANCE_SOURCES)
        uses = sum(bal[k] for k, _, _ in plots.BALANCE_USES)
        assert sources == pytest.approx(uses, rel=1e-6)
        eb = prof.energy_balance()
        days = float(prof.scenarios["days_per_year"].sum())
        assert bal["burnt_mwh_per_year"] == pytest.approx(eb["resistor_kwh"] * days / 1e3)
    base = result.profiles.annual.balance_mwh
    plan = result.sizing.verified.annual.balance_mwh
    # the ESS takes energy that was burnt: less burnt, less drawn from the grid
    assert plan["burnt_mwh_per_year"] < base["burnt_mwh_per_year"]
    assert plan["grid_ac_mwh_per_year"] < base["grid_ac_mwh_per_year"]


def test_energy_balance_shows_the_base_and_the_plan(result) -> None:
    fig = plots.energy_balance_figure(result)
    try:
        labels = [t.get_text() for t in fig.axes[0].get_yticklabels()]
        assert labels == ["no device:\ncomes from", "no device:\ngoes to",
                          "chosen plan (ess):\ncomes from", "chosen plan (ess):\ngoes to"]
        assert fig.axes[0].get_xlabel() == "energy per year [MWh/yr]"
    finally:
        plt.close(fig)


def test_voltage_envelope_matches_the_runs_and_draws_en50163(result) -> None:
    run = result.profiles.runs["weekday/peak"]
    edges = np.linspace(0.0, 2.5, 51)
    lo, hi = results.voltage_envelope(run, edges)
    ok = np.isfinite(run.km)
    assert np.nanmin(lo) == pytest.approx(run.result.v_train_v[ok].min())
    assert np.nanmax(hi) == pytest.approx(run.result.v_train_v[ok].max())
    assert results.en50163_limits(750.0) == {"u_min1_v": 500.0, "u_n_v": 750.0,
                                           "u_max1_v": 900.0, "u_max2_v": 1000.0}
    assert results.en50163_limits(825.0) == {}
    fig = plots.voltage_envelope_figure(result)
    try:
        assert len(fig.axes) >= 2                  # no device, and the chosen plan
        notes = " ".join(t.get_text() for t in fig.axes[0].texts)
        for s in ("U_max2 1,000 V", "U_max1 900 V", "U_min1", "500 V"):
            assert s in notes
        # outages distinguishable: another line style per scenario
        lines = [ln for ln in fig.axes[0].get_lines() if ln.get_label().startswith("S2 out")]
        base = [ln for ln in fig.axes[0].get_lines() if ln.get_label().startswith("weekday")]
        assert lines
        assert base
        assert lines[0].get_linestyle() != base[0].get_linestyle()
    finally:
        plt.close(fig)


def test_substation_loads_against_their_ratings(result) -> None:
    loads = result.profiles.annual.substation_loads
    assert set(loads["substation"]) == {"S1", "S2"}
    assert (loads["rating_kw"] == 2000.0).all()
    wk = loads[loads["scenario"] == "weekday"].set_index("substation")
    run = result.profiles.runs["weekday/peak"]
    assert wk.loc["S1", "peak_kw"] >= run.result.p_sub_w[:, 0].max() / 1e3 - 1e-9
    assert wk.loc["S1", "peak_kw"] >= wk.loc["S1", "peak_1min_kw"] >= wk.loc["S1", "mean_kw"]
    out = loads[loads["scenario"] == "S2 out"].set_index("substation")
    assert not out.loc["S2", "in_service"]
    assert out.loc["S2", "peak_kw"] == pytest.approx(0.0, abs=1e-9)


def test_labels_along_the_line_step_out_when_close() -> None:
    levels = plots.line_diagram.label_levels([0.0, 0.05, 0.1, 0.15, 2.0], gap_km=0.2)
    assert levels == [0, 1, 2, 0, 0]
    assert plots.style.amount(3.881e-16, 100.0) == "0"
    assert plots.style.amount(41_632.4) == "41,632"
    assert plots.style.amount(7.34) == "7.3"


def test_rolling_peak_wraps_a_periodic_window() -> None:
    p = np.array([[0.0], [0.0], [6.0], [6.0]])
    assert results.rolling_peak_w(p, 2, periodic=False)[0] == 6.0
    q = np.array([[6.0], [0.0], [0.0], [6.0]])
    assert results.rolling_peak_w(q, 2, periodic=True)[0] == 6.0     # last and first
    assert results.rolling_peak_w(q, 2, periodic=False)[0] == 3.0


def test_unit_label() -> None:
    assert plots.unit_label("burnt_mwh_per_year") == "burnt [MWh/yr]"
    assert plots.unit_label("both_net_benefit_eur_per_year") == "both net benefit [EUR/yr]"
    assert plots.unit_label("ess_energy_kwh") == "ess energy [kWh]"
    assert plots.unit_label("burnt_share_pct") == "burnt share [%]"
    assert plots.unit_label("best") == "best [-]"


def test_compare_lays_out_a_grid_without_empty_panels(tmp_path: Path) -> None:
    cols = ["regenerated_mwh_per_year", "burnt_mwh_per_year", "burnt_share_pct",
            "substations_ac_mwh_per_year", "losses_mwh_per_year", "ess_energy_kwh",
            "ess_power_kw", "reversible_inverter_kw", "both_net_benefit_eur_per_year",
            "both_payback_years"]
    frame = pd.DataFrame([dict.fromkeys(cols, 1.0), dict.fromkeys(cols, 2.0)],
                         index=["a-very-long-study-name-2030", "b"])
    fig = plots.compare_figure(frame, cols)
    try:
        assert len(fig.axes) == 10                     # 3 rows of 4, two removed
        rows = {round(ax.get_position().y0, 3) for ax in fig.axes}
        assert len(rows) == 3
        for ax in fig.axes:
            assert ax.patches                          # a bar per study: no empty panel
            assert UNIT.search(ax.get_ylabel())
            assert ax.get_title()
        assert _tick_labels_outside(fig) == []
    finally:
        plt.close(fig)
    assert plots.plot_compare(frame, cols, tmp_path / "c.png").read_bytes()[:8] == PNG


def test_tornado_has_axis_labels(tmp_path: Path) -> None:
    from essize.sensitivity import OUTPUTS, SensitivityResult

    outs = (*OUTPUTS[:2], OUTPUTS[5])
    row = {"key": "train.mass_t", "low": 180, "high": 220}
    for k, o in enumerate(OUTPUTS):
        row.update({f"{o}_low": 10.0 + k, f"{o}_high": 20.0 + k, f"{o}_swing": 10.0})
    res = SensitivityResult({o: 15.0 + k for k, o in enumerate(OUTPUTS)}, pd.DataFrame([row]))
    fig = plots.tornado_figure(res, outs)
    try:
        assert [ax.get_xlabel() for ax in fig.axes] == [
            "regenerated [MWh/yr]", "burnt [MWh/yr]", "both net benefit [EUR/yr]"]
        assert fig.axes[0].get_ylabel() == "varied input (low:high)"
        assert [t.get_text() for t in fig.axes[0].get_yticklabels()] == [
            "train.mass_t (180:220)"]
        assert _tick_labels_outside(fig) == []
    finally:
        plt.close(fig)
    assert plots.plot_tornado(res, outs, tmp_path / "t.png").read_bytes()[:8] == PNG


def test_the_layout_checks_catch_text_outside_the_figure() -> None:
    """The checks above can fail: a long tick label and a note beyond the right edge, in a
    figure without a layout engine."""
    fig, ax = plt.subplots(figsize=(3, 2))
    ax.set_xticks([1.0], ["a very long site name beyond the edge " * 2])
    ax.annotate("note", (1.6, 0.5), xycoords="axes fraction")
    try:
        assert _tick_labels_outside(fig) == ["a very long site name beyond the edge " * 2]
        assert _texts_inside(fig) == ["note"]
    finally:
        plt.close(fig)
