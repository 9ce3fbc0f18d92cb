"""Is a plan a local optimum in the network? (run as
``python bench/perturb.py PLAN.yaml [CASE] [--pct 20] [--volts 5]``).

The check of the network-consistent sizing issue's "better plans" item: the plan (a file
of ``essize evaluate``'s schema, e.g. one written by ``python bench/coupled.py CASE
--plans DIR``) is simulated as built in the example study with CASE's settings (those of
:mod:`coupled`; default ``sourced``), and so is every plan one change away from it:

- each ESS with energy and power together, energy alone and power alone up and down by
  ``--pct`` (default 20 %), and the ESS removed;
- each inverter up and down by ``--pct`` and removed, and an inverter of ``--pct`` of
  the plan's largest (at least 100 kW) added at each candidate substation without one;
- an ESS of ``--pct`` of the plan's largest ESS power (at least 100 kW), at the plan's
  median energy-to-power ratio, added at each candidate station without one;
- each controller threshold the plan uses (inverter on-voltage, ESS charge, ESS
  discharge) moved ``--volts`` (default 5 V) up and down, for every device at once.

Prints the plan's simulated net benefit, the trials' best five with their gain [%], and
whether any gains more than 1 % (the issue's criterion), and records the trials and the
best gain in docs/benchmarks.md as ``perturb PLAN`` (the plan file's name without its
suffix, e.g. ``sourced-reversible``). The trials are simulated on the local cores
(:func:`essize.workers.map_runs`); BLAS is pinned to one thread.
"""

from __future__ import annotations

from common import ROOT, machine, pin_one_thread, record

pin_one_thread()

import argparse  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

CRITERION_PCT = 1.0      # the "within 1 %"
ADD_MIN_KW = 100.0       # the least inverter added at another substation [kW]


def trials(study: Any, plan: Any, pct: float, volts: float) -> list[tuple[str, Any]]:
    """Every plan one change away from ``plan``, each with a label."""
    return (_resized(plan, pct) + _added(study, plan, pct)
            + _thresholds_moved(plan, volts))


def _resized(plan: Any, pct: float) -> list[tuple[str, Any]]:
    """Each device's sizes up and down by ``pct``, and each device removed."""
    out: list[tuple[str, Any]] = []

    def replaced(key: str, i: int, new: Any) -> Any:
        items = list(getattr(plan, key))
        if new is None:
            del items[i]
        else:
            items[i] = new
        return plan.model_copy(update={key: items})

    for i, e in enumerate(plan.ess):
        for k, sign in ((1.0 + pct / 100.0, "+"), (1.0 - pct / 100.0, "-")):
            for label, keys in (("E&P", ("energy_kwh", "power_kw")), ("E", ("energy_kwh",)),
                                ("P", ("power_kw",))):
                out.append((f"ESS {e.site} {label} {sign}{pct:g} %", replaced(
                    "ess", i, e.model_copy(update={key: getattr(e, key) * k
                                                   for key in keys}))))
        out.append((f"ESS {e.site} removed", replaced("ess", i, None)))
    for i, inv in enumerate(plan.inverters):
        for k, sign in ((1.0 + pct / 100.0, "+"), (1.0 - pct / 100.0, "-")):
            out.append((f"inverter {inv.site} {sign}{pct:g} %", replaced(
                "inverters", i, inv.model_copy(update={"power_kw": inv.power_kw * k}))))
        out.append((f"inverter {inv.site} removed", replaced("inverters", i, None)))
    return out


def _added(study: Any, plan: Any, pct: float) -> list[tuple[str, Any]]:
    """A device of the plan's kind added at each candidate site without one."""
    sz = study.sizing
    out: list[tuple[str, Any]] = []
    if plan.inverters:
        add = max(ADD_MIN_KW, pct / 100.0 * max(i.power_kw for i in plan.inverters))
        have = {i.site for i in plan.inverters}
        subs = (list(sz.inverter_sites) if sz.inverter_sites is not None
                else [sub.name for sub in study.supply.substations])
        for sub in subs:
            if sub not in have:
                new = plan.inverters[0].model_copy(update={"site": sub, "power_kw": add})
                out.append((f"inverter {sub} added ({add:.0f} kW)", plan.model_copy(
                    update={"inverters": [*plan.inverters, new]})))
    if plan.ess:
        add = max(ADD_MIN_KW, pct / 100.0 * max(e.power_kw for e in plan.ess))
        hours = float(np.median([e.energy_kwh / e.power_kw for e in plan.ess]))
        have = {e.site for e in plan.ess}
        stations = (list(sz.ess_sites) if sz.ess_sites is not None
                    else [st.name for st in study.line.stations])
        for site in stations:
            if site not in have:
                new = plan.ess[0].model_copy(update={"site": site, "power_kw": add,
                                                     "energy_kwh": add * hours})
                out.append((f"ESS {site} added ({add:.0f} kW, {add * hours:.2f} kWh)",
                            plan.model_copy(update={"ess": [*plan.ess, new]})))
    return out


def _thresholds_moved(plan: Any, volts: float) -> list[tuple[str, Any]]:
    """Each controller threshold the plan uses moved ``volts`` up and down (every device's
    at once, as the sizing sets them)."""
    out: list[tuple[str, Any]] = []
    for dv in (volts, -volts):
        if plan.inverters:
            out.append((f"on-voltage {dv:+g} V", plan.model_copy(update={"inverters": [
                i.model_copy(update={"on_voltage_v": i.on_voltage_v + dv})
                for i in plan.inverters]})))
        for key, name in (("charge_above_v", "charge"), ("discharge_below_v", "discharge")):
            if plan.ess:
                out.append((f"{name} threshold {dv:+g} V", plan.model_copy(update={"ess": [
                    e.model_copy(update={key: getattr(e, key) + dv}) for e in plan.ess]})))
    return out


def _net(study: Any, plan: Any) -> float | None:
    from essize.errors import ConvergenceError
    from essize.plans import evaluate
    from essize.profiles import candidate_sites

    try:
        return evaluate(study, plan, sites=candidate_sites(study).iloc[:0]) \
            .net_benefit_eur_per_year
    except ConvergenceError:
        return None


def main() -> None:
    import coupled

    from essize.config import load_study, study_with
    from essize.plans import load_plan
    from essize.workers import map_runs

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("plan")
    ap.add_argument("case", nargs="?", default="sourced", choices=list(coupled.CASES))
    ap.add_argument("--pct", type=float, default=20.0)
    ap.add_argument("--volts", type=float, default=5.0)
    args = ap.parse_args()
    print(f"machine: {machine()}")
    study = study_with(load_study(ROOT / "configs" / "example-metro.yaml"),
                       coupled.CASES[args.case])
    plan = load_plan(args.plan, study)
    t0 = time.perf_counter()
    centre = _net(study, plan)
    if centre is None:
        raise SystemExit("the network cannot solve the plan itself")
    tried = trials(study, plan, args.pct, args.volts)
    nets = map_runs(_net, [(study, p) for _, p in tried])
    elapsed = time.perf_counter() - t0
    print(f"plan {args.plan} (case {args.case}): {len(plan.ess)} ESS, {len(plan.inverters)} "
          f"inverters; simulated net benefit {centre:,.1f} EUR/yr")
    scored = sorted(((n, label) for (label, _), n in zip(tried, nets, strict=True)
                     if n is not None), reverse=True)
    unsolved = sum(n is None for n in nets)
    print(f"{len(tried)} trials in {elapsed:.1f} s ({unsolved} the network could not solve); "
          f"the best five:")
    for n, label in scored[:5]:
        print(f"  {label:40s} {n:12,.1f} EUR/yr  {100 * (n - centre) / abs(centre):+.2f} %")
    best = 100 * (scored[0][0] - centre) / abs(centre) if scored else 0.0
    verdict = "a local optimum" if best <= CRITERION_PCT else "NOT a local optimum"
    print(f"best trial {best:+.2f} %: {verdict} to {CRITERION_PCT:g} %")
    bench = f"perturb {Path(args.plan).stem}"
    record(bench, "trials one change away", len(tried), "-")
    record(bench, f"best trial's gain (a local optimum to {CRITERION_PCT:g} %)",
           f"{best:+.2f}", "%")


if __name__ == "__main__":
    main()
