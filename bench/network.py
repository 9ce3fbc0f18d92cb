"""Benchmark of the DC network solver (run as ``python bench/network.py``).

The example metro in ``timetable.mode: day`` at a 140 s headway all day (about 30 trains in
service) with 10 substations (the example's 8 plus two more), at 1 s steps:

1. essize's solver (``network.solve``): with numba, the compiled per-step Newton
   (``essize.network.kernel``), steps per second and the whole day, best of ``REPEATS``;
2. the batched NumPy iteration it replaced, which stays the reference
   (``Solver(compiled=False)``), once: its time and the largest voltage difference
   between the two over the day;
3. the baseline: the same Newton iteration with one dense ``np.linalg.solve`` per step in a
   Python loop (``stacks.solve_chunk(..., dense=True)`` one step at a time), on the first
   3,000 steps of the day;
4. the ratio, and the energy balance residual of the day.

Aim (issue #15, item 1): a whole service day at 1 s under 1.5 s on one core, at least 50x
the dense per-step baseline of the same run, results equal to the reference's to 1e-9 V.
Pins BLAS to one thread; records each figure in docs/benchmarks.md.
"""

from __future__ import annotations

from common import machine, pin_one_thread, record

pin_one_thread()

import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from essize import network  # noqa: E402
from essize.config import load_study, study_with  # noqa: E402
from essize.network import Solver, stacks  # noqa: E402
from essize.timetable import timetable  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
BASELINE_STEPS = 3000
REPEATS = 3


def day_study():
    s = load_study(ROOT / "configs" / "example-metro.yaml")
    s = study_with(s, {"timetable.mode": "day"})
    s = study_with(s, {"timetable.periods": [{**p.model_dump(exclude_none=True),
                                              "headway_s": 140.0}
                                             for p in s.timetable.periods]})
    subs = [sub.model_dump(exclude_none=True) for sub in s.supply.substations]
    extra = [{**subs[0], "name": "SS9 Harbour", "km": 10.4},
             {**subs[0], "name": "SS10 Airport Road", "km": 19.0}]
    subs = sorted(subs + extra, key=lambda d: d["km"])
    return study_with(s, {"supply.substations": subs})


def main() -> None:
    print(f"essize bench/network.py on {machine()}, NumPy {np.__version__}")
    study = day_study()
    fleet = timetable(study).fleets["day"]
    model = network.NetworkModel.from_study(study)
    track = np.where(fleet.direction < 0, 1, 0)
    p = fleet.p_elec_kw * 1e3
    n_steps, n_trains = fleet.km.shape
    times = []
    for _ in range(REPEATS):   # the best of a few runs: this machine's timings vary by 20 %
        t0 = time.perf_counter()
        res = network.solve(model, fleet.km, track, p, t_s=fleet.t_s)
        times.append(time.perf_counter() - t0)
    t_batch = min(times)
    eb = res.energy_balance(fleet.dt_s)
    print(f"day: {n_steps:,} steps x {n_trains} trains ({int(np.isfinite(fleet.km).sum(1).max())}"
          f" in service at most), {len(model.x_m)} substations")
    label = "compiled per-step Newton" if Solver().compiled else "batched Newton"
    print(f"{label}: {t_batch:.2f} s for the day, {n_steps / t_batch:,.0f} steps/s, "
          f"{res.iterations.mean():.1f} iterations per step; aim < 1.5 s "
          f"(best of {REPEATS}: {', '.join(f'{t:.2f}' for t in times)} s)")
    print(f"  energy balance residual {eb['residual_relative']:.1e}; burnt "
          f"{eb['resistor_kwh']:,.0f} kWh, losses {eb['losses_kwh']:,.0f} kWh")
    kind = "compiled kernel" if Solver().compiled else "batched Newton"
    record("network", f"service day at 1 s ({n_steps:,} steps, {len(model.x_m)} substations), "
           f"{kind}, best of {REPEATS} (aim < 1.5 s)", t_batch, "s")
    record("network", f"{kind}: steps per second", round(n_steps / t_batch), "steps/s")
    record("network", "Newton iterations per step", f"{res.iterations.mean():.1f}", "-")
    reference = ""
    if Solver().compiled:
        t0 = time.perf_counter()
        ref = network.solve(model, fleet.km, track, p, t_s=fleet.t_s,
                            solver=Solver(compiled=False))
        t_ref = time.perf_counter() - t0
        diff = float(np.nanmax(np.abs(res.v_nodes - ref.v_nodes)))
        eb_ref = ref.energy_balance(fleet.dt_s)
        print(f"batched NumPy iteration (the reference): {t_ref:.2f} s for the day = "
              f"{t_ref / t_batch:.1f}x the kernel; largest voltage difference {diff:.1e} V "
              f"(aim 1e-9 V); its residual {eb_ref['residual_relative']:.1e}")
        record("network", "batched NumPy iteration (the reference): the day", t_ref, "s",
               f"the kernel {t_ref / t_batch:.1f}x quicker")
        record("network", "largest voltage difference, kernel against reference (aim 1e-9 V)",
               diff, "V")
        reference = f"the reference's {eb_ref['residual_relative']:.1e}"
    record("network", "energy balance residual over the day", eb["residual_relative"], "-",
           reference)
    km = np.where(np.isfinite(fleet.km), fleet.km * 1e3, model.x_m[0])[:BASELINE_STEPS]
    pb = np.where(np.isfinite(fleet.km), p, 0.0)[:BASELINE_STEPS]
    tb = track[:BASELINE_STEPS]
    t0 = time.perf_counter()
    for k in range(BASELINE_STEPS):
        stacks.solve_chunk(model, km[k:k + 1], tb[k:k + 1], pb[k:k + 1], 1e-6, 100, k,
                           None, None, compiled=False, dense=True)
    t_loop = time.perf_counter() - t0
    rate_loop = BASELINE_STEPS / t_loop
    rate_batch = n_steps / t_batch
    print(f"baseline, one dense solve per step in a loop: {rate_loop:,.0f} steps/s "
          f"(first {BASELINE_STEPS:,} steps; the day would take {n_steps / rate_loop:.1f} s)")
    print(f"ratio essize / baseline: {rate_batch / rate_loop:.1f}x (aim 50x)")
    record("network", "baseline: one dense solve per step in a Python loop", round(rate_loop),
           "steps/s")
    record("network", "ratio to the dense per-step baseline (aim 50x)",
           f"{rate_batch / rate_loop:.1f}", "x")


if __name__ == "__main__":
    main()
