"""Benchmark of driving and fleets (run as ``python bench/timetable.py``).

1. A 20-station trip at 0.5 s: the 19 minimum-time runs of one direction (LU 2009 Stock on
   a 20-station line built like configs/example-metro.yaml: 1.2 km spacing, hump profiles),
   joined into a trip and sampled on a 0.5 s grid. Aim: under 20 ms on one core.
2. A whole service day of a 30-train fleet at 1 s: configs/example-metro.yaml in
   ``timetable.mode: day`` with a 140 s headway all day (05:30-24:00), about 30 trains:
   all runs (2 directions x 15 interstations x 5 periods), trips, vehicle assignment and the
   fleet on a 1 s grid. Aim: under 2 s on one core.
3. Accuracy of the default 5 m position step against 1 m on the trip (run time, energies).
4. The same trip and day with a curve-defined train (issue #14): LU 2009 Stock with its
   traction and electric-brake envelopes given as effort tables sampled every 1 km/h
   (``essize.effort.sample_envelope``). Aim: CPU times within 10 % of the envelope's;
   the trip's run time and energies agree with the envelope's.

Prints best-of-N wall times (part 4: CPU times of the process, taken in turn) and records
each figure in docs/benchmarks.md. Pins BLAS/OpenMP to one thread so that "one core" holds.
"""

from __future__ import annotations

from common import best_of, machine, pin_one_thread, record

pin_one_thread()

import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from essize.config import load_study, study_with, validate_study  # noqa: E402
from essize.driving import Lane, drive  # noqa: E402
from essize.effort import sample_envelope  # noqa: E402
from essize.line import LineGeometry  # noqa: E402
from essize.timetable import timetable, trip  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


# LU 2009 Stock's envelopes (data/trains/lu-2009-stock.yaml) as tables every 1 km/h
LU_TABLES = {"tractive_effort_curve": sample_envelope(380, 1800, 80),
             "electric_brake_effort_curve": sample_envelope(258.4, 4307, 80)}


def twenty_station_study(train: dict | None = None):
    stations = [{"name": f"S{i + 1:02d}", "km": round(1.2 * i, 3)} for i in range(20)]
    gradients, km = [], 0.0
    for i in range(19):
        a, b = 1.2 * i, 1.2 * (i + 1)
        if i:
            gradients.append({"from_km": round(a, 3), "to_km": round(a + 0.25, 3),
                              "gradient_permille": -30.0})
        gradients.append({"from_km": round(a + (0.25 if i else 0.0), 3),
                          "to_km": round(b - (0.25 if i < 18 else 0.0), 3),
                          "gradient_permille": 2.0 if i % 2 else -2.0})
        if i < 18:
            gradients.append({"from_km": round(b - 0.25, 3), "to_km": round(b, 3),
                              "gradient_permille": 20.0})
        km = b
    data = {"name": "bench-20", "train": {"preset": "lu-2009-stock", **(train or {})},
            "line": {"dwell_s": 30, "stations": stations, "gradients": gradients,
                     "speed_limits": [{"from_km": 0.0, "to_km": km, "v_max_kmh": 80}]}}
    return validate_study(data)


def trip_at_half_second(study, step_m: float = 5.0):
    line = study.line
    geo = LineGeometry.from_line(line)
    st = line.stations
    lanes = [Lane(st[i].km * 1e3, st[i + 1].km * 1e3, 1, 0.5) for i in range(len(st) - 1)]
    runs = drive(study.train, study.environment, geo, lanes, step_m)
    tr = trip(runs, list(range(len(lanes))), [line.dwell_of(i) for i in range(1, len(st) - 1)],
              study.train.auxiliary_power_w)
    grid = np.arange(0.0, tr.t_s[-1] + 0.5, 0.5)
    return runs, tr, tr.sample(grid)


def day_study(train: dict | None = None):
    metro = load_study(ROOT / "configs" / "example-metro.yaml")
    if train:
        # a table set by a change replaces the envelope keys of the resolved study
        metro = study_with(metro, {f"train.{k}": v for k, v in train.items()})
    day = study_with(metro, {"timetable.mode": "day"})
    return study_with(day, {"timetable.periods": [
        {**p.model_dump(exclude_none=True), "headway_s": 140.0}
        for p in day.timetable.periods]})


def interleaved(fns: tuple, repeat: int) -> tuple[list[float], list[object]]:
    """Best CPU times of this process for calls taken in turn [s] (so that other load on a
    shared machine hits all alike, and waiting for a core is not counted), and the last
    results."""
    best, out = [float("inf")] * len(fns), [None] * len(fns)
    for _ in range(repeat):
        for k, fn in enumerate(fns):
            t0 = time.process_time()
            out[k] = fn()
            best[k] = min(best[k], time.process_time() - t0)
    return best, out


def curves() -> None:
    """Part 4: the trip and the day with the LU envelopes given as effort tables, timed in
    turn with the envelope's."""
    s_env, s_tab = twenty_station_study(), twenty_station_study(LU_TABLES)
    assert s_tab.train.max_traction_force_kn is None  # the tables replaced the envelopes
    (t_e, t_c), ((_, tr, _), (_, tr_c, _)) = interleaved(
        (lambda: trip_at_half_second(s_env), lambda: trip_at_half_second(s_tab)), 20)
    print(f"curve-defined train (LU envelopes as tables every 1 km/h), CPU times in turn "
          f"with the envelope's:\n  20-station trip {t_c * 1e3:.1f} vs {t_e * 1e3:.1f} ms "
          f"({(t_c / t_e - 1) * 100:+.1f} %); aim within 10 %")
    e_c, e = tr_c.e_elec_j[-1] / 3.6e6, tr.e_elec_j[-1] / 3.6e6
    print(f"  trip time {tr_c.duration_s:.2f} vs {tr.duration_s:.2f} s "
          f"({(tr_c.duration_s / tr.duration_s - 1) * 100:+.3f} %), net energy {e_c:.3f} vs "
          f"{e:.3f} kWh ({(e_c / e - 1) * 100:+.3f} %)")
    record("timetable", "20-station trip, train from effort tables (CPU)", t_c * 1e3, "ms",
           f"envelope {t_e * 1e3:.1f} ms ({(t_c / t_e - 1) * 100:+.1f} %; aim within 10 %)")
    record("timetable", "20-station trip, tables against envelope: trip time",
           (tr_c.duration_s / tr.duration_s - 1) * 100, "%")
    record("timetable", "20-station trip, tables against envelope: net energy",
           (e_c / e - 1) * 100, "%")
    d_env, d_tab = day_study(), day_study(LU_TABLES)
    (t_de, t_dc), (r_e, r_c) = interleaved((lambda: timetable(d_env),
                                            lambda: timetable(d_tab)), 5)
    fe, fc = r_e.fleets["day"], r_c.fleets["day"]
    run_e, run_c = r_e.runs.run_time_s.sum(), r_c.runs.run_time_s.sum()
    print(f"  whole service day {t_dc:.2f} vs {t_de:.2f} s ({(t_dc / t_de - 1) * 100:+.1f} %); "
          f"aim within 10 %; runs {run_c:.1f} vs {run_e:.1f} s "
          f"({(run_c / run_e - 1) * 100:+.3f} %), day energy {fc.energy_kwh() / 1e3:.2f} vs "
          f"{fe.energy_kwh() / 1e3:.2f} MWh")
    record("timetable", "whole service day, train from effort tables (CPU)", t_dc, "s",
           f"envelope {t_de:.2f} s ({(t_dc / t_de - 1) * 100:+.1f} %; aim within 10 %)")


def main() -> None:
    print(f"essize bench/timetable.py on {machine()}, NumPy {np.__version__}")
    s20 = twenty_station_study()
    t_trip, (_, tr, samples) = best_of(lambda: trip_at_half_second(s20), 10)
    print(f"20-station trip (19 runs at 5 m steps, {len(samples['km'])} samples at 0.5 s): "
          f"{t_trip * 1e3:.1f} ms; aim < 20 ms")
    record("timetable", "20-station trip: 19 minimum-time runs at 5 m, sampled at 0.5 s "
           "(aim < 20 ms)", t_trip * 1e3, "ms")
    _, (_, tr1, _) = best_of(lambda: trip_at_half_second(s20, 1.0), 1)
    e5, e1 = tr.e_elec_j[-1] / 3.6e6, tr1.e_elec_j[-1] / 3.6e6
    print(f"  accuracy of 5 m vs 1 m steps: trip time {tr.duration_s:.2f} vs "
          f"{tr1.duration_s:.2f} s, net energy {e5:.3f} vs {e1:.3f} kWh "
          f"({abs(e5 / e1 - 1) * 100:.3f} %)")
    record("timetable", "5 m steps against 1 m: trip time", (tr.duration_s / tr1.duration_s - 1)
           * 100, "%")
    record("timetable", "5 m steps against 1 m: net energy", (e5 / e1 - 1) * 100, "%")
    day = day_study()
    t_day, res = best_of(lambda: timetable(day), 3)
    fleet = res.fleets["day"]
    print(f"whole service day, 05:30-24:00 at 1 s ({fleet.km.shape[0]:,} steps x "
          f"{fleet.km.shape[1]} trains, peak {int(res.periods['trains_in_service'].max())} in "
          f"service): {t_day:.2f} s; aim < 2 s")
    record("timetable", f"whole service day at 1 s ({fleet.km.shape[0]:,} steps, up to "
           f"{int(res.periods['trains_in_service'].max())} trains in service; aim < 2 s)",
           t_day, "s")
    print(f"  day energy at the pantograph {fleet.energy_kwh() / 1e3:.1f} MWh, of which "
          f"returned {-fleet.p_elec_kw.clip(max=0).sum() / 3.6e6:.1f} MWh")
    curves()


if __name__ == "__main__":
    main()
