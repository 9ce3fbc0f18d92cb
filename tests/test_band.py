"""The controllers' tolerance (essize.sizing.band): the thresholds chosen for the worst of
the net benefit as set and with every threshold offset by -/+ the tolerance, against a
hand calculation on a one-site line, and the band reported for every investing plan."""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest

from essize.config import validate_study
from essize.sizing import band
from essize.sizing.alternative import AlternativeResult
from essize.sizing.economics import Economics
from essize.sizing.solution import no_investment
from essize.sizing.thresholds import offset_thresholds, threshold_tolerance
from essize.sizing.trials import Coupled
from tests.test_sizing import small_line_data

CLIFF_V = 795.0     # below it the inverter returns the rectifiers' own power here


def _net(on_v: float) -> float:
    """A one-site line's net benefit against its inverter's on-voltage [EUR/yr], as a
    hand-made response: 1,000 at the cliff, 10 EUR/yr less a volt above it (less surplus
    reaches the inverter), -2,000 below it."""
    return 1000.0 - 10.0 * (on_v - CLIFF_V) if on_v >= CLIFF_V else -2000.0


def _study(tolerance_v: float | None):
    d = small_line_data(network=True)
    d["sizing"].update(inverter_sites=["S1"], ess_sites=[], alternatives=["none", "reversible"])
    if tolerance_v is not None:
        d["sizing"]["threshold_tolerance_v"] = tolerance_v
    return validate_study(d)


def test_the_default_tolerance_is_one_percent_of_the_nominal_voltage() -> None:
    assert threshold_tolerance(_study(None)) == pytest.approx(7.5)     # 750 V nominal
    assert threshold_tolerance(_study(2.0)) == 2.0


def test_offset_thresholds_act_lower_and_stay_below_u_max() -> None:
    span = (790.0, 820.0)
    assert offset_thresholds((800.0, 750.0, 805.0), 5.0, span) == (795.0, 745.0, 800.0)
    assert offset_thresholds((800.0, 750.0, 805.0), -25.0, span) == (820.0, 775.0, 820.0)
    # the discharge threshold stays 1 V below the charge one
    assert offset_thresholds((800.0, 799.5, 805.0), -25.0, span)[1] == 819.0


def test_robust_thresholds_by_hand(monkeypatch) -> None:
    """Tolerance 5 V, the on-voltage set at 796 V, 1 V above the cliff (the nominal
    optimum is the cliff itself). By hand, worst(v) = min(N(v - 5), N(v), N(v + 5)) is
    -2,000 for v < 800 V (the reading 5 V high puts the inverter below the cliff) and
    N(v + 5) = 900 - 10 (v - 800) above: the best worst case is 900 EUR/yr at 800 V. The
    search from 796 V in steps of 5, 2.5 and 1.25 V: 801 V (worst 890), then no step
    gains; it ends within its last step (1.25 V) of 800 V. The nominal figure falls from
    990 to 940 EUR/yr, the worst case rises from -2,000 to 890."""
    study = _study(5.0)
    from essize.sizing import trials

    serial = lambda fn, items, min_work=0: [fn(*item) for item in items]  # noqa: E731
    monkeypatch.setattr(band, "map_runs", serial)
    monkeypatch.setattr(trials, "map_runs", serial)
    monkeypatch.setattr(band, "_edge", lambda s, alt, off: _net(alt.thresholds[2] + off))
    monkeypatch.setattr(trials, "evaluate_trial", lambda s, alt, near=None: SimpleNamespace(
        net_benefit_eur_per_year=_net(alt.thresholds[2]), recovered_mwh_per_year=1.0))
    techs = tuple(study.sizing.technologies)
    site = dataclasses.replace(no_investment("S1", techs), inverter_kw=300.0)
    alt = AlternativeResult("reversible", {"S1": site}, Economics.from_sizing(study),
                            thresholds=(800.0, 750.0, 796.0))
    start = Coupled(alt, SimpleNamespace(net_benefit_eur_per_year=_net(796.0),
                                         recovered_mwh_per_year=1.0))
    log: list = []
    found, b = band.robust_thresholds(study, start, {"S1": ("S1", None)}, log)
    on_v = found.alternative.thresholds[2]
    assert on_v == pytest.approx(801.0)
    assert abs(on_v - 800.0) <= 1.25
    assert (b.nominal, b.minus, b.plus) == pytest.approx((940.0, 990.0, 890.0))
    assert b.worst == pytest.approx(890.0)
    assert b.worst >= 900.0 - 10.0 * 1.25
    assert [it.kind for it in log] == ["threshold"]
    # with no tolerance nothing moves
    found0, b0 = band.robust_thresholds(_study(0.0), start, {"S1": ("S1", None)}, [])
    assert found0 is start
    assert b0 is None


def test_every_investing_plan_reports_its_band() -> None:
    """On the small line with the default tolerance (7.5 V): every investing alternative
    has its band in the verification, its worst case at most its nominal figure, and the
    edges are what the plan earns with its thresholds offset."""
    from essize.sizing import size

    d = small_line_data(network=True)
    d["sizing"].update(inverter_sites=["S1", "S2"], inverter={"cost_eur_per_kw": 30.0},
                       alternatives=["none", "reversible"])
    study = validate_study(d)
    r = size(study)
    v = r.verification["alternatives"]["reversible"]["threshold_band"]
    assert v["tolerance_v"] == pytest.approx(7.5)
    assert v["worst_net_benefit_eur_per_year"] <= v["net_benefit_eur_per_year"]
    alt = r.alternatives["reversible"]
    edge = band._edge(study, alt, -7.5)
    assert edge == pytest.approx(v["minus_edge_net_benefit_eur_per_year"], rel=1e-9)
    assert np.isfinite(v["plus_edge_net_benefit_eur_per_year"])
