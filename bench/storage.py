"""Benchmark of storage in the network (run as ``python bench/storage.py``).

The example metro (``configs/example-metro.yaml``: every scenario and period) simulated
without storage and with one ESS of 1 MW / 10 kWh at Mill Lane (cyclic state of charge),
back to back in one process (``ESSIZE_WORKERS=1``) with the timetable computed first
(outside the timing). Two controller settings: the sizing's thresholds (the example's
supply rarely sags to them: the storage idles full most of the time) and a discharge
threshold of 800 V (it cycles: it empties and refills in most windows, the hard case):

1. the network alone (``essize.sizing.coupling.simulate_runs``), best of ``REPEATS``;
2. ``essize.profiles.profile`` (what ``essize profile`` computes), once each;
3. the ratios, with storage to without; the steps the solver was asked for per step of
   the windows (the rest taken from solutions already found, ``network.StepCache``), and
   the energy the ESS charged;
4. a whole service day (``bench/network.py``'s: 70,399 steps at 1 s, day mode, the state of
   charge carried through the day from its initial value) with and without the same ESS
   (discharging below 800 V), best of ``DAY_REPEATS`` each;
5. several ESS: 1, 2, 4, 8 and 16 ESS of 200 kW / 2 kWh at the first candidate sites
   (discharging below 800 V, cyclic) in every window, best of ``REPEATS``, against the
   windows without storage, and the largest |end - start| of any ESS's state of charge
   over the steady-state windows; then the day with 4 of them.

Aims: the network with one ESS within 1.3x the time of the network without (issue #15,
item 3; 1.5x in the network-consistent sizing issue, item 7), the state of charge cyclic
over every steady-state window. BLAS is pinned to one thread. Each figure is recorded in
docs/benchmarks.md.
"""

from __future__ import annotations

import os

from common import ROOT, best_of, machine, pin_one_thread, record

pin_one_thread()
os.environ["ESSIZE_WORKERS"] = "1"

import time  # noqa: E402

from essize import network  # noqa: E402
from essize.config import load_study, study_with  # noqa: E402
from essize.profiles import candidate_sites, profile, timetable_cached  # noqa: E402
from essize.sizing import controller_thresholds  # noqa: E402
from essize.sizing.probe import simulate_runs  # noqa: E402

REPEATS = 5
DAY_REPEATS = 3


def with_ess(study, discharge_v=None):
    charge, discharge, _ = controller_thresholds(study)
    discharge = discharge if discharge_v is None else discharge_v
    return study_with(study, {"supply.ess": [{
        "site": "Mill Lane", "power_kw": 1000.0, "energy_kwh": 10.0,
        "charge_above_v": charge, "discharge_below_v": discharge}]})


def solver_steps(fn):
    """The steps the storage solver solved while ``fn`` ran, and the windows' steps."""
    caches = []
    orig = network.StepCache.__init__

    def init(self, period):
        orig(self, period)
        caches.append(self)
    network.StepCache.__init__ = init
    try:
        fn()
    finally:
        network.StepCache.__init__ = orig
    return sum(c.solved_steps for c in caches), sum(c.period for c in caches)


def main() -> None:
    print(f"essize bench/storage.py on {machine()}")
    plain = load_study(ROOT / "configs" / "example-metro.yaml")
    timetable_cached(plain)
    t_plain, runs = best_of(lambda: simulate_runs(plain), REPEATS)
    sites = candidate_sites(plain)
    t0 = time.perf_counter()
    profile(plain, sites)
    p_plain = time.perf_counter() - t0
    print(f"without storage: network ({len(runs)} runs) {t_plain:.2f} s, profile "
          f"{p_plain:.2f} s")
    record("storage", f"{len(runs)} windows without storage: network, best of {REPEATS}",
           f"{t_plain:.2f}", "s")
    record("storage", f"{len(runs)} windows without storage: profile", f"{p_plain:.2f}", "s")
    for label, discharge_v in (("the sizing's thresholds", None),
                               ("discharging below 800 V", 800.0)):
        stored = with_ess(plain, discharge_v)
        t_ess, runs_ess = best_of(lambda s=stored: simulate_runs(s), REPEATS)
        solved, steps = solver_steps(lambda s=stored: simulate_runs(s))
        t0 = time.perf_counter()
        profile(stored, sites)
        p_ess = time.perf_counter() - t0
        charged = sum(float(r.result.p_ess_w.clip(min=0).sum()) * r.dt_s
                      for r in runs_ess.values()) / 3.6e6
        print(f"one ESS, {label}: network {t_ess:.2f} s = {t_ess / t_plain:.2f}x (aim "
              f"1.3x), profile {p_ess:.2f} s = {p_ess / p_plain:.2f}x; steps solved "
              f"{solved / steps:.2f} per window step; charged {charged:.1f} kWh over the "
              f"windows")
        print(f"  cyclic state of charge: largest |end - start| over the "
              f"{sum(r.periodic for r in runs_ess.values())} steady-state windows "
              f"{_largest_gain(runs_ess):.1e} of the capacity")
        what = f"one ESS {'at ' if label.startswith('the ') else ''}{label}"
        record("storage", f"{what}: network", f"{t_ess:.2f}", "s",
               f"{t_ess / t_plain:.2f}x without storage (aim 1.3x)")
        record("storage", f"{what}: profile", f"{p_ess:.2f}", "s",
               f"{p_ess / p_plain:.2f}x without storage")
        record("storage", f"{what}: steps solved per window step", f"{solved / steps:.2f}", "-")
        record("storage", f"{what}: charged over the windows", f"{charged:.1f}", "kWh")
        record("storage", f"{what}: largest |end - start| of the state of charge",
               _largest_gain(runs_ess), "of the capacity")
    several_case(plain, t_plain)
    day_case()


def _largest_gain(runs) -> float:
    """The largest |end - start| of any ESS's stored energy over the periodic windows, as
    a fraction of its capacity (the end: the last step's energy after its power)."""
    import numpy as np

    worst = 0.0
    for r in runs.values():
        if not r.periodic:
            continue
        ess, res = r.model.ess, r.result
        p = res.p_ess_w[-1]
        end = res.e_ess_j[-1] + np.where(p > 0, ess.eta_c * p, p / ess.eta_d) * r.dt_s
        gain = np.clip(end, ess.e_min_j, ess.e_max_j) - res.e_ess_j[0]
        worst = max(worst, float(np.max(np.abs(gain) / ess.e_max_j)))
    return worst


def with_several(study, n: int, sites):
    """``n`` ESS of 200 kW / 2 kWh at the first ``n`` candidate sites, discharging below
    800 V."""
    charge, _, _ = controller_thresholds(study)
    return study_with(study, {"supply.ess": [
        {"site": site, "power_kw": 200.0, "energy_kwh": 2.0, "charge_above_v": charge,
         "discharge_below_v": 800.0} for site in list(sites["site"])[:n]]})


def several_case(plain, t_plain: float) -> None:
    sites = candidate_sites(plain)
    for n in (1, 2, 4, 8, 16):
        stored = with_several(plain, n, sites)
        t_n, runs = best_of(lambda s=stored: simulate_runs(s), REPEATS)
        print(f"{n:2d} ESS of 200 kW / 2 kWh: network {t_n:.2f} s = {t_n / t_plain:.2f}x "
              f"the network without; cyclic |end - start| at most "
              f"{_largest_gain(runs):.1e} of the capacity")
        record("storage", f"{n:2d} ESS of 200 kW / 2 kWh: network", f"{t_n:.2f}", "s",
               f"{t_n / t_plain:.2f}x without storage")


def day_case() -> None:
    import numpy as np
    from network import day_study  # bench/network.py

    from essize.timetable import timetable

    plain = day_study()
    stored = with_ess(plain, 800.0)
    fleet = timetable(plain).fleets["day"]
    track = np.where(fleet.direction < 0, 1, 0)
    p = fleet.p_elec_kw * 1e3
    out = {}
    for label, s in (("without", plain), ("with", stored)):
        model = network.NetworkModel.from_study(s)
        out[label], res = best_of(lambda m=model: network.solve(
            m, fleet.km, track, p, dt_s=fleet.dt_s, t_s=fleet.t_s), DAY_REPEATS)
        if label == "with":
            eb = res.energy_balance(fleet.dt_s)
            print(f"  the day with the ESS: charged {eb['ess_charge_kwh']:.1f} kWh, "
                  f"residual {eb['residual_relative']:.1e}")
            record("storage", "service day with one 1 MW ESS: charged",
                   f"{eb['ess_charge_kwh']:,.0f}", "kWh")
            record("storage", "service day with one 1 MW ESS: energy balance residual",
                   eb["residual_relative"], "-")
    print(f"a service day ({len(fleet.t_s):,} steps): without storage {out['without']:.2f} s, "
          f"with one ESS (discharging below 800 V) {out['with']:.2f} s = "
          f"{out['with'] / out['without']:.2f}x (aim 1.3x; best of {DAY_REPEATS} each)")
    record("storage", "service day without storage", f"{out['without']:.2f}", "s")
    record("storage", "service day with one 1 MW ESS", f"{out['with']:.2f}", "s",
           f"{out['with'] / out['without']:.2f}x without storage (aim 1.3x)")
    four = network.NetworkModel.from_study(with_several(plain, 4, candidate_sites(plain)))
    t4, _ = best_of(lambda: network.solve(four, fleet.km, track, p, dt_s=fleet.dt_s,
                                          t_s=fleet.t_s), DAY_REPEATS)
    print(f"  with 4 ESS of 200 kW / 2 kWh: {t4:.2f} s = {t4 / out['without']:.2f}x")
    record("storage", "service day with 4 ESS of 200 kW / 2 kWh", f"{t4:.2f}", "s",
           f"{t4 / out['without']:.2f}x without storage")


if __name__ == "__main__":
    main()
