"""Benchmark of the network-consistent sizing (run as ``python bench/coupled.py [CASE]``).

``essize size configs/example-metro.yaml`` with every alternative's network in the loop
(the default, :mod:`essize.sizing.coupling`), for the cases of the storage issue:

- ``sourced``: the example at its sourced costs, all four alternatives (aim: under 30 s);
- ``inverters100``: inverters at 100 EUR/kW, ``none`` and ``reversible``;
- ``supercaps``: supercapacitors at 1,500 EUR/kWh, energy and export at 0.15 EUR/kWh, all
  four alternatives (aim: under 90 s);
- ``demand100``: the sourced case with a demand charge of 100 EUR/kW/yr on each
  substation's 15-min metered peak (an illustrative tariff, not a default: the example
  has none), so that the sites' programs are joined (:mod:`essize.sizing.joint`).

Prints per case the wall time of the whole sizing from a fresh session (the example's
baseline network simulated too, as ``essize size`` does; the process's start and the
study's reading are ``bench/commands.py``'s), and per investing alternative the predicted
and simulated saving [MWh/yr] and net benefit [EUR/yr], their differences and the
iterations. Aims (the issues): predicted and simulated within 5 %; the times above on the
2-core benchmark machine. BLAS is pinned to one thread. No argument: every case.
``--plans DIR``: each chosen plan written as ``DIR/CASE-ALTERNATIVE.yaml`` (the schema of
``essize evaluate``; ``bench/perturb.py`` reads it). Each case's figures are recorded in
docs/benchmarks.md as ``coupled CASE``.
"""

from __future__ import annotations

from common import ROOT, machine, pin_one_thread, record

pin_one_thread()

import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

CASES = {
    "sourced": {},
    "inverters100": {"sizing.inverter.cost_eur_per_kw": 100.0,
                     "sizing.alternatives": ["none", "reversible"]},
    "supercaps": {"sizing.technologies": [{"preset": "supercapacitor",
                                           "energy_cost_eur_per_kwh": 1500.0}],
                  "sizing.energy_price_eur_per_kwh": 0.15,
                  "sizing.export_price_eur_per_kwh": 0.15},
    "demand100": {"sizing.demand_charge_eur_per_kw_year": 100.0},
}
AIMS = {"sourced": " (aim < 30 s)", "supercaps": " (aim < 90 s)"}


def run(name: str, plans: Path | None = None) -> None:
    from essize import session
    from essize.config import load_study, study_with
    from essize.plans import plan_of, plan_yaml
    from essize.sizing import size

    study = study_with(load_study(ROOT / "configs" / "example-metro.yaml"), CASES[name])
    with session.use(session.Session()):       # nothing cached: the baseline simulated too
        t0 = time.perf_counter()
        result = size(study)
        elapsed = time.perf_counter() - t0
    print(f"case {name}: essize size {elapsed:.1f} s, best {result.best}")
    bench = f"coupled {name}"
    record(bench, "essize size, the baseline network simulated too"
           + AIMS.get(name, ""), elapsed, "s")
    per = result.verification["alternatives"] if result.verification else {}
    if not per:
        print("  no alternative invests")
    for alt, v in per.items():
        print(f"  {alt:10s} predicted {v['predicted_mwh_per_year']:8.1f} MWh/yr, simulated "
              f"{v['simulated_mwh_per_year']:8.1f} ({v['difference_pct']:+.1f} %); net "
              f"predicted {v['predicted_net_benefit_eur_per_year']:9,.0f}, simulated "
              f"{v['simulated_net_benefit_eur_per_year']:9,.0f} EUR/yr "
              f"({v['net_benefit_difference_pct']:+.1f} %); {v['iterations']} iterations")
        record(bench, f"{alt}: recovered, predicted", f"{v['predicted_mwh_per_year']:,.1f}",
               "MWh/yr")
        record(bench, f"{alt}: recovered, simulated", f"{v['simulated_mwh_per_year']:,.1f}",
               "MWh/yr", f"{v['difference_pct']:+.1f} % against the prediction")
        record(bench, f"{alt}: net benefit, predicted",
               f"{v['predicted_net_benefit_eur_per_year']:,.0f}", "EUR/yr")
        record(bench, f"{alt}: net benefit, simulated (aim within 5 % of predicted)",
               f"{v['simulated_net_benefit_eur_per_year']:,.0f}", "EUR/yr",
               f"{v['net_benefit_difference_pct']:+.1f} % against the prediction")
        record(bench, f"{alt}: iterations", v["iterations"], "-")
        if result.study.sizing.demand_charge_eur_per_kw_year > 0:
            print(f"      metered peaks' fall: predicted {v['predicted_peak_reduction_kw']:.1f}"
                  f" kW, simulated {v['metered_peak_reduction_kw']:.1f} kW")
            record(bench, f"{alt}: metered peaks' fall, predicted",
                   f"{v['predicted_peak_reduction_kw']:.1f}", "kW")
            record(bench, f"{alt}: metered peaks' fall, simulated",
                   f"{v['metered_peak_reduction_kw']:.1f}", "kW")
        thr = result.to_dict()["alternatives"][alt]["thresholds"]
        print("      thresholds: " + ", ".join(f"{k} {v:.1f}" for k, v in thr.items()))
        sites = result.alternatives[alt].sites
        for site, sol in sites.items():
            if sol.inverter_kw > 0 or sol.energy_kwh.sum() > 0:
                print(f"      {site:22s} E {sol.energy_kwh.sum():7.2f} kWh  P "
                      f"{sol.power_kw.sum():7.1f} kW  P_inv {sol.inverter_kw:7.1f} kW")
        if plans is not None:
            path = plans / f"{name}-{alt}.yaml"
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(plan_yaml(plan_of(result.study, result.alternatives[alt])),
                            encoding="utf-8")
            print(f"      plan written to {path}")


if __name__ == "__main__":
    print(f"machine: {machine()}")
    args = sys.argv[1:]
    out = None
    if "--plans" in args:       # --plans DIR: each chosen plan as DIR/CASE-ALTERNATIVE.yaml
        k = args.index("--plans")
        out = Path(args[k + 1])
        del args[k:k + 2]
    for case in (args or list(CASES)):
        run(case, out)
