"""The checks ``essize validate`` runs beyond the study's keys: the cheap stages whose
bad-input errors the commands would otherwise find only once they run.

- With a line and a timetable: :func:`essize.timetable.plan` (the runs of every
  interstation at ``driving.position_step_m``, the trips, the headway each period's dwell
  and run times allow, and the trains and fleet cells against ``limits``), allocating no
  fleet.
- With a run: :func:`essize.regen.regen` of the paper's single run (its figures finite),
  and with a line as well, the run's end on the line (:func:`essize.timetable.run_fleet`).

Each stage is bounded by the allocation budget the study passed
(:mod:`essize.config.allocation`), so these checks take well under a second on the bundled
studies. Whatever it accepts, those stages accept when a command runs them.
"""

from __future__ import annotations

from essize.config import Study
from essize.errors import MISSING, ConfigError, ModelError, Problem


def check_stages(study: Study) -> None:
    """Raise :class:`ConfigError` (every problem, keyed) for what the commands would refuse
    as bad input in the study's cheap stages (a run whose figures overflow is one problem
    at ``run``): first the sizing's controller thresholds within [U_0, U_max]
    (:func:`essize.sizing.thresholds.sizing_threshold_problems`), then the runs."""
    from essize.regen import regen
    from essize.sizing.thresholds import sizing_threshold_problems
    from essize.timetable import plan, run_fleet

    problems = sizing_threshold_problems(study)
    if problems:
        raise ConfigError(problems)
    if study.line is not None and study.timetable is not None:
        plan(study)
    if study.run is not None:
        try:
            regen(study)
        except ModelError as exc:
            raise ConfigError([Problem("run", MISSING, str(exc))]) from None
        if study.line is not None:
            run_fleet(study)


def supply_warnings(study: Study) -> list[str]:
    """What a valid supply implies that an engineer should know, one message each (the
    CLI prints them on stderr; ``--json`` outputs carry them): a regeneration limit
    below a substation's no-load voltage means that no train can return energy into the
    line near that substation, and its chopper burns all it regenerates there."""
    sup = study.supply
    if sup is None or sup.regen_max_voltage_v is None:
        return []
    from essize.network import substation_source  # on use: the network loads its kernel

    above = []
    for k, sub in enumerate(sup.substations):
        if not sub.has_source or not sub.in_service:
            continue
        u0 = substation_source(sub)[0]
        if u0 > sup.regen_max_voltage_v:
            key = ("no_load_voltage_v" if sub.no_load_voltage_v is not None
                   else "rectifier_rating" if sub.rectifier_rating is not None
                   else "rectifier")
            above.append(f"supply.substations.{k} ({sub.name}: {u0:.1f} V from {key})")
    if not above:
        return []
    return [f"supply.regen_max_voltage_v = {sup.regen_max_voltage_v:g} V is below the "
            f"no-load voltage of {', '.join(above)}: a train cannot return energy into the "
            f"line there; its braking resistor burns all it regenerates unless other trains "
            f"take it at a line voltage of at most {sup.regen_max_voltage_v:g} V"]
