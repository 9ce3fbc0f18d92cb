"""Benchmark of the sizing program (run as ``python bench/sizing.py``).

For each size (sites x scenarios x steps: 1 x 1 x 3,600, 1 x 1 x 86,400, 5 x 1 x 36,000), on
synthetic per-second profiles of one site (surplus pulses of 500-2,000 kW for 10-20 s every
60-120 s, demand of 1,000-3,000 kW for 20-40 s in between, about half the steps idle):

1. essize: ``SiteProgram`` (CVXPY, Clarabel) per site: build and solve time, peak memory of
   the process (each case runs in a fresh process), objective, E, P, P_inv;
2. the peer: the same program built with PyPSA (a Store with charger and discharger Links,
   ``e_cyclic``; ``bench/pypsa_peer.py``) and solved by HiGHS, one network per site, in the
   same run: the same figures, the ratio of total times and the agreement of the optimum
   (aim: the same optimum to 1e-4).

Aims (the sizing issue): at least 5x faster than PyPSA + HiGHS at every size, and a whole
service day at 1 s (86,400 steps) for one site under 10 s. BLAS is pinned to one thread.
Each figure is recorded in docs/benchmarks.md (the peer's beside essize's). The peer needs
PyPSA (``pip install pypsa``), which essize does not depend on; without it only essize's
figures are printed and recorded.
"""

from __future__ import annotations

from common import machine, pin_one_thread, record

pin_one_thread()

import multiprocessing as mp  # noqa: E402
import resource  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

SIZES = ((1, 3_600), (1, 86_400), (5, 36_000))
PARAMS = {"a_e": 60.0, "a_p": 25.0, "a_inv": 12.0, "eta_c": 0.95, "eta_d": 0.95,
          "eta_inv": 0.97, "price": 0.15, "export_price": 0.08, "soc_min": 0.1,
          "soc_max": 0.95, "c_rate": 20.0}
DAYS, HOURS = 365.0, 18.0   # the window stands for 18 h of service a day, all year


def profile(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Synthetic netted surplus and demand [kW] at 1 s (see the module docstring)."""
    rng = np.random.default_rng(seed)
    s, q = np.zeros(n), np.zeros(n)
    t = 0
    while t < n:
        pulse = int(rng.integers(10, 21))
        s[t:t + pulse] = rng.uniform(500, 2000)
        start = t + pulse + int(rng.integers(3, 10))
        q[start:start + int(rng.integers(20, 41))] = rng.uniform(1000, 3000)
        t += int(rng.integers(60, 121))
    q[s > 0] = 0.0
    return s, q


def weight(n: int) -> float:
    """Repetitions of an n-second window a year."""
    return DAYS * HOURS * 3600.0 / n


def ours(n_sites: int, n: int) -> dict:
    from essize.config import Technology
    from essize.sizing import Economics, SiteData, SiteProgram

    p = PARAMS
    tech = Technology(name="t", energy_cost_eur_per_kwh=0.0, power_cost_eur_per_kw=0.0,
                      charge_efficiency=p["eta_c"], discharge_efficiency=p["eta_d"],
                      soc_min=p["soc_min"], soc_max=p["soc_max"], max_c_rate_per_h=p["c_rate"],
                      calendar_life_years=10.0, cycle_life=1e12)
    econ = Economics(price=p["price"], export_price=p["export_price"], eta_inv=p["eta_inv"],
                     a_e={"t": p["a_e"]}, om_e={"t": 0.0}, a_p={"t": p["a_p"]},
                     a_inv=p["a_inv"],
                     wear={"t": 0.0}, demand_charge=0.0, capex_e={"t": 0.0},
                     capex_p={"t": 0.0}, capex_inv=0.0, om_share={"t": 0.0}, om_inv=0.0)
    build = solve = 0.0
    sites = []
    for k in range(n_sites):
        s, q = profile(n, seed=k)
        t0 = time.perf_counter()
        data = SiteData.from_windows(f"S{k}", [{"scenario": "b", "period": "p",
                                                "weight": weight(n), "dt_s": 1.0,
                                                "surplus_kw": s, "demand_kw": q}])
        prog = SiteProgram(data, (tech,), False)
        t1 = time.perf_counter()
        sol = prog.solve(econ, True, True)
        t2 = time.perf_counter()
        build += t1 - t0
        solve += t2 - t1
        sites.append({"objective_eur": sol.objective_keur * 1e3,
                      "energy_kwh": float(sol.energy_kwh[0]), "power_kw": float(sol.power_kw[0]),
                      "inverter_kw": sol.inverter_kw, "kept_steps": data.n_steps,
                      "status": sol.status})
    return {"build_s": build, "solve_s": solve, "sites": sites}


def peer(n_sites: int, n: int) -> dict:
    from pypsa_peer import pypsa_optimum

    build = solve = 0.0
    sites = []
    params = {**PARAMS, "allow_ess": True, "allow_inv": True}
    for k in range(n_sites):
        s, q = profile(n, seed=k)
        t0 = time.perf_counter()
        r = pypsa_optimum(s, q, 1.0, weight(n), params)
        elapsed = time.perf_counter() - t0
        build += r["build_s"]
        solve += elapsed - r["build_s"]
        sites.append({key: r[key] for key in ("objective_eur", "energy_kwh", "power_kw",
                                              "inverter_kw", "status")})
    return {"build_s": build, "solve_s": solve, "sites": sites}


def _child(which: str, n_sites: int, n: int, queue) -> None:
    sys.path.insert(0, str(__import__("pathlib").Path(__file__).parent))
    try:
        out = (ours if which == "ours" else peer)(n_sites, n)
        out["peak_mib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        queue.put(out)
    except Exception as exc:  # reported by the parent (e.g. PyPSA not installed)
        queue.put({"error": f"{type(exc).__name__}: {exc}"})


def run(which: str, n_sites: int, n: int) -> dict:
    """One case in a fresh process, so that its peak memory is its own."""
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    proc = ctx.Process(target=_child, args=(which, n_sites, n, queue))
    proc.start()
    out = queue.get()
    proc.join()
    return out


def rel(a: float, b: float) -> float:
    return abs(a - b) / max(abs(a), abs(b), 1e-12)


def main() -> None:
    import cvxpy as cp

    print(f"essize bench/sizing.py on {machine()}, NumPy {np.__version__}, "
          f"CVXPY {cp.__version__}")
    print("size (sites x scenarios x steps): essize build + solve [s], peak MiB | "
          "PyPSA + HiGHS build + solve [s], peak MiB | ratio | optimum agreement")
    for n_sites, n in SIZES:
        a = run("ours", n_sites, n)
        b = run("peer", n_sites, n)
        t_a = a["build_s"] + a["solve_s"]
        line = (f"{n_sites} x 1 x {n:,}: essize {a['build_s']:.2f} + {a['solve_s']:.2f} = "
                f"{t_a:.2f} s, {a['peak_mib']:.0f} MiB "
                f"({sum(s['kept_steps'] for s in a['sites']):,} steps kept)")
        what = f"{n_sites} x 1 x {n:,} (sites x scenarios x steps)"
        if "error" in b:
            print(line + f" | peer not run: {b['error']}")
            record("sizing", f"{what}: essize build + solve", t_a, "s", "peer not run")
            record("sizing", f"{what}: essize peak memory", a["peak_mib"], "MiB")
            continue
        t_b = b["build_s"] + b["solve_s"]
        worst = max(max(rel(x["objective_eur"], y["objective_eur"]),
                        rel(x["energy_kwh"], y["energy_kwh"]),
                        rel(x["power_kw"], y["power_kw"]),
                        rel(x["inverter_kw"], y["inverter_kw"]))
                    for x, y in zip(a["sites"], b["sites"], strict=True))
        print(line + f" | PyPSA {b['build_s']:.2f} + {b['solve_s']:.2f} = {t_b:.2f} s, "
              f"{b['peak_mib']:.0f} MiB | {t_b / t_a:.1f}x faster | max rel. diff "
              f"(objective, E, P, P_inv) {worst:.1e}")
        record("sizing", f"{what}: essize build + solve", t_a, "s",
               f"PyPSA + HiGHS {t_b:.2f} s (essize {t_b / t_a:.0f}x quicker; aim 5x)")
        record("sizing", f"{what}: essize peak memory", a["peak_mib"], "MiB",
               f"PyPSA {b['peak_mib']:,.0f} MiB")
        record("sizing", f"{what}: optimum agreement (objective, E, P, P_inv)", worst, "-",
               "against PyPSA + HiGHS")
        for x in a["sites"][:1]:
            print(f"    site S0: E {x['energy_kwh']:.3f} kWh, P {x['power_kw']:.1f} kW, "
                  f"P_inv {x['inverter_kw']:.1f} kW, objective {x['objective_eur']:,.1f} "
                  f"EUR/yr")


if __name__ == "__main__":
    main()
