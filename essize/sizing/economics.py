"""The sizing's economics: capital recovery, the discounted replacement of storage and
the program's cost data (kEUR, MW, MWh, years); see :mod:`essize.sizing.program` for the
program they enter."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from essize.config import Study

RATE_ZERO = 1e-9   # a discount rate below this counts as zero (the annuity is then 1 / n)
PAYBACK_HORIZON_YEARS = 200   # a discounted payback later than this is "never" [yr]

#: the one economic convention of essize (``economics.convention`` in the JSON)
CONVENTION = "equivalent annual cost over each device's life"
CONVENTION_TEXT = (
    "each device's capital is paid as its equivalent annual cost, capital x CRF(r, its "
    "life) (storage energy: its calendar or cycle life, whichever ends first), plus O&M; "
    "the net benefit is the annual saving less those costs, and the NPV is that net "
    "benefit over the appraisal period at the discount rate: the same as the discounted "
    "cash flows of buying every device now, replacing it at the end of each life within "
    "the period, and crediting at the period's end its residual value (the present value "
    "of the annual cost payments left on its current life). The payback is discounted: "
    "the year in which the saving less O&M, discounted, first covers the capital and the "
    "replacements paid so far (never when the net benefit is not positive)")


def crf(rate: float, years: float) -> float:
    """Capital recovery factor r / (1 - (1 + r)^-n) [1/yr] (1 / n at r = 0): the annual
    payment that repays one unit of capital over n years at discount rate r (NREL/TP-462-
    5173, eq. 4-7)."""
    if rate < RATE_ZERO:
        return 1.0 / years
    return rate / -math.expm1(-years * math.log1p(rate))   # exact also for a small rate


# the replacement intervals (fractions of the calendar life) of the cost's tangent planes:
# dense near the calendar life, where the cost bends most; few where it is nearly straight
# (near-parallel planes there only make the interior point inaccurate)
REPLACEMENT_FRACTIONS = (0.85, 0.7, 0.55, 0.4, 0.28, 0.18, 0.1, 0.05, 0.02)
N_PLANES = 1 + len(REPLACEMENT_FRACTIONS)   # the calendar plane and the tangents


def replacement_planes(cost: float, rate: float, calendar_years: float, cycles: float
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Planes under the discounted annual cost of storage energy replaced at its calendar
    or cycle life, whichever first: h(E, D) = c E CRF(r, min(L_c, N E / D)) with N the
    full cycles of the usable window (``cycles``), D the annual discharge [kWh/yr], cost c
    [EUR/kWh]. With u = D / (N E) replacements a year, h = c E max(CRF(r, L_c), g(u)),
    g(u) = CRF(r, 1 / u): g is convex, so h (its perspective) is convex in (E, D) and is
    the maximum of its tangent planes. Returned: (A_j, B_j) with h >= A_j E + B_j D, the
    calendar plane (c CRF(r, L_c), 0) and the tangents at L_j = f_j L_c
    (``REPLACEMENT_FRACTIONS``): A_j = c (g(u_j) - u_j g'(u_j)), B_j = c g'(u_j) / N, with
    g'(u) = r q ln(1 + r) / (1 - q)^2 n^2, n = 1 / u, q = (1 + r)^-n. Between tangents the
    planes fall below h by at most 0.21 % (r = 7 %, L_c = 2-40 yr, up to 20 replacements
    a year); at r = 0 they are the
    undiscounted model, c E / L_c and c D / N. Units as given: EUR/kWh gives EUR/kWh/yr
    and EUR/kWh (= kEUR/MWh/yr and kEUR/MWh)."""
    a = [cost * crf(rate, calendar_years)]
    b = [0.0]
    for fraction in REPLACEMENT_FRACTIONS:
        life = calendar_years * fraction
        u = 1.0 / life
        if rate < RATE_ZERO:
            g, dg = u, 1.0
        else:
            ln = math.log1p(rate)
            one_q = -math.expm1(-life * ln)             # 1 - q, exact for a tiny rate
            g = crf(rate, life)
            dg = (rate / one_q) * (ln / one_q) * (1.0 - one_q) * life**2
        a.append(cost * (g - u * dg))
        b.append(cost * dg / cycles)
    return np.array(a), np.array(b)


@dataclass(frozen=True)
class Economics:
    """The sizing block's economics in the program's units (kEUR, MW, MWh, years)."""

    price: float            # kEUR/MWh (= EUR/kWh)
    export_price: float     # kEUR/MWh
    eta_inv: float
    a_e: dict[str, float]   # annualised energy capital at calendar life [kEUR/MWh/yr]
    om_e: dict[str, float]  # O&M on the energy capital [kEUR/MWh/yr]
    a_p: dict[str, float]   # annualised power cost [kEUR/MW/yr]
    a_inv: float            # annualised inverter cost [kEUR/MW/yr]
    wear: dict[str, float]  # cycle wear [kEUR per MWh discharged]
    demand_charge: float    # kEUR/MW/yr
    capex_e: dict[str, float]   # EUR/kWh
    capex_p: dict[str, float]   # EUR/kW
    capex_inv: float            # EUR/kW
    om_share: dict[str, float]  # O&M share of capital a year [-], per technology
    om_inv: float
    annuity_years: float = 1.0  # present value of 1 EUR a year over the project [yr]
    # energy the substations draw at their AC side per kWh they supply at DC [-]: a kWh
    # an ESS discharges in place of a substation saves this much at the meter
    ac_per_dc: float = 1.0
    # the discounted replacement cost of the energy part as planes (A, B): it is at least
    # A_j E + B_j x annual discharge for every j (:func:`replacement_planes`); None: the
    # undiscounted two planes (a_e, 0) and (0, wear)
    planes: dict[str, tuple[np.ndarray, np.ndarray]] | None = None
    rate: float = 0.07                       # the discount rate, for the exact cost [-]
    life: dict[str, tuple[float, float]] | None = None   # calendar life [yr], N x window
    inverter_life: float = 25.0              # the inverters' service life [yr]

    def outlays(self, inverter_kw: float,
                ess: list[tuple[str, float, float, float]]) -> list[Outlay]:
        """The capital of a plan's devices with their lives, for the cash flows of the
        convention (:data:`CONVENTION`): an inverter of ``inverter_kw`` [kW] (its life),
        and per ESS part (technology, E [kWh], P [kW], annual discharge [kWh/yr]) its
        converter (calendar life) and its energy (calendar or cycle life, whichever ends
        first, as :meth:`energy_cost`)."""
        out = []
        if inverter_kw > 0:
            out.append(Outlay(self.capex_inv * inverter_kw, self.inverter_life))
        for tech, e_kwh, p_kw, discharged_kwh in ess:
            cal, nw = self._lives(tech)
            if p_kw > 0 and self.capex_p[tech] > 0:
                out.append(Outlay(self.capex_p[tech] * p_kw, cal))
            if e_kwh > 0 and self.capex_e[tech] > 0:
                years = cal if discharged_kwh <= 0 else min(cal, nw * e_kwh / discharged_kwh)
                out.append(Outlay(self.capex_e[tech] * e_kwh, years))
        return out

    def _lives(self, tech: str) -> tuple[float, float]:
        """A technology's calendar life [yr] and full cycles of its window (``life``);
        economics built without lives (by hand) have no cycle limit and the calendar life
        their energy part's annual cost implies undiscounted, capital / annual cost."""
        if self.life is not None:
            return self.life[tech]
        a_e, c_e = self.a_e[tech], self.capex_e[tech]
        if c_e <= 0:
            return 1.0, math.inf
        return (min(c_e / a_e, 1e12) if a_e > 0 else 1e12), math.inf

    def payback_years(self, outlays: list[Outlay], saving_eur: float, om_eur: float
                      ) -> float | None:
        """The convention's (discounted) payback of ``outlays`` saving ``saving_eur`` a
        year at an O&M of ``om_eur`` a year [yr]; None: never
        (:func:`discounted_payback_years`)."""
        return discounted_payback_years(outlays, saving_eur - om_eur, self.rate)

    def replacement(self, tech: str) -> tuple[np.ndarray, np.ndarray]:
        """The planes (A [kEUR/MWh/yr], B [kEUR/MWh]) under the energy part's annual cost."""
        if self.planes is not None:
            return self.planes[tech]
        a, b = np.zeros(N_PLANES), np.zeros(N_PLANES)    # the rest: the plane 0, never
        a[0], b[1] = self.a_e[tech], self.wear[tech]      # above the others (E, D >= 0)
        return a, b

    def energy_cost(self, tech: str, e_kwh: float, discharged_kwh: float) -> float:
        """The energy part's annual cost [EUR/yr] of E kWh discharging D kWh a year:
        replaced when its calendar life L_c or its cycle life N (of the usable window w)
        runs out, whichever first, L = min(L_c, N w E / D), and paid as the annuity
        c E CRF(r, L) (NREL/TP-462-5173, eq. 4-7). Exact where the program uses its planes;
        the two-plane (undiscounted) model where no lives are given."""
        if self.life is None or e_kwh <= 0:
            a, b = self.replacement(tech)
            return float(np.max(a * e_kwh + b * discharged_kwh))
        cal, nw = self.life[tech]
        years = cal if discharged_kwh <= 0 else min(cal, nw * e_kwh / discharged_kwh)
        return self.capex_e[tech] * e_kwh * crf(self.rate, years)

    @classmethod
    def from_sizing(cls, study: Study) -> Economics:
        sz = study.sizing
        r = sz.discount_rate
        techs = sz.technologies
        om = {t.name: t.om_cost_pct_per_year / 100 for t in techs}
        return cls(
            price=sz.energy_price_eur_per_kwh, export_price=sz.export_price,
            eta_inv=sz.inverter.efficiency,
            # the energy part's replacement (calendar or cycle life) and its O&M apart,
            # so that O&M is paid whichever life ends first
            a_e={t.name: t.energy_cost_eur_per_kwh * crf(r, t.calendar_life_years)
                 for t in techs},
            om_e={t.name: t.energy_cost_eur_per_kwh * om[t.name] for t in techs},
            a_p={t.name: t.power_cost_eur_per_kw * (crf(r, t.calendar_life_years)
                                                     + om[t.name]) for t in techs},
            a_inv=sz.inverter.cost_eur_per_kw * (crf(r, sz.inverter.life_years)
                                                 + sz.inverter.om_cost_pct_per_year / 100),
            wear={t.name: t.energy_cost_eur_per_kwh / (t.cycle_life * (t.soc_max - t.soc_min))
                  for t in techs},
            demand_charge=sz.demand_charge_eur_per_kw_year,
            capex_e={t.name: t.energy_cost_eur_per_kwh for t in techs},
            capex_p={t.name: t.power_cost_eur_per_kw for t in techs},
            capex_inv=sz.inverter.cost_eur_per_kw, om_share=om,
            om_inv=sz.inverter.om_cost_pct_per_year / 100,
            annuity_years=1.0 / crf(r, sz.project_life_years),
            planes={t.name: replacement_planes(t.energy_cost_eur_per_kwh, r,
                                               t.calendar_life_years,
                                               t.cycle_life * (t.soc_max - t.soc_min))
                    for t in techs},
            rate=r, life={t.name: (t.calendar_life_years,
                                   t.cycle_life * (t.soc_max - t.soc_min)) for t in techs},
            inverter_life=sz.inverter.life_years)



# --------------------------------------------------------------------------------------
# The economic convention: cash flows over the appraisal period


def annuity_factor(rate: float, years: float) -> float:
    """Present value of 1 EUR a year at each year's end for ``years`` years at ``rate``:
    AF = (1 - (1 + r)^-n) / r = 1 / CRF(r, n) [yr] (NREL/TP-462-5173, eq. 4-7); n at
    r = 0."""
    return 1.0 / crf(rate, years) if years > 0 else 0.0


@dataclass(frozen=True)
class Outlay:
    """A device's capital [EUR], paid now and again at the end of each ``life_years``."""

    capital_eur: float
    life_years: float


def residual_value_eur(outlay: Outlay, rate: float, years: float) -> float:
    """The outlay's residual value at the end of an appraisal of ``years`` [EUR]: the
    present value then of the equivalent annual cost payments left on the life it is in,
    C AF(r, L - a) / AF(r, L), with a = years mod L its age (0 at the end of a life). The
    convention's value of the years a device serves beyond the appraisal (the "economic"
    residual value, e.g. EC DG REGIO, "Guide to Cost-Benefit Analysis of Investment
    Projects", 2014, sec. 2.8; with it the discounted cash flows equal the equivalent
    annual cost over the period, :func:`cash_flow_npv_eur`)."""
    age = math.fmod(years, outlay.life_years)
    if age <= 1e-9 * outlay.life_years:
        return 0.0
    return (outlay.capital_eur * annuity_factor(rate, outlay.life_years - age)
            / annuity_factor(rate, outlay.life_years))


def replacements(outlay: Outlay, horizon_years: float) -> list[float]:
    """The times of the outlay's replacements before ``horizon_years`` [yr]: L, 2L, ..."""
    times, k = [], 1
    while k * outlay.life_years < horizon_years - 1e-9:
        times.append(k * outlay.life_years)
        k += 1
    return times


def cash_flow_npv_eur(outlays: list[Outlay], annual_eur: float, rate: float,
                      years: float) -> float:
    """NPV of the cash flows over ``years`` [EUR]: every outlay's capital now, its
    replacements at the end of each life within the period, ``annual_eur`` (saving less
    O&M) at each year's end, and each outlay's residual value
    (:func:`residual_value_eur`) at the period's end, discounted at ``rate``. Equal to
    (annual_eur - sum C CRF(r, L)) AF(r, years), the convention's NPV, for any lives."""
    v = 1.0 / (1.0 + rate)
    total = annual_eur * annuity_factor(rate, years)
    for o in outlays:
        total -= o.capital_eur
        total -= sum(o.capital_eur * v**t for t in replacements(o, years))
        total += residual_value_eur(o, rate, years) * v**years
    return total


def discounted_payback_years(outlays: list[Outlay], annual_eur: float, rate: float,
                             horizon_years: float = PAYBACK_HORIZON_YEARS) -> float | None:
    """The discounted payback [yr]: the first time the cumulative discounted cash flow
    (every outlay's capital now and its replacements when paid; ``annual_eur``, saving
    less O&M, at each year's end) is no longer negative, linear within the year; 0 with no
    capital; None (never) when the equivalent annual net benefit, ``annual_eur`` less
    sum C CRF(r, L), is not positive (then the cumulative flow, residual value included,
    is negative at every year's end) or it comes after ``horizon_years``."""
    capital = sum(o.capital_eur for o in outlays)
    if capital <= 0:
        return 0.0
    if annual_eur - sum(o.capital_eur * crf(rate, o.life_years) for o in outlays) <= 0:
        return None
    v = 1.0 / (1.0 + rate)
    paid = sorted((t, o.capital_eur * v**t) for o in outlays
                  for t in replacements(o, horizon_years))
    cum, k = -capital, 0
    for n in range(1, int(horizon_years) + 1):
        while k < len(paid) and paid[k][0] < n:     # replacements paid during year n
            cum -= paid[k][1]
            k += 1
        step = annual_eur * v**n
        if cum + step >= 0:
            return n - 1 + (-cum / step if cum < 0 else 0.0)
        cum += step
    return None


def convention_dict(study: Study) -> dict[str, object]:
    """The convention as the JSON gives it (``economics``)."""
    sz = study.sizing
    return {"convention": CONVENTION, "description": CONVENTION_TEXT,
            "discount_rate": sz.discount_rate, "appraisal_years": sz.project_life_years,
            "payback": "discounted"}
