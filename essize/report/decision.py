"""The decision in plain words and the tables for people (:mod:`essize.fmt`) that the
report folder (:mod:`essize.report.document`) and the terminal tables
(:mod:`essize.report.terminal`) show: what to build where, its economics, how the plan fared
in the network, the alternatives, the plan's devices and thresholds, the periods and the
energy balance. The CSV files keep the keys and full precision."""


from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from essize import fmt

if TYPE_CHECKING:
    from essize.pipeline import RunResult
    from essize.profiles import ProfileResult
    from essize.sizing import SizingResult

# --------------------------------------------------------------------------------------
# the decision in plain words

INVEST_MIN = 1e-3   # a site invests when E, P or P_inv reach this [kWh or kW] (1 Wh, 1 W)

_KIND = {"none": "no device", "ess": "wayside energy storage",
         "reversible": "reversible substations",
         "both": "wayside energy storage and reversible substations"}


_MWH = "x_mwh_per_year"   # the key of an energy a year, for essize.fmt


def _n(value: object, key: str | None) -> str:
    return fmt.number(value, key)


def _signed(value: float | None) -> str:
    """A difference in % with its sign (one decimal); "-" when there is none."""
    if value is None or not np.isfinite(value):
        return fmt.MISSING
    text = fmt.number(value, "difference_pct")
    return f"+{text}" if value > 0 and text.strip("0.") else text


def _signed_pct(value: float | None) -> str:
    text = _signed(value)
    return "n/a" if text == fmt.MISSING else f"{text} %"


def devices(sizing: SizingResult, name: str | None = None) -> list[dict[str, Any]]:
    """The devices of one alternative's plan (default: the best), one dict per site that
    invests (E, P or P_inv of at least :data:`INVEST_MIN`): site, technologies (name, E
    [kWh], P [kW] of each ESS technology used), energy_kwh, power_kw, inverter_kw,
    recovered_mwh_per_year, capital_eur, annual_saving_eur; and the alternative's
    thresholds [V] (ess_charge_above_v, ess_discharge_below_v, inverter_on_voltage_v)."""
    from essize.sizing.thresholds import controller_thresholds

    alt = sizing.alternatives[name or sizing.best]
    charge, discharge, on_v = alt.thresholds or controller_thresholds(sizing.study)
    out = []
    for site, sol in alt.sites.items():
        techs = [(t, float(e), float(p)) for t, e, p in zip(sol.techs, sol.energy_kwh,
                                                             sol.power_kw, strict=True)
                 if e >= INVEST_MIN or p >= INVEST_MIN]
        inv = float(sol.inverter_kw) if sol.inverter_kw >= INVEST_MIN else 0.0
        if not techs and not inv:
            continue
        out.append({"site": site, "technologies": techs,
                    "energy_kwh": float(sol.energy_kwh.sum()),
                    "power_kw": float(sol.power_kw.sum()), "inverter_kw": inv,
                    "recovered_mwh_per_year": sol.recovered_kwh_per_year / 1e3,
                    "capital_eur": sol.capital_eur(alt.econ),
                    "annual_saving_eur": sol.annual_saving_eur(alt.econ),
                    "ess_charge_above_v": charge, "ess_discharge_below_v": discharge,
                    "inverter_on_voltage_v": on_v})
    return out


def plan_words(plan: list[dict[str, Any]]) -> str:
    """The devices of a plan (:func:`devices`) in words: the ESS per site (technology, E,
    P) and their thresholds, the inverters per site (P_inv) and their on-voltage."""
    ess = [d for d in plan if d["technologies"]]
    inv = [d for d in plan if d["inverter_kw"]]
    parts = []
    if ess:
        each = ", ".join(f"{d['site']} (" + " + ".join(
            f"{tech} {_n(e, 'energy_kwh')} kWh / {_n(p, 'power_kw')} kW"
            for tech, e, p in d["technologies"]) + ")" for d in ess)
        parts.append(f"ESS at {len(ess)} site{'s' if len(ess) > 1 else ''}: {each}, "
                     f"charging above {_n(ess[0]['ess_charge_above_v'], 'v_v')} V and "
                     f"discharging below {_n(ess[0]['ess_discharge_below_v'], 'v_v')} V")
    if inv:
        each = ", ".join(f"{d['site']} {_n(d['inverter_kw'], 'inverter_kw')} kW" for d in inv)
        total = (f" ({_n(sum(d['inverter_kw'] for d in inv), 'inverter_kw')} kW in all)"
                 if len(inv) > 1 else "")
        parts.append(f"inverter{'s' if len(inv) > 1 else ''} returning braking energy to the "
                     f"AC grid at {len(inv)} "
                     f"site{'s' if len(inv) > 1 else ''}: {each}{total}, switching on above "
                     f"{_n(inv[0]['inverter_on_voltage_v'], 'v_v')} V")
    return "; ".join(parts)


def _economics_words(sizing: SizingResult) -> str:
    sz = sizing.study.sizing
    export = (f", exported energy {_n(sz.export_price_eur_per_kwh, 'price_eur_per_kwh')} "
              f"EUR/kWh" if {"reversible", "both"} & set(sizing.alternatives) else "")
    return (f"energy at {_n(sz.energy_price_eur_per_kwh, 'price_eur_per_kwh')} EUR/kWh"
            f"{export}, a {_n(100 * sz.discount_rate, None)} % discount rate over "
            f"{_n(sz.project_life_years, None)} years")


def _verification_words(sizing: SizingResult, recommended: bool) -> list[str]:
    """The plan in the network: predicted against simulated, in MWh/yr and EUR/yr."""
    v = sizing.verification
    if v is None:
        return ["The plan was not simulated in the network (verification switched off): "
                "its figures are the optimisation's prediction."]
    if "note" in v and "simulated_net_benefit_eur_per_year" not in v:
        return []
    which = v["alternative"]
    plan = "the plan" if which == sizing.best else f"the {which} plan"
    loop = (f" (sized with the network in the loop, {v['iterations']} iterations)"
            if v.get("network_in_loop") else "")
    text = (f"Simulated in the network with its devices{loop}, {plan} recovers "
            f"{_n(v['simulated_mwh_per_year'], _MWH)} MWh/yr against "
            f"{_n(v['predicted_mwh_per_year'], _MWH)} MWh/yr predicted "
            f"({_signed_pct(v.get('difference_pct'))})")
    out = []
    if "simulated_net_benefit_eur_per_year" in v:
        sim, pred = (v["simulated_net_benefit_eur_per_year"],
                     v["predicted_net_benefit_eur_per_year"])
        text += (f" and earns a net {_n(sim, 'x_eur')} EUR/yr against {_n(pred, 'x_eur')} "
                 f"EUR/yr predicted ({_signed_pct(v.get('net_benefit_difference_pct'))})")
        out.append(text + ".")
        if recommended and sim <= 0 < pred:
            out.append("The simulation does not confirm a net benefit: review the plan "
                       "(the detail tables below) before committing to it.")
    else:
        out.append(text + ".")
    if not v.get("network_in_loop"):
        out.append(f"{plan[0].upper()}{plan[1:]} was sized on per-site profiles alone (a "
                   f"screening: essize size --fast, or sizing.network_in_loop without "
                   f"'{which}'), not with the network in the loop: it is not the network's "
                   f"optimum; size it with the network in the loop before deciding.")
    band = v.get("threshold_band")
    if band and band["tolerance_v"] > 0:
        worst = band["worst_net_benefit_eur_per_year"]
        edges = [band["minus_edge_net_benefit_eur_per_year"],
                 band["plus_edge_net_benefit_eur_per_year"]]
        where = (f"{_n(edges[0], 'x_eur')} and {_n(edges[1], 'x_eur')} EUR/yr"
                 if None not in edges else "a figure the network could not solve at an edge")
        out.append(f"With its controllers' voltage readings off by "
                   f"{_n(band['tolerance_v'], 'v_v')} V (every threshold "
                   f"{_n(band['tolerance_v'], 'v_v')} V lower, or higher) it earns {where}"
                   + (f"; the thresholds were chosen for the best of that worst case, "
                      f"{_n(worst, 'x_eur')} EUR/yr." if worst is not None
                      and v.get("network_in_loop") else "."))
    return out


def decision_sentences(result: RunResult) -> list[str]:
    """The decision in plain words, sentence by sentence (the first one says what to
    build); :func:`decision_text` joins them. Facts: per site the technology, E [kWh], P
    [kW], inverter [kW] and thresholds [V]; capital, annual saving, net benefit, NPV,
    payback; recovered energy and its share of the burnt energy; the verification in the
    network. Without a sizing block: what the study shows (the surplus)."""
    sizing = result.sizing
    if sizing is None:
        return _surplus_sentences(result)
    best = sizing.alternatives[sizing.best]
    plan = devices(sizing)
    burnt = sizing.burnt_mwh_per_year
    burnt_words = (f"the {_n(burnt, _MWH)} MWh/yr that braking trains now burn in "
                   f"their resistors")
    if not plan:
        return _nothing_sentences(result, burnt_words)
    first = (f"Build {_KIND.get(sizing.best, sizing.best)} (alternative '{sizing.best}'): "
             f"{plan_words(plan)}.")
    sz = sizing.study.sizing
    pay = best.payback_years
    money = (f"It costs {_n(best.capital_eur, 'capital_eur')} EUR and saves "
             f"{_n(best.annual_saving_eur, 'x_eur_per_year')} EUR/yr; after its annualised "
             f"cost of {_n(best.annualised_cost_eur, 'x_eur_per_year')} EUR/yr (replacements "
             f"and O&M included) its net benefit is "
             f"{_n(best.net_benefit_eur, 'x_eur_per_year')} EUR/yr, an NPV of "
             f"{_n(best.npv_eur, 'npv_eur')} EUR over {_n(sz.project_life_years, None)} "
             f"years at {_n(100 * sz.discount_rate, None)} % (each device's capital as its "
             f"equivalent annual cost over its own life), and it pays back, discounted, in "
             + ("never (its net benefit is not positive)." if pay is None
                else f"{_n(pay, 'payback_years')} years."))
    share = 100 * best.recovered_mwh_per_year / burnt if burnt > 0 else None
    rec = (f"It recovers {_n(best.recovered_mwh_per_year, _MWH)} MWh/yr"
           + (f", equal to {_n(share, 'share_pct')} % of {burnt_words}." if share is not None
              else "."))
    return [first, money, rec, *_verification_words(sizing, recommended=True)]


def _nothing_sentences(result: RunResult, burnt_words: str) -> list[str]:
    """Best alternative 'none': say so, and why."""
    sizing = result.sizing
    studied = [a for a in sizing.alternatives if a != "none"]
    out = ["Build nothing: the best alternative is 'none'"
           + (f"; none of those studied ({', '.join(studied)}) earns more than it costs."
              if studied else "; the study considers no investment.")]
    investing = [a for a in studied if devices(sizing, a)]
    if not investing and studied:
        out.append(f"At the study's prices ({_economics_words(sizing)}) the first kWh of "
                   f"storage or kW of inverter at any candidate site costs more a year than "
                   f"the energy it would recover is worth, so the optimum of every "
                   f"alternative is to build nothing.")
    elif investing:
        v = sizing.verification or {}
        sim = {a: r.get("simulated_net_benefit_eur_per_year")
               for a, r in (v.get("alternatives") or {}).items()}
        if v.get("alternative") in investing and "simulated_net_benefit_eur_per_year" in v:
            sim.setdefault(v["alternative"], v["simulated_net_benefit_eur_per_year"])
        top = max(investing, key=lambda a: sizing.alternatives[a].net_benefit_eur)
        alt = sizing.alternatives[top]
        text = (f"The best investing alternative, '{top}', would cost "
                f"{_n(alt.capital_eur, 'capital_eur')} EUR for a net benefit of "
                f"{_n(alt.net_benefit_eur, 'x_eur_per_year')} EUR/yr as predicted")
        if sim.get(top) is not None:
            text += f" and {_n(sim[top], 'x_eur_per_year')} EUR/yr simulated in the network"
        out.append(text + ": not more than building nothing.")
        out += _verification_words(sizing, recommended=False)
    regen = result.key_results()["regenerated_mwh_per_year"]
    share = result.profiles.burnt_share_pct()
    out.append(f"The study's surplus: {burnt_words[4:]}, {_n(share, 'share_pct')} % of the "
               f"{_n(regen, _MWH)} MWh/yr they regenerate (the most any device "
               f"could recover).")
    return out


def _surplus_sentences(result: RunResult) -> list[str]:
    """No sizing block: what the study shows."""
    k = result.key_results()
    out = [f"This study has no sizing block, so it sizes no device; it shows the surplus: "
           f"braking trains regenerate {_n(k['regenerated_mwh_per_year'], _MWH)} "
           f"MWh/yr, of which {_n(k['burnt_mwh_per_year'], _MWH)} MWh/yr "
           f"({_n(k['burnt_share_pct'], 'share_pct')} %) is burnt in their resistors: the "
           f"energy wayside storage or reversible substations could recover."]
    summ = result.profiles.site_summary()
    if len(summ) and summ["surplus_kwh_per_h"].max() >= INVEST_MIN:
        top = summ.loc[summ["surplus_kwh_per_h"].idxmax()]
        peak = summ[summ["site"] == top["site"]]["peak_surplus_kw"].max()
        out.append(f"The most surplus is at {top['site']}: "
                   f"{_n(top['surplus_kwh_per_h'], 'surplus_kwh_per_h')} kWh/h in the "
                   f"{top['period']} period, with peaks of {_n(peak, 'peak_surplus_kw')} kW.")
    out.append("Add a sizing: block to the study to size devices for it.")
    return out


def decision_text(result: RunResult) -> str:
    """The decision paragraph of the report, in plain words (plain text; report.md and
    report.html open with it): what to build where, what it costs and earns, what it
    recovers, and how it fared in the network simulation (see
    :func:`decision_sentences`)."""
    return " ".join(decision_sentences(result))


# --------------------------------------------------------------------------------------
# the tables for people (essize.fmt); the CSV files keep the keys and full precision

_NOT_SIMULATED = ("not simulated in the network (the verification simulates the best plan, "
                  "or the investing one that saves most, and every plan sized with the "
                  "network in the loop)")


def simulated_by_alternative(sizing: SizingResult) -> dict[str, dict[str, Any]]:
    v = sizing.verification or {}
    per = dict(v.get("alternatives") or {})
    if "simulated_net_benefit_eur_per_year" in v:
        per.setdefault(v["alternative"], v)
    return per


def alternatives_table(sizing: SizingResult) -> fmt.Table:
    """One row per alternative: recovered energy, capital, annualised cost, saving, net
    benefit, NPV, payback; the simulated recovered energy and net benefit where the
    network simulated the plan."""
    sim = simulated_by_alternative(sizing)
    rows = []
    for name, alt in sizing.alternatives.items():
        s = sim.get(name, {})
        rows.append({"alternative": name + (" (best)" if name == sizing.best else ""),
                     "recovered_mwh_per_year": alt.recovered_mwh_per_year,
                     "capital_eur": alt.capital_eur,
                     "annualised_cost_eur": alt.annualised_cost_eur,
                     "annual_saving_eur": alt.annual_saving_eur,
                     "net_benefit_eur": alt.net_benefit_eur, "npv_eur": alt.npv_eur,
                     "payback_years": (np.nan if alt.payback_years is None
                                       else alt.payback_years),
                     "simulated_mwh_per_year": s.get("simulated_mwh_per_year", np.nan),
                     "simulated_net_benefit_eur_per_year":
                         s.get("simulated_net_benefit_eur_per_year", np.nan)})
    frame = pd.DataFrame(rows)
    reason = {"simulated_mwh_per_year": _NOT_SIMULATED,
              "simulated_net_benefit_eur_per_year": _NOT_SIMULATED}
    t = fmt.format_frame(frame, reasons=reason, labels={
        "recovered_mwh_per_year": "Recovered, predicted [MWh/yr]",
        "net_benefit_eur": "Net benefit, predicted [EUR/yr]",
        "simulated_mwh_per_year": "Recovered, in the network [MWh/yr]",
        "simulated_net_benefit_eur_per_year": "Net benefit, in the network [EUR/yr]"})
    if not any(sim for sim in sim.values()):
        t = _drop(t, {"Recovered, in the network [MWh/yr]",
                      "Net benefit, in the network [EUR/yr]"})
    pay = t.columns.index(fmt.label("payback_years"))
    free = [i for i, a in enumerate(sizing.alternatives.values()) if a.capital_eur <= 0]
    for i in free:
        t.rows[i][pay] = fmt.MISSING
    if free:
        t.notes.insert(0, f"'{fmt.MISSING}' in {t.columns[pay]}: no capital to pay back.")
    t.notes += [f"{n}: {a.note}." for n, a in sizing.alternatives.items() if a.note]
    t.notes.append(f"Burnt in braking resistors without any device: "
                   f"{_n(sizing.burnt_mwh_per_year, _MWH)} MWh/yr (the most any "
                   f"alternative can recover). Net benefit: annual saving minus annualised "
                   f"cost, each device's capital as its equivalent annual cost over its own "
                   f"life (storage: calendar or cycle life); NPV: that net benefit over the "
                   f"appraisal period, the same as cash flows with replacements and a "
                   f"residual value; payback: discounted, 'never' when the net benefit is "
                   f"not positive.")
    return t


def _drop(t: fmt.Table, heads: set[str]) -> fmt.Table:
    keep = [i for i, c in enumerate(t.columns) if c not in heads]
    return fmt.Table([t.columns[i] for i in keep], [[r[i] for i in keep] for r in t.rows],
                     [t.numeric[i] for i in keep],
                     [n for n in t.notes if not any(h in n for h in heads)], t.title)


def plan_table(sizing: SizingResult, name: str | None = None, title: str = "") -> fmt.Table | None:
    """The devices of one plan (default: the best), one row per site that invests."""
    rows = []
    for d in devices(sizing, name):
        techs = " + ".join(t for t, _, _ in d["technologies"])
        kind = " + ".join([*([f"{techs} ESS"] if techs else []),
                           *(["inverter"] if d["inverter_kw"] else [])])
        rows.append({"site": d["site"], "technology": kind,
                     **{k: d[k] for k in ("energy_kwh", "power_kw", "inverter_kw")},
                     "ess_charge_above_v": d["ess_charge_above_v"] if techs else np.nan,
                     "ess_discharge_below_v": d["ess_discharge_below_v"] if techs else np.nan,
                     "inverter_on_voltage_v": (d["inverter_on_voltage_v"]
                                               if d["inverter_kw"] else np.nan),
                     **{k: d[k] for k in ("recovered_mwh_per_year", "capital_eur",
                                          "annual_saving_eur")}})
    if not rows:
        return None
    no_dev = "no device of that kind at the site"
    t = fmt.format_frame(pd.DataFrame(rows), title=title, reasons={
        "ess_charge_above_v": no_dev, "ess_discharge_below_v": no_dev,
        "inverter_on_voltage_v": no_dev})
    empty = {c for i, c in enumerate(t.columns) if i > 1
             and all(r[i].strip("0.") in ("", fmt.MISSING) for r in t.rows)}
    t = _drop(t, empty)
    several = [d for d in devices(sizing, name) if len(d["technologies"]) > 1]
    for d in several:
        t.notes.append(f"{d['site']}: " + ", ".join(
            f"{tech} {_n(e, 'energy_kwh')} kWh / {_n(p, 'power_kw')} kW"
            for tech, e, p in d["technologies"]) + ".")
    return t


def sizes_table(sizing: SizingResult) -> fmt.Table | None:
    """Sizes per alternative and site, the sites with an investment only."""
    frame = sizing.table()
    if frame.empty:
        return None
    frame = frame[(frame["energy_kwh"] >= INVEST_MIN) | (frame["power_kw"] >= INVEST_MIN)
                  | (frame["inverter_kw"] >= INVEST_MIN)]
    if frame.empty:
        return None
    return fmt.format_frame(frame.reset_index(drop=True),
                            title="Sizes per alternative (sites with an investment)")


_VERIFY_ROWS = (  # (label, unit key, predicted key, simulated key)
    ("Recovered (fall in energy drawn + returned)", "mwh_per_year",
     "predicted_mwh_per_year", "simulated_mwh_per_year"),
    ("Net benefit", "eur_per_year", "predicted_net_benefit_eur_per_year",
     "simulated_net_benefit_eur_per_year"),
    ("Taken from the burnt energy / fall in burnt energy", "mwh_per_year",
     "predicted_burnt_reduction_mwh_per_year", "burnt_reduction_mwh_per_year"),
    ("Fall in the metered peak", "kw", "predicted_peak_reduction_kw",
     "metered_peak_reduction_kw"),
    ("Delivered by the devices", "mwh_per_year", None, "delivered_mwh_per_year"),
    ("Returned by inverters", "mwh_per_year", None, "returned_mwh_per_year"),
    ("Fall in energy drawn at the AC side", "mwh_per_year", None,
     "drawn_reduction_mwh_per_year"),
    ("Fall in conductor losses", "mwh_per_year", None, "losses_reduction_mwh_per_year"),
    ("Fall in substation losses", "mwh_per_year", None,
     "substation_losses_reduction_mwh_per_year"),
    ("Fall in curtailed traction", "mwh_per_year", None, "curtailed_reduction_mwh_per_year"),
)


def verification_table(v: dict[str, Any]) -> fmt.Table | None:
    """Predicted against simulated for the verified plan (Quantity, Unit, Predicted,
    Simulated, Difference [%])."""
    if "simulated_mwh_per_year" not in v or "note" in v:
        return None
    rows = []
    for name, unit_key, pk, sk in _VERIFY_ROWS:
        if sk not in v or (unit_key == "kw" and not v.get(pk) and not v.get(sk)):
            continue
        pred = v.get(pk) if pk else None
        sim = v[sk]
        diff = (100.0 * (sim - pred) / abs(pred) if pred else None)
        unit = fmt.unit_of(f"x_{unit_key}")
        rows.append([name, unit.text, fmt.number(pred, f"x_{unit_key}"),
                     fmt.number(sim, f"x_{unit_key}"),
                     _signed(diff)])
    notes = [f"'{fmt.MISSING}' under Predicted: the sizing program does not predict that "
             f"quantity; under Difference: nothing predicted to compare with."]
    if v.get("network_in_loop"):
        kinds = [it.get("kind", "step") for it in v.get("iteration_log", [])]
        notes.append(f"Sized with the network in the loop: {v['iterations']} iterations "
                     f"({kinds.count('step')} steps of the loop, "
                     f"{kinds.count('threshold')} threshold trials, "
                     f"{kinds.count('search')} rounds of the local search"
                     + (", and the chosen plan's prediction from a probe around it as built"
                        if "prediction" in kinds else "")
                     + "; the iteration log is in summary.json).")
        if v.get("local_search"):
            from essize.sizing.search import describe

            text = describe(v["local_search"])
            notes.append(text[:1].upper() + text[1:] + ".")
    else:
        notes.append("Sized on per-site profiles alone (a screening: essize size --fast, or "
                     "sizing.network_in_loop without this alternative): not the network's "
                     "optimum, not for a decision.")
    band = v.get("threshold_band")
    if band and band["tolerance_v"] > 0:
        edges = [band["minus_edge_net_benefit_eur_per_year"],
                 band["plus_edge_net_benefit_eur_per_year"]]
        notes.append(f"Across the controllers' tolerance ({fmt.number(band['tolerance_v'], 'x_v')}"
                     f" V, every threshold offset together): net benefit "
                     + " and ".join(fmt.number(e, "x_eur") for e in edges)
                     + " EUR/yr at the band's edges (thresholds lower, higher).")
    return fmt.Table(["Quantity", "Unit", "Predicted", "Simulated", "Difference [%]"], rows,
                     [False, False, True, True, True], notes,
                     f"Verification in the network: the {v['alternative']} plan")


_PERIOD_KEYS = ("days_per_year", "hours", "substations_ac_kwh_per_h", "returned_ac_kwh_per_h",
                "regenerated_kwh_per_h", "resistor_kwh_per_h", "burnt_share_pct",
                "losses_kwh_per_h", "substation_losses_kwh_per_h", "curtailed_pct",
                "max_substation_kw", "max_substation_load_pct",
                "max_substation_1min_load_pct", "min_train_voltage_v", "max_train_voltage_v")
_PERIOD_REASONS = {"max_substation_load_pct": "the study gives no substation rating",
                   "max_substation_1min_load_pct": "the study gives no substation rating"}


def period_tables(prof: ProfileResult, full: bool = False) -> list[fmt.Table]:
    """Per scenario: its periods as columns, the quantities as rows (so that a study with
    many periods still fits the page); ``full``: every column of the periods table."""
    frame = prof.periods.drop(columns=["run"])
    keys = [c for c in frame.columns if c not in ("scenario", "period")] if full else [
        c for c in _PERIOD_KEYS if c in frame.columns and (
            full or not frame[c].isna().all())]
    out = []
    for scenario, block in frame.groupby("scenario", sort=False):
        t = fmt.format_frame(block[["period", *keys]].reset_index(drop=True),
                             reasons=_PERIOD_REASONS)
        tt = fmt.transpose(t, "Quantity")
        tt.title = f"Scenario {scenario}: per period (energies per hour of service)"
        out.append(tt)
    return out


def energy_balance_table(prof: ProfileResult) -> fmt.Table:
    """The energy balance of an average service day [kWh], its residuals in a note."""
    eb = prof.annual.day_balance_kwh
    items = [(k, v) for k, v in eb.items() if not k.startswith("residual")]
    t = fmt.key_value(items, title="Energy balance of an average service day")
    res = max(abs(eb.get("residual_relative", 0.0)), abs(eb.get("residual_ac_relative", 0.0)))
    t.notes.append("The DC and AC balances close to "
                   + (f"better than {fmt.NOISE_REL:g} of their largest term (round-off)."
                      if res < fmt.NOISE_REL else
                      f"{res:.1e} of their largest term (relative residual)."))
    return t


def surplus_table(prof: ProfileResult, sites: list[str] | None = None,
                  title: str = "") -> fmt.Table | None:
    """Per site (rows; ``sites`` only, if given): the surplus a receptive device would
    absorb per period [kWh/h] (scenarios weighted by their days) and its peak [kW]."""
    summ = prof.site_summary()
    if sites is not None:
        summ = summ[summ["site"].isin(sites)]
    if summ.empty:
        return None
    wide = summ.pivot_table(index="site", columns="period", values="surplus_kwh_per_h",
                            sort=False)
    peak = summ.groupby("site", sort=False)["peak_surplus_kw"].max()
    frame = pd.DataFrame({"site": wide.index,
                          **{f"surplus_{p}_kwh_per_h": wide[p].to_numpy()
                             for p in wide.columns},
                          "peak_surplus_kw": peak.reindex(wide.index).to_numpy()})
    labels = {f"surplus_{p}_kwh_per_h": f"Surplus, {p} [kWh/h]" for p in wide.columns}
    return fmt.format_frame(frame, title=title, labels=labels)


def devices_thresholds(sizing: SizingResult, name: str) -> tuple[float, float, float]:
    """An alternative's controller thresholds [V]: ESS charge above, ESS discharge below,
    inverter on."""
    from essize.sizing.thresholds import controller_thresholds

    alt = sizing.alternatives[name]
    return alt.thresholds or controller_thresholds(sizing.study)


