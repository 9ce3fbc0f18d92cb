"""Check and time the PyPSA peer of the sizing LP (run as ``python bench/check_pypsa_peer.py``).

1. Agreement: a random netted profile (T = 200 steps of 1 s, a few surplus pulses each
   followed by demand) solved by ``scipy.optimize.linprog(method="highs")`` with the LP
   written directly from its formulation (see ``pypsa_peer``), and by ``pypsa_optimum``, in
   six cases (storage and inverter, storage only, inverter only, cheap storage, little
   demand with a dear inverter, an export price above the grid price); objective, E, P and
   Pinv must agree to 1e-6 relative.
2. Timing: ``pypsa_optimum`` on synthetic profiles of T = 3,600, 36,000 and 86,400 steps of
   1 s (surplus pulses of 500-2000 kW for 10-20 s every 60-120 s, demand pulses of
   1000-3000 kW for 20-40 s in between, about half the steps idle), each size in a fresh
   process (after a warm-up solve at T = 200) so that its peak resident memory is its own.
   ``--solver NAME`` times another HiGHS method (``ipm``, ``simplex``, ``pdlp``,
   ``choose``), ``--sizes`` other sizes.

The worst agreement and each size's times are recorded in docs/benchmarks.md as
``check_pypsa_peer``. Needs PyPSA (``pip install pypsa``), which essize does not depend on.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
from pathlib import Path

import numpy as np
from common import record
from pypsa_peer import DEFAULT_SOLVER_OPTIONS, pypsa_optimum
from scipy import sparse
from scipy.optimize import linprog

PARAMS = {"a_e": 60.0, "a_p": 25.0, "a_inv": 12.0, "eta_c": 0.95, "eta_d": 0.95,
          "eta_inv": 0.97, "price": 0.15, "export_price": 0.08, "soc_min": 0.1,
          "soc_max": 0.95, "c_rate": 20.0, "allow_ess": True, "allow_inv": True}
DAYS, HOURS = 365.0, 18.0
TOL = 1e-6
SIZES = (3_600, 36_000, 86_400)


def weight(T: int, dt_s: float) -> float:
    """Repetitions of a window of T steps in a year of DAYS days of HOURS service hours."""
    return DAYS * HOURS / (T * dt_s / 3600.0)


def linprog_optimum(s, q, dt_s: float, w: float, p: dict) -> dict:
    """The sizing LP straight from its formulation, by HiGHS through scipy.

    Variables in order: E, P, Pinv, c[T], d[T], x[T], e[T].
    """
    T, h = len(s), dt_s / 3600.0
    eye, one = sparse.identity(T, format="csr"), np.ones((T, 1))
    Z = sparse.csr_matrix((T, T))
    z1 = np.zeros((T, 1))

    def block(*cols):
        return sparse.hstack([sparse.csr_matrix(c) for c in cols])

    A_ub = sparse.vstack([
        block(z1, z1, z1, eye, Z, eye, Z),                   # c + x <= s
        block(z1, -one, z1, eye, Z, Z, Z),                   # c <= P
        block(z1, -one, z1, Z, eye, Z, Z),                   # d <= P
        block(z1, z1, -one, Z, Z, eye, Z),                   # x <= Pinv
        block(p["soc_min"] * one, z1, z1, Z, Z, Z, -eye),    # soc_min*E <= e
        block(-p["soc_max"] * one, z1, z1, Z, Z, Z, eye),    # e <= soc_max*E
        block([[-p["c_rate"], 1.0, 0.0]], np.zeros((1, 4 * T))),  # P <= c_rate*E
    ]).tocsr()
    b_ub = np.concatenate([s, np.zeros(5 * T + 1)])
    nxt = sparse.csr_matrix((np.ones(T), (np.arange(T), (np.arange(T) + 1) % T)), (T, T))
    A_eq = block(z1, z1, z1, -h * p["eta_c"] * eye, h / p["eta_d"] * eye, Z, nxt - eye)
    b_eq = np.zeros(T)                                   # e[t+1] = e[t] + h*(...)

    cost = np.concatenate([[p["a_e"], p["a_p"], p["a_inv"]],
                           np.zeros(T), np.full(T, -w * h * p["price"]),
                           np.full(T, -w * h * p["export_price"] * p["eta_inv"]),
                           np.zeros(T)])
    ess = None if p["allow_ess"] else 0.0
    inv = None if p["allow_inv"] else 0.0
    bounds = ([(0.0, ess), (0.0, ess), (0.0, inv)]
              + [(0.0, ess)] * T + [(0.0, qt if p["allow_ess"] else 0.0) for qt in q]
              + [(0.0, inv)] * T + [(0.0, None)] * T)
    res = linprog(cost, A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=b_eq, bounds=bounds,
                  method="highs")
    if res.status != 0:
        raise RuntimeError(f"linprog: {res.message}")
    return {"objective_eur": res.fun, "energy_kwh": res.x[0], "power_kw": res.x[1],
            "inverter_kw": res.x[2]}


def small_profile(seed: int = 7, T: int = 200) -> tuple[np.ndarray, np.ndarray]:
    """A few surplus pulses, each followed by a demand pulse, on T steps."""
    rng = np.random.default_rng(seed)
    s, q = np.zeros(T), np.zeros(T)
    t = int(rng.integers(0, 10))
    while t < T:
        n_s, gap, n_q = (int(k) for k in rng.integers((5, 2, 10), (15, 10, 30)))
        s[t:t + n_s] = rng.uniform(300.0, 2000.0, len(s[t:t + n_s]))
        t += n_s + gap
        q[t:t + n_q] = rng.uniform(500.0, 3000.0, len(q[t:t + n_q]))
        t += n_q + int(rng.integers(5, 25))
    return s, q


def synthetic_profile(T: int, seed: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Pulses of surplus every 60-120 s, demand pulses between them, half the steps idle."""
    rng = np.random.default_rng(seed)
    s, q = np.zeros(T), np.zeros(T)
    t = 0
    while t < T:
        period = int(rng.integers(60, 121))
        n_s, n_q = int(rng.integers(10, 21)), int(rng.integers(20, 41))
        start_q = t + n_s + (period - n_s - n_q) // 2
        s[t:t + n_s] = rng.uniform(500.0, 2000.0)
        q[start_q:start_q + n_q] = rng.uniform(1000.0, 3000.0)
        t += period
    return s[:T], q[:T]


def rel(a: float, b: float) -> float:
    scale = max(abs(a), abs(b))
    return abs(a - b) / scale if scale > 0 else 0.0


def check_agreement() -> bool:
    s, q = small_profile()
    dt_s = 1.0
    w = weight(len(s), dt_s)
    # name: (parameter changes, demand scale); the last two are where a single dc bus for
    # surplus and demand would give another optimum (stored surplus exported later through
    # a smaller inverter; grid energy exported)
    cases = {"ess + inverter": ({}, 1.0), "ess only": ({"allow_inv": False}, 1.0),
             "inverter only": ({"allow_ess": False}, 1.0),
             "cheap ess": ({"a_e": 5.0, "a_p": 5.0}, 1.0),
             "little demand": ({"a_inv": 100.0, "a_e": 2.0, "a_p": 2.0}, 0.2),
             "export > price": ({"export_price": 0.2}, 1.0)}
    keys = ("objective_eur", "energy_kwh", "power_kw", "inverter_kw")
    print(f"agreement, T = {len(s)}, dt = {dt_s:g} s, w = {w:.1f}, "
          f"{np.count_nonzero(s)} surplus and {np.count_nonzero(q)} demand steps")
    ok = True
    worst_all = 0.0
    for name, (change, q_scale) in cases.items():
        p = {**PARAMS, **change}
        ref = linprog_optimum(s, q_scale * q, dt_s, w, p)
        got = pypsa_optimum(s, q_scale * q, dt_s, w, p)
        worst = max(rel(ref[k], got[k]) for k in keys)
        worst_all = max(worst_all, worst)
        ok &= worst <= TOL and got["status"] == "ok: optimal"
        print(f"  {name:15s} {'linprog':>8s}: " + "  ".join(f"{k}={ref[k]:.9g}" for k in keys))
        print(f"  {'':15s} {'pypsa':>8s}: " + "  ".join(f"{k}={got[k]:.9g}" for k in keys))
        print(f"  {'':15s} {'rel diff':>8s}: " + "  ".join(f"{k}={rel(ref[k], got[k]):.1e}"
                                                            for k in keys)
              + f"  [{got['status']}] {'OK' if worst <= TOL else 'MISMATCH'}")
    record("check_pypsa_peer", f"agreement with linprog, worst of {len(cases)} cases "
           f"(objective, E, P, P_inv; aim {TOL:g})", worst_all, "-")
    return ok


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def time_one(T: int, solver_options: dict) -> dict:
    s, q = small_profile()
    pypsa_optimum(s, q, 1.0, weight(len(s), 1.0), PARAMS, solver_options=solver_options)
    s, q = synthetic_profile(T)
    before = peak_rss_mb()
    out = pypsa_optimum(s, q, 1.0, weight(T, 1.0), PARAMS, solver_options=solver_options)
    out["rss_before_mb"], out["peak_rss_mb"] = before, peak_rss_mb()
    return out


def time_sizes(sizes, solver_options: dict) -> None:
    print(f"timing, HiGHS options {solver_options}, one fresh process per size")
    for T in sizes:
        cmd = [sys.executable, str(Path(__file__).resolve()), "--one", str(T),
               "--options", json.dumps(solver_options)]
        run = subprocess.run(cmd, capture_output=True, text=True, check=True)
        r = json.loads(run.stdout.strip().splitlines()[-1])
        print(f"  T = {T:6d}: build {r['build_s']:6.2f} s, HiGHS {r['solve_s']:7.2f} s "
              f"(solve call {r['solve_wall_s']:7.2f} s), peak RSS {r['peak_rss_mb']:5.0f} MB "
              f"({r['rss_before_mb']:.0f} MB before), "
              f"{r['status']}, iterations ipm/crossover/simplex {r['ipm_iterations']}/"
              f"{r['crossover_iterations']}/{r['simplex_iterations']}; "
              f"objective {r['objective_eur']:.6f} EUR/yr, E {r['energy_kwh']:.4f} kWh, "
              f"P {r['power_kw']:.4f} kW, Pinv {r['inverter_kw']:.4f} kW")
        what = f"T = {T:,} steps"
        record("check_pypsa_peer", f"{what}: build", r["build_s"], "s")
        record("check_pypsa_peer", f"{what}: HiGHS run", r["solve_s"], "s")
        record("check_pypsa_peer", f"{what}: peak memory", r["peak_rss_mb"], "MB")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--solver", help="HiGHS method (default: pypsa_peer's)")
    ap.add_argument("--sizes", type=int, nargs="+", default=list(SIZES))
    ap.add_argument("--skip-check", action="store_true")
    ap.add_argument("--one", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--options", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one is not None:
        print(json.dumps(time_one(args.one, json.loads(args.options))))
        return
    options = dict(DEFAULT_SOLVER_OPTIONS)
    if args.solver:
        options["solver"] = args.solver
    ok = True if args.skip_check else check_agreement()
    time_sizes(args.sizes, options)
    if not ok:
        sys.exit("agreement check failed")


if __name__ == "__main__":
    main()
