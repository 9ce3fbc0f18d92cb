"""Benchmark: the network solver's cost against the number of trains in service (run as
``python bench/network_scaling.py``).

A 42 km variant of the example metro (its 21 km line twice over, end to end: 32 stations,
16 substations) in ``timetable.mode: day`` with one period of 6 h (06:00-12:00) at 1 s
steps, at headways that put about 5 to 70 trains in service at most (the mean over the
period, trains entering service from 06:00, is lower). For each, the batched
solver's time for the period (best of ``REPEATS``), the train-steps solved (the sum over
the steps of the trains in service), the time per train-step and per Newton iteration.
Aim (issue #15, item 2): a time per train-step roughly constant from 10 to 60 trains, i.e.
a cost that grows with the work. BLAS is pinned to one thread; each headway's time, time
per train-step and iterations per step are recorded in docs/benchmarks.md.
"""

from __future__ import annotations

from common import ROOT, machine, pin_one_thread, record

pin_one_thread()

import time  # noqa: E402

import numpy as np  # noqa: E402

from essize import network  # noqa: E402
from essize.config import load_study, study_with  # noqa: E402
from essize.timetable import timetable  # noqa: E402

REPEATS = 3
LENGTH_KM = 21.0        # the example's line, repeated once beyond its end
HEADWAYS_S = (1020.0, 510.0, 340.0, 255.0, 204.0, 170.0, 146.0, 128.0)


def _shifted(items: list[dict], keys: tuple[str, ...], name: str | None = None) -> list[dict]:
    out = []
    for it in items:
        d = {**it, **{k: it[k] + LENGTH_KM for k in keys if k in it}}
        if name and name in d:
            d[name] = f"{d[name]} II"
        out.append(d)
    return out


def long_study(headway_s: float):
    """The 42 km line at one headway (the example's 21 km twice, its second half's
    stations, gradients, speed limits, curves and substations shifted by 21 km)."""
    s = load_study(ROOT / "configs" / "example-metro.yaml")
    line = s.line.model_dump(exclude_none=True)
    st = line["stations"]
    line["stations"] = st + _shifted(st[1:], ("km",), "name")
    for key, keys in (("gradients", ("from_km", "to_km")),
                      ("speed_limits", ("from_km", "to_km")),
                      ("curves", ("from_km", "to_km"))):
        if line.get(key):
            line[key] = line[key] + _shifted(line[key], keys)
    # the speed limits' 35 km/h terminal approaches at the joint are kept (a slow section
    # mid-line, as at a junction)
    subs = [sub.model_dump(exclude_none=True) for sub in s.supply.substations]
    period = {"name": "peak", "start_hhmm": "06:00", "end_hhmm": "12:00",
              "headway_s": headway_s, "load_factor": 0.5}
    s = study_with(s, {"line.stations": line["stations"],
                       "line.gradients": line.get("gradients", []),
                       "line.speed_limits": line.get("speed_limits", []),
                       "line.curves": line.get("curves", []),
                       "supply.substations": subs + _shifted(subs, ("km",), "name"),
                       "timetable.mode": "day", "timetable.periods": [period]})
    return s


def main() -> None:
    print(f"essize bench/network_scaling.py on {machine()}, NumPy {np.__version__}, "
          f"kernel: {'numba' if network.Solver().compiled else 'NumPy'}")
    print("| headway | trains in service (mean, max) | steps | time (best of "
          f"{REPEATS}) | per train-step | iterations per step | per train-iteration |")
    print("|---|---|---|---|---|---|---|")
    for h in HEADWAYS_S:
        study = long_study(h)
        fleet = timetable(study).fleets["day"]
        model = network.NetworkModel.from_study(study)
        track = np.where(fleet.direction < 0, 1, 0)
        p = fleet.p_elec_kw * 1e3
        times = []
        for _ in range(REPEATS):
            t0 = time.perf_counter()
            res = network.solve(model, fleet.km, track, p, t_s=fleet.t_s)
            times.append(time.perf_counter() - t0)
        t = min(times)
        in_service = np.isfinite(fleet.km).sum(axis=1)
        train_steps = int(in_service.sum())
        its = res.iterations.mean()
        print(f"| {h:.0f} s | {in_service.mean():.1f}, {in_service.max()} | "
              f"{len(fleet.t_s):,} | {t:.2f} s | {t / train_steps * 1e6:.2f} us | "
              f"{its:.1f} | {t / (train_steps * its) * 1e6:.2f} us |")
        what = (f"headway {h:,.0f} s ({in_service.mean():.1f} trains in service on average, "
                f"{in_service.max()} at most)")
        record("network_scaling", f"{what}: time, best of {REPEATS}", f"{t:.2f}", "s")
        record("network_scaling", f"{what}: per train-step", f"{t / train_steps * 1e6:.2f}",
               "us")
        record("network_scaling", f"{what}: iterations per step", f"{its:.1f}", "-")


if __name__ == "__main__":
    main()
