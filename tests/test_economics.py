"""The economic convention (essize.sizing.economics.CONVENTION) against cash-flow tables
written out by hand: the equivalent annual cost over each device's life, an NPV over the
appraisal period equal to the discounted cash flows with replacements and a residual
value, and a discounted payback."""

from __future__ import annotations

import math

import pytest

from essize.sizing.economics import (
    CONVENTION,
    Outlay,
    annuity_factor,
    cash_flow_npv_eur,
    crf,
    discounted_payback_years,
    replacements,
    residual_value_eur,
)

R = 0.07


def _table_npv(rows: list[tuple[float, float]]) -> float:
    """The NPV of a cash-flow table of (time [yr], amount [EUR]) rows, discounted at R."""
    return sum(amount * (1.0 + R) ** -t for t, amount in rows)


def test_an_inverter_that_outlives_the_appraisal_by_hand() -> None:
    """An inverter of 100,000 EUR and 25 years in a 20-year appraisal, saving 15,000 EUR a
    year net of O&M, at 7 %. By hand: AF(5) = 4.100197, AF(20) = 10.594014, AF(25) =
    11.653583; the residual value at year 20 (5 years left) is 100,000 x 4.100197 /
    11.653583 = 35,184.0 EUR, worth 35,184.0 x 1.07^-20 = 9,092.2 EUR now; the savings are
    worth 15,000 x 10.594014 = 158,910.2 EUR: NPV = -100,000 + 158,910.2 + 9,092.2 =
    68,002.4 EUR, and (15,000 - 100,000 / 11.653583) x 10.594014 by the equivalent annual
    cost gives the same."""
    inverter = Outlay(100_000.0, 25.0)
    assert residual_value_eur(inverter, R, 20.0) == pytest.approx(35_184.0, abs=0.1)
    table = [(0.0, -100_000.0)] + [(float(t), 15_000.0) for t in range(1, 21)]
    table.append((20.0, 35_184.006))
    assert _table_npv(table) == pytest.approx(68_002.4, abs=0.1)
    assert cash_flow_npv_eur([inverter], 15_000.0, R, 20.0) == pytest.approx(68_002.4, abs=0.1)
    eac = (15_000.0 - 100_000.0 * crf(R, 25.0)) * annuity_factor(R, 20.0)
    assert eac == pytest.approx(68_002.4, abs=0.1)
    # annualised over the appraisal instead (the convention not chosen), the inverter's 5
    # years beyond it would be given away: the NPV less the residual value's 9,092.2 EUR
    assert (15_000.0 - 100_000.0 * crf(R, 20.0)) * annuity_factor(R, 20.0) == \
        pytest.approx(68_002.4 - 9_092.2, abs=0.1)


def test_storage_replaced_within_the_appraisal_by_hand() -> None:
    """A storage energy part of 40,000 EUR whose cycles last 4.5 years: bought now and
    again at 4.5, 9, 13.5 and 18 years; at year 20 the last one is 2 years old, worth
    40,000 AF(2.5) / AF(4.5) (the annual cost payments left on it). The table's NPV equals
    the equivalent annual cost's, for any saving."""
    energy = Outlay(40_000.0, 4.5)
    assert replacements(energy, 20.0) == [4.5, 9.0, 13.5, 18.0]
    rv = 40_000.0 * annuity_factor(R, 2.5) / annuity_factor(R, 4.5)
    assert residual_value_eur(energy, R, 20.0) == pytest.approx(rv, rel=1e-12)
    for saving in (0.0, 8_000.0, 20_000.0):
        table = [(0.0, -40_000.0)] + [(t, -40_000.0) for t in (4.5, 9.0, 13.5, 18.0)]
        table += [(float(t), saving) for t in range(1, 21)] + [(20.0, rv)]
        by_eac = (saving - 40_000.0 * crf(R, 4.5)) * annuity_factor(R, 20.0)
        assert _table_npv(table) == pytest.approx(by_eac, rel=1e-9, abs=1e-6)
        assert cash_flow_npv_eur([energy], saving, R, 20.0) == pytest.approx(by_eac,
                                                                              rel=1e-9,
                                                                              abs=1e-6)


def test_a_device_that_ends_its_life_with_the_appraisal_leaves_no_residual_value() -> None:
    assert residual_value_eur(Outlay(10_000.0, 10.0), R, 20.0) == 0.0
    assert replacements(Outlay(10_000.0, 10.0), 20.0) == [10.0]


def test_discounted_payback_by_hand() -> None:
    """100,000 EUR saving 15,000 EUR a year at 7 %: after 9 years the discounted savings
    are 15,000 x AF(9) = 15,000 x 6.515232 = 97,728.5 EUR, 2,271.5 short; year 10 brings
    15,000 x 1.07^-10 = 7,625.2 EUR: 9 + 2,271.5 / 7,625.2 = 9.298 years (the simple
    payback, 100,000 / 15,000 = 6.7 years, ignores the discounting)."""
    pay = discounted_payback_years([Outlay(100_000.0, 25.0)], 15_000.0, R)
    assert pay == pytest.approx(9.2979, abs=1e-4)


def test_a_replacement_before_the_payback_delays_it() -> None:
    """At r = 0, 10,000 EUR of storage saving 4,000 EUR a year, replaced every 2.8 years:
    -6,000 after year 1, -2,000 after year 2; the replacement at 2.8 is paid in year 3
    (-12,000, then -8,000 at its end), -4,000 after year 4, 0 at the end of year 5."""
    assert discounted_payback_years([Outlay(10_000.0, 2.8)], 4_000.0, 0.0) == \
        pytest.approx(5.0, abs=1e-12)
    # without the replacement it would pay back in 2.5 years
    assert discounted_payback_years([Outlay(10_000.0, 30.0)], 4_000.0, 0.0) == \
        pytest.approx(2.5, abs=1e-12)


def test_a_plan_whose_net_benefit_is_not_positive_never_pays_back() -> None:
    """15,000 EUR a year against an equivalent annual cost of 100,000 x CRF(7 %, 10) =
    14,237.8 EUR pays back; 14,000 EUR does not, though its simple payback (7.1 years)
    and its first decade's discounted savings (98,331.9 EUR) look close."""
    outlay = [Outlay(100_000.0, 10.0)]
    assert 100_000.0 * crf(R, 10.0) == pytest.approx(14_237.75, abs=0.01)
    assert discounted_payback_years(outlay, 15_000.0, R) is not None
    assert discounted_payback_years(outlay, 14_000.0, R) is None
    assert discounted_payback_years(outlay, -1.0, R) is None
    assert discounted_payback_years([], 5_000.0, R) == 0.0


def test_the_sizing_and_the_evaluation_state_the_convention() -> None:
    from essize.config import load_study
    from essize.sizing.economics import convention_dict
    from tests.helpers_line import EXAMPLE

    study = load_study(EXAMPLE)
    d = convention_dict(study)
    assert d["convention"] == CONVENTION
    assert d["appraisal_years"] == study.sizing.project_life_years
    assert d["payback"] == "discounted"
    assert "residual value" in d["description"]
    assert math.isclose(d["discount_rate"], study.sizing.discount_rate)
