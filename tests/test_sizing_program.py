"""The site program by its families of constraints (essize.sizing.program), the programs a
session keeps (essize.sizing.program_cache) and the package's names (essize.sizing).

Hand case: the pulse of tests/test_sizing.py (one window repeated W times a year, a surplus
pulse of S kW for tau_s s, later a demand of Q kW for tau_q s): with free storage of one
technology and no inverter the optimum stores the whole pulse, p = S and E = eta_c S
tau_s / 3600 / (soc_max - soc_min), and discharges eta_c eta_d S tau_s / 3600 W kWh/yr.
"""

from __future__ import annotations

import dataclasses
import importlib
import subprocess
import sys
from pathlib import Path

import cvxpy as cp
import numpy as np
import pytest

import essize.sizing as sizing
from essize import session
from essize.session import Session
from essize.sizing.program import FAMILIES, Bounds, SiteProgram
from essize.sizing.program_cache import ProgramCache, current_programs, solve_cached
from essize.sizing.solution import SiteSolution, no_investment
from tests.test_sizing import RTOL, S_KW, TAU_S, W, econ, pulse, random_site, tech

ROOT = Path(__file__).resolve().parents[1]

# each family's constraints by name, for one technology (k = 0)
STORAGE = {"charge_within_power[0]", "discharge_within_power[0]", "soc_at_least[0]",
           "soc_at_most[0]", "soc_balance[0]", "annual_discharge"}
NAMES = {
    "discharge": {"discharge_within_demand"},
    "capacity": {"energy_at_most", "power_at_most", "energy_at_least", "power_at_least",
                 "c_rate"},
    "storage": STORAGE,
    "inverter": {"intake_within_rating", "rating_at_most", "rating_at_least"},
    "intake_floor": {"intake_floor"},
    "surplus": {"absorbed_within_surplus"},
    "demand_charge": {"metered_peak"},
}


def _network(data):
    """``data`` with network-measured values per step (the coupling loop's)."""
    rng = np.random.default_rng(3)
    n = data.n_steps
    return dataclasses.replace(data, absorb_factor=rng.uniform(-0.3, 0.2, n),
                               discharge_factor=rng.uniform(0.9, 1.3, n))


@pytest.mark.parametrize(("network", "charge", "devices", "families"), [
    (False, False, (True, True), ["discharge", "capacity", "storage", "inverter", "surplus"]),
    (False, True, (True, True), ["discharge", "capacity", "storage", "inverter", "surplus",
                                 "demand_charge"]),
    (False, True, (True, False), ["discharge", "capacity", "storage", "surplus",
                                  "demand_charge"]),
    (True, True, (True, True), ["discharge", "capacity", "storage", "inverter",
                                "intake_floor", "surplus"]),
    (True, False, (False, True), ["inverter", "intake_floor", "surplus"]),
])
def test_each_family_holds_its_constraints_by_name_in_the_programs_order(
        network: bool, charge: bool, devices: tuple[bool, bool], families: list[str]) -> None:
    """The program is its families, assembled in the order of FAMILIES (the solver's rows):
    the families a program has (a demand charge only in the nearest-site picture with an
    ESS, the intake floor only with the network's values), each constraint named, and the
    problem's constraints exactly theirs in that order."""
    data = random_site(np.random.default_rng(7))
    data = _network(data) if network else data
    program = SiteProgram(data, (tech(),), charge, devices=devices)
    assert list(program.families) == families
    assert [f for f in FAMILIES if f in program.families] == families
    for name, constraints in program.families.items():
        assert set(constraints) == NAMES[name], name
        assert all(isinstance(c, cp.Constraint) for c in constraints.values())
    assembled = [c for fam in program.families.values() for c in fam.values()]
    assert [c.id for c in program.problem.constraints] == [c.id for c in assembled]
    terms = program.objective_terms
    assert len(terms["cost"]) == (3 if devices[0] else 0) + (1 if devices[1] else 0)
    assert len(terms["demand_charge"]) == ("demand_charge" in families)


def test_storage_has_its_state_of_charge_per_technology() -> None:
    """Two technologies: the storage family holds each one's power limits, state-of-charge
    bounds and balance, and one annual discharge (a vector over them)."""
    techs = (tech(name="a"), tech(name="b", soc_min=0.1))
    program = SiteProgram(pulse(), techs, False, devices=(True, False))
    assert set(program.families["storage"]) == {
        f"{name}[{k}]" for k in range(2) for name in (
            "charge_within_power", "discharge_within_power", "soc_at_least", "soc_at_most",
            "soc_balance")} | {"annual_discharge"}


def test_the_pulse_optimum_and_its_binding_families() -> None:
    """The pulse's closed form (module docstring; a_E = 1000 EUR/kWh/yr and a_P = 10
    EUR/kW/yr leave a margin per kW, so p = S): P = S, E = eta_c S tau_s / 3600, the
    discharge eta_c eta_d S tau_s / 3600 W a year, the objective a_E E + a_P S - price x
    that; the surplus family binds (all the surplus is absorbed) and so does the power
    limit while charging."""
    t = tech()
    a_e, a_p = 1000.0, 10.0
    program = SiteProgram(pulse(), (t,), False, devices=(True, False))
    sol = program.solve(econ([t], {"t": a_e}, {"t": a_p}), True, False)
    e_star = 0.9 * S_KW * TAU_S / 3600                       # kWh, soc window 1
    delivered = W * 0.81 * S_KW * TAU_S / 3600                # kWh/yr
    assert sol.power_kw[0] == pytest.approx(S_KW, rel=RTOL)
    assert sol.energy_kwh[0] == pytest.approx(e_star, rel=RTOL)
    assert sol.recovered_kwh_per_year == pytest.approx(delivered, rel=RTOL)
    assert sol.objective_keur * 1e3 == pytest.approx(a_e * e_star + a_p * S_KW
                                                     - 0.1 * delivered, rel=RTOL)
    absorbed = program.families["surplus"]["absorbed_within_surplus"]
    assert np.max(np.abs(absorbed.expr.value)) < 1e-6      # binds at every step [MW]
    power = program.families["storage"]["charge_within_power[0]"]
    assert np.max(np.abs(power.expr.value)) < 1e-6


def test_bounds_set_the_capacity_and_inverter_families() -> None:
    """A trust region's bounds [kWh, kW] hold the sizes: the capacity family's and the
    inverter family's bounds bind where the region is narrow."""
    t = tech()
    e = econ([t], {"t": 1.0}, {"t": 1.0}, export=0.05, a_inv=1.0)
    region = Bounds(np.array([1.0]), np.array([1.5]), np.array([100.0]), np.array([120.0]),
                    50.0, 60.0)
    sol = SiteProgram(pulse(), (t,), False).solve(e, True, True, bounds=region)
    assert 1.0 - 1e-6 <= sol.energy_kwh[0] <= 1.5 + 1e-6
    assert 100.0 - 1e-4 <= sol.power_kw[0] <= 120.0 + 1e-4
    assert 50.0 - 1e-4 <= sol.inverter_kw <= 60.0 + 1e-4


def test_a_site_solution_is_built_by_keywords() -> None:
    with pytest.raises(TypeError):
        SiteSolution("A", ("t",), np.zeros(1), np.zeros(1), 0.0, np.zeros(1), 0.0, 0.0,
                     0.0, 0.0, "optimal", 0, 0.0, 0.0)          # type: ignore[misc]
    nothing = no_investment("A", (tech(),))
    assert nothing.status == "no investment"
    assert nothing.recovered_kwh_per_year == 0.0


# --------------------------------------------------------------------------------------
# the programs kept (essize.sizing.program_cache)


def _solve(cache: ProgramCache | None, e=None) -> SiteSolution:
    t = tech()
    e = e or econ([t], {"t": 1.0}, {"t": 1.0}, export=0.05, a_inv=1.0)
    sol, _ = solve_cached(pulse(), ("cache-test", None), "both", ("A",), (t,), False, e,
                          True, True, "CLARABEL", "test", cache=cache)
    return sol


def test_a_cleared_or_fresh_cache_builds_again_and_gives_the_same_solution() -> None:
    """The programs are held on a ProgramCache: solved again, the compiled program is
    reused (its solution the same to round-off: a compiled program's first solve and its
    later ones differ in the last digits); cleared, or in a fresh cache, it is built again
    and its solution is the first one's to the last digit."""
    cache = ProgramCache()
    first = _solve(cache)
    (program,) = cache.compiled.values()
    again = _solve(cache)
    assert next(iter(cache.compiled.values())) is program
    cache.clear()
    assert len(cache) == 0
    rebuilt = _solve(cache)
    assert next(iter(cache.compiled.values())) is not program
    fresh = _solve(ProgramCache())
    for f in ("energy_kwh", "power_kw", "inverter_kw", "objective_keur",
              "discharged_kwh_per_year", "exported_kwh_per_year"):
        value = np.asarray(getattr(first, f))
        for sol in (rebuilt, fresh):
            assert np.array_equal(np.asarray(getattr(sol, f)), value), f
        assert np.asarray(getattr(again, f)) == pytest.approx(value, rel=1e-12), f


def test_the_default_cache_is_the_current_sessions() -> None:
    """Without a cache given, the jobs use the current session's programs
    (essize.session): a session of its own starts with none and keeps its own."""
    outer = current_programs()
    with session.use(Session()) as mine:
        assert current_programs() is not outer
        assert len(current_programs()) == 0
        sol = _solve(None)
        assert len(current_programs().compiled) == 1
        mine.clear()
        assert len(current_programs()) == 0
    assert current_programs() is outer
    assert sol.power_kw[0] > 0


# --------------------------------------------------------------------------------------
# the package's names


def test_the_package_hands_on_its_public_names_from_their_modules() -> None:
    """Every name of essize.sizing.__all__ is loaded from its submodule (a class or
    function is the one its module defines); none is private, and the private names the
    package handed on before are gone."""
    assert all(not name.startswith("_") for name in sizing.__all__)
    assert "sizing_sites" in dir(sizing)
    for name in sizing.__all__:
        value = getattr(sizing, name)
        module = getattr(value, "__module__", None)
        if callable(value) and module is not None:
            assert module.startswith("essize.sizing."), name
            assert getattr(importlib.import_module(module), name) is value, name
    for gone in ("_PROGRAMS", "_nothing", "_program", "_sites"):
        with pytest.raises(AttributeError):
            getattr(sizing, gone)


def test_the_plans_import_the_sizing_without_its_programs() -> None:
    """essize.plans takes the economics and the controller thresholds from essize.sizing
    and the sizing's verification evaluates plans: importing the plans first (in a fresh
    process) works and loads neither the sizing's programs nor CVXPY."""
    code = ("import sys, essize.plans, essize.sizing.verification\n"
            "print('cvxpy' in sys.modules, 'essize.sizing.program' in sys.modules)\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=ROOT, timeout=120, check=False)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["False", "False"]
