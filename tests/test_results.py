"""The results layer (essize.results): the year weights of the runs against a hand count,
every annual sum through them, and each figure computed once per profile result."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from essize import results


def fake_profile() -> SimpleNamespace:
    """Two scenarios: "weekday" (250 d/yr) with one steady-state window serving two periods
    (scales 3 and 5: the window repeated 3 and 5 times a day), and "sunday" (50 d/yr) with a
    whole-day run listed under two periods. Substation AC power: 2 MW for 10 steps of 60 s
    in the window, 1 MW for 20 steps of 30 s in the day run."""
    window = SimpleNamespace(periodic=True, dt_s=60.0, t_s=np.arange(10) * 60.0,
                             result=SimpleNamespace(p_sub_ac_w=np.full((10, 1), 2e6),
                                                    p_demand_w=np.full((10, 1), -1e5)))
    day = SimpleNamespace(periodic=False, dt_s=30.0, t_s=np.arange(20) * 30.0,
                          result=SimpleNamespace(p_sub_ac_w=np.full((20, 1), 1e6),
                                                 p_demand_w=np.zeros((20, 1))))
    periods = pd.DataFrame({
        "scenario": ["weekday", "weekday", "sunday", "sunday"],
        "period": ["am", "pm", "am", "pm"],
        "run": ["weekday/w", "weekday/w", "sunday/day", "sunday/day"],
        "days_per_year": [250.0, 250.0, 50.0, 50.0],
        "scale": [3.0, 5.0, 1.0, 1.0]})
    return SimpleNamespace(periods=periods, runs={"weekday/w": window, "sunday/day": day},
                           scenarios=pd.DataFrame({"scenario": ["weekday", "sunday"],
                                                   "days_per_year": [250.0, 50.0]}))


def test_window_weights_are_days_times_the_period_scale() -> None:
    assert results.window_weights(fake_profile()) == {
        ("weekday", "weekday/w"): [("am", 750.0), ("pm", 1250.0)],
        ("sunday", "sunday/day"): [("day", 50.0)]}


def test_year_weights_sum_each_runs_windows() -> None:
    prof = fake_profile()
    weights = results.year_weights(prof)
    assert weights == {"weekday/w": 2000.0, "sunday/day": 50.0}
    by_windows = {run: sum(w for _, w in ws)
                  for (_, run), ws in results.window_weights(prof).items()}
    assert weights == pytest.approx(by_windows, rel=1e-15)


def test_per_year_mwh_against_a_hand_count() -> None:
    # window: 2 MW x 600 s = 1200 MJ = 1/3 MWh, 2000 times a year; day: 1 MW x 600 s =
    # 1/6 MWh, 50 times a year
    got = results.per_year_mwh(fake_profile(), {"drawn": lambda r: r.result.p_sub_ac_w})
    assert got["drawn"] == pytest.approx(2000 / 3 + 50 / 6, rel=1e-12)


def test_days_per_year_adds_the_scenarios() -> None:
    assert results.days_per_year(fake_profile()) == 300.0


def test_metered_peak_wraps_a_steady_state_window() -> None:
    p = np.zeros((4, 1))
    p[3, 0], p[0, 0] = 4e6, 2e6   # the last and the first step: one interval if it wraps
    window = SimpleNamespace(periodic=True, dt_s=60.0, result=SimpleNamespace(p_sub_ac_w=p))
    prof = SimpleNamespace(runs={"w": window})
    assert results.metered_peaks_kw(prof, 120.0)[0] == pytest.approx(3e3, rel=1e-12)
    window.periodic = False
    assert results.metered_peaks_kw(prof, 120.0)[0] == pytest.approx(2e3, rel=1e-12)


def test_en50163_limits_of_750_v() -> None:
    assert results.en50163_limits(750.0) == {"u_min1_v": 500.0, "u_n_v": 750.0,
                                             "u_max1_v": 900.0, "u_max2_v": 1000.0}
    assert results.en50163_limits(None) == {}


class CountingProfile(SimpleNamespace):
    """A profile whose energy balance counts its calls."""

    def energy_balance(self) -> dict[str, float]:
        self.calls += 1
        return {"substations_ac_kwh": 10.0, "ess_charge_kwh": 0.0, "ess_discharge_kwh": 0.0,
                "trains_net_kwh": 8.0, "losses_kwh": 1.0, "substation_losses_kwh": 0.5,
                "resistor_kwh": 2.0, "returned_ac_kwh": 0.0, "substations_kwh": 9.5}


def test_annual_figures_are_computed_once_and_handed_out_as_copies() -> None:
    base = fake_profile()
    prof = CountingProfile(**vars(base), calls=0,
                           weights=pd.Series({"weekday": 250 / 300, "sunday": 50 / 300}))
    annual = results.AnnualResults(prof)
    first = annual.day_balance_kwh
    first["resistor_kwh"] = -1.0            # a caller's change stays its own
    assert annual.day_balance_kwh["resistor_kwh"] == 2.0
    assert annual.burnt_mwh_per_year == pytest.approx(2.0 * 300 / 1e3)
    # regenerated on an average day: the weekday's window gives 0.1 MW x 600 s x 8 a day
    assert annual.regenerated_kwh_per_day == pytest.approx(250 / 300 * 0.1e3 * 600 / 3600 * 8)
    assert annual.balance_mwh["burnt_mwh_per_year"] == annual.burnt_mwh_per_year
    assert prof.calls == 1
