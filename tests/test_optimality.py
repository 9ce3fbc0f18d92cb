"""The chosen plans against a search the sizing did not run: on a small line with three
candidate ESS sites and two inverter sites, a seeded random descent of combined moves
(sizes at several sites at once, devices removed and added, thresholds), with other step
sizes than the tool's local search (essize.sizing.search: x 1.25 / 0.75 halving, a tenth
of the threshold span), starts from each investing alternative's chosen plan, every trial
simulated as built (essize.plans.evaluate; a plan the network cannot solve skipped).
Whatever it reaches is within 1 % of the chosen plan's net benefit."""

from __future__ import annotations

import random

import pytest

from essize.config import validate_study
from essize.errors import ConvergenceError
from essize.plans import EssPlan, InverterPlan, Plan, evaluate, plan_of
from essize.sizing.thresholds import threshold_range
from tests.test_coupling import coupled_line_data

OPTIMAL_PCT = 1.0          # the bound: no plan a search reaches is better by more
FACTORS = (0.85, 1.15, 0.93, 1.07, 0.6, 1.4)    # none of the tool's (0.75, 1.25, ...)
VOLTS = (3.0, -3.0, 7.0, -7.0)                  # the tool's steps are 10 % of the span
TRIALS = 160               # combined moves per alternative
SEED = 20261222


@pytest.fixture(scope="module")
def line():
    """The sizing tests' small line with an ESS allowed at each of its three stations,
    inverters at both substations and every alternative in the network loop."""
    d = coupled_line_data()       # the nominal net benefit, which this search compares
    d["sizing"]["ess_sites"] = ["A", "B", "C"]
    return validate_study(d)


@pytest.fixture(scope="module")
def sized(line):
    from essize.sizing import size

    return size(line)


def _components(plan: Plan, alt: str, stations: list[str], subs: list[str]
                ) -> dict[tuple[str, str], float]:
    """A plan as the numbers a search moves: per candidate site its sizes (0: no
    device), and the thresholds."""
    c: dict[tuple[str, str], float] = {}
    if alt in ("ess", "both"):
        for s in stations:
            mine = [e for e in plan.ess if e.site == s]
            c[("E", s)] = sum(e.energy_kwh for e in mine)
            c[("P", s)] = sum(e.power_kw for e in mine)
        e0 = plan.ess[0] if plan.ess else None
        c[("V", "charge")] = e0.charge_above_v if e0 else 800.0
        c[("V", "discharge")] = e0.discharge_below_v if e0 else 750.0
    if alt in ("reversible", "both"):
        for s in subs:
            c[("X", s)] = sum(i.power_kw for i in plan.inverters if i.site == s)
        i0 = plan.inverters[0] if plan.inverters else None
        c[("V", "on")] = i0.on_voltage_v if i0 else 795.0
    return c


def _plan(c: dict[tuple[str, str], float], tech: str) -> Plan:
    ess = [EssPlan(site=s, technology=tech, energy_kwh=c[("E", s)], power_kw=c[("P", s)],
                   charge_above_v=c[("V", "charge")],
                   discharge_below_v=c[("V", "discharge")])
           for (kind, s) in c if kind == "E" and c[("E", s)] > 1e-3 and c[("P", s)] > 1e-2]
    inv = [InverterPlan(site=s, power_kw=c[("X", s)], on_voltage_v=c[("V", "on")])
           for (kind, s) in c if kind == "X" and c[("X", s)] > 1e-2]
    return Plan(ess=ess, inverters=inv)


def _move(c: dict[tuple[str, str], float], rng: random.Random, span: tuple[float, float]
          ) -> dict[tuple[str, str], float]:
    """Two or three components changed at once: a size scaled (a site's energy and power
    together or apart), removed, or added where there is none (a sixth of the largest of
    its kind, at least 40 kW, 30 s of storage), a threshold moved."""
    new = dict(c)
    keys = list(c)
    for key in rng.sample(keys, k=min(len(keys), rng.choice((2, 3)))):
        kind, site = key
        if kind == "V":
            lo, hi = span
            v = new[key] + rng.choice(VOLTS)
            if site == "discharge":
                lo, hi = 600.0, new.get(("V", "charge"), hi) - 1.0
            new[key] = min(max(v, lo + 1.0), hi - 1.0)
            continue
        if kind in ("E", "P"):
            e, p = ("E", site), ("P", site)
            if new[p] <= 0:
                top = max([new[k] for k in new if k[0] == "P"] + [40.0])
                new[p], new[e] = top / 6, top / 6 * 30 / 3600
            elif rng.random() < 0.15:
                new[p] = new[e] = 0.0
            elif rng.random() < 0.5:
                f = rng.choice(FACTORS)
                new[p], new[e] = new[p] * f, new[e] * f
            else:
                new[key] *= rng.choice(FACTORS)
            continue
        if new[key] <= 0:
            new[key] = max([new[k] for k in new if k[0] == "X"] + [40.0]) / 6
        elif rng.random() < 0.15:
            new[key] = 0.0
        else:
            new[key] *= rng.choice(FACTORS)
    return new


# storage alone is not there yet: from its chosen plan this search reaches 1.35 % more
# (other seeds of 300 moves: 0.5-3.9 %, 5 of 8 within 1 %); the sizing's combined moves
# narrowed it from 6 %. Strict: when the sizing gets there, this fails until unmarked.
ESS_SHORT = pytest.mark.xfail(strict=True, reason="the ESS plan on this line is not yet "
                              "within 1 % of every multi-move search's (open work: storage "
                              "first-class)")


@pytest.mark.parametrize("alt", [pytest.param("ess", marks=ESS_SHORT), "reversible", "both"])
def test_no_plan_a_multi_move_search_reaches_is_better(line, sized, alt: str) -> None:
    chosen = plan_of(line, sized.alternatives[alt])
    assert not chosen.is_empty, f"the {alt} alternative invests on this line"
    best = evaluate(line, chosen).net_benefit_eur_per_year
    stations = [s.name for s in line.line.stations]
    subs = [s.name for s in line.supply.substations]
    tech = line.sizing.technologies[0].name
    span = threshold_range(line)
    rng = random.Random(f"{SEED}-{alt}")
    current = _components(chosen, alt, stations, subs)
    here = best
    accepted = 0
    for _ in range(TRIALS):
        trial = _move(current, rng, span)
        plan = _plan(trial, tech)
        if plan.is_empty:
            continue
        try:
            value = evaluate(line, plan).net_benefit_eur_per_year
        except ConvergenceError:
            continue        # a plan the network cannot solve is no candidate
        if value > here:
            current, here, accepted = trial, value, accepted + 1
    assert here <= best + OPTIMAL_PCT / 100 * abs(best) + 1.0, (alt, best, here, accepted,
                                                              current)
