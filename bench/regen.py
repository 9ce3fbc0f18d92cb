"""Benchmark of the regenerative-energy model (run as ``python bench/regen.py``).

1. One paper cycle (Table II case): time series at dt = 0.01 s, numeric phase energies,
   closed forms, in both conventions (``essize.regen.regen``).
2. A 10,000-case vectorised sweep over mass x gradient x V_max (25 x 20 x 20) by the closed
   forms (``closed_form_sweep``), physical convention; aim: under 1 s on one core.
3. The same sweep numerically: every case's trapezoid profile sampled at dt = 0.05 s
   and integrated, vectorised over the cases, as a cross-check of the closed forms at scale.

Prints best-of-N wall times and records each figure in docs/benchmarks.md. Pins
BLAS/OpenMP to one thread so that "one core" holds.
"""

from __future__ import annotations

from common import best_of, machine, pin_one_thread, record

pin_one_thread()

from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from essize import dynamics as dyn  # noqa: E402
from essize.config import load_study  # noqa: E402
from essize.regen import J_PER_KWH, closed_form_sweep, regen  # noqa: E402

STUDY = Path(__file__).resolve().parents[1] / "configs" / "paper-case.yaml"


def grid() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    m, g, v = np.meshgrid(np.linspace(200, 800, 25), np.linspace(-3, 3, 20),
                          np.linspace(8, 27, 20), indexing="ij")
    return m.ravel(), g.ravel(), v.ravel()


def numeric_sweep(study, m_t, g_deg, v) -> np.ndarray:
    """Braking energy [J] of every case by trapezoid integration, vectorised over cases."""
    tr, env, run = study.train, study.environment, study.run
    t = np.linspace(run.t_d_s, run.t_s_s, int((run.t_s_s - run.t_d_s) / 0.05) + 1)
    d = v / (run.t_d_s - run.t_s_s)
    vel = d[:, None] * (t[None, :] - run.t_s_s)
    alpha = np.radians(g_deg)[:, None]
    f = dyn.tractive_force(d[:, None], dyn.resistance_force(
        vel, m_t[:, None] * 1e3, tr.rolling_resistance, tr.drag_coefficient,
        tr.frontal_area_m2, alpha, env.air_density_kgpm3, env.gravity_mps2), m_t[:, None] * 1e3)
    p = dyn.electrical_power(f * vel, tr.gearbox_efficiency, tr.motor_efficiency,
                             tr.inverter_efficiency)
    return np.trapezoid(p, t, axis=1)


def main() -> None:
    study = load_study(STUDY)
    print(f"essize bench/regen.py on {machine()}, NumPy {np.__version__}")
    t1, r = best_of(lambda: regen(study, "physical"), 20)
    t1p, _ = best_of(lambda: regen(study, "paper"), 20)
    print(f"one paper cycle (5,100 samples, numeric + closed form): physical {t1 * 1e3:.2f} ms, "
          f"paper {t1p * 1e3:.2f} ms; share {r.regen_share_pct:.2f} %")
    record("regen", "one paper cycle, physical convention (5,100 samples)", t1 * 1e3, "ms")
    record("regen", "one paper cycle, paper convention (5,100 samples)", t1p * 1e3, "ms")
    m, g, v = grid()
    ts, e = best_of(lambda: closed_form_sweep(study, "physical", mass_t=m, gradient_deg=g,
                                              v_max_mps=v), 20)
    print(f"10,000-case closed-form sweep (mass x gradient x V_max): {ts * 1e3:.2f} ms "
          f"({ts / m.size * 1e9:.0f} ns per case); aim < 1 s")
    record("regen", "10,000-case closed-form sweep (aim < 1 s)", ts * 1e3, "ms")
    record("regen", "closed-form sweep, per case", ts / m.size * 1e9, "ns")
    tn, eb = best_of(lambda: numeric_sweep(study, m, g, v), 3)
    diff = np.max(np.abs(eb - e.braking) / np.abs(e.braking))
    print(f"10,000-case numeric sweep of braking (306 samples each): {tn * 1e3:.1f} ms; "
          f"max rel. difference to closed form {diff:.1e}")
    record("regen", "10,000-case numeric sweep of braking (cross-check)", tn * 1e3, "ms")
    record("regen", "numeric sweep against the closed form, max relative difference", diff,
           "-")
    print(f"braking returns {(-e.braking).min() / J_PER_KWH:.2f} to "
          f"{(-e.braking).max() / J_PER_KWH:.2f} kWh over the sweep (negative: steep uphill "
          "braking at low speed draws)")


if __name__ == "__main__":
    main()
