"""What a study will allocate, against its ``limits`` block, computed before anything is.

The figures and the key that drives each (named in the message, with the figure):

- stations on the line (``line.stations``) against ``limits.max_stations``;
- service periods (``timetable.periods``) against ``limits.max_periods``;
- positions of the driving grid: one run per period, direction and interstation, each
  sampled every ``driving.position_step_m`` over the longest interstation; the positions
  per run (the driving integration steps through them, one after another) against
  ``limits.max_positions_per_run``, and all runs' (stacked in one array by
  :func:`essize.driving.drive`, about 200 bytes a position) against
  ``limits.max_positions``;
- time steps of each period's fleet (``steady_state``: one headway, ``day``: the span of the
  periods, at ``timetable.time_step_s``) and of the single run (``run.t_s_s`` at
  ``run.time_step_s``), against ``limits.max_time_steps``;
- once the runs are known (:func:`fleet_problems`, called by the timetable before it
  allocates a fleet): trains in service per period against ``limits.max_trains`` and time
  steps x trains x network nodes (trains, substations and ESS sites) against
  ``limits.max_cells``.

The step key (``timetable.time_step_s``, ``driving.position_step_m``, ``run.time_step_s``)
is named when its default would keep the figure within the limit; otherwise the extent
(the headway, the line, the run's duration) is. Each figure costs O(1) to compute.
"""

from __future__ import annotations

import itertools
import math

from essize.config.driving import Driving
from essize.config.study import Study
from essize.config.timetable import Timetable
from essize.config.train import Run
from essize.errors import Problem

_DEFAULT_FLEET_STEP_S = Timetable.model_fields["time_step_s"].default
_DEFAULT_POSITION_STEP_M = Driving.model_fields["position_step_m"].default
_DEFAULT_RUN_STEP_S = Run.model_fields["time_step_s"].default


def count(x: float) -> str:
    """A count for a message: separators below 1e15, else three significant digits."""
    return f"{x:,.0f}" if x < 1e15 else f"{x:.3g}"


def _raise_hint(key: str) -> str:
    return f"or raise the limit on purpose (--set limits.{key}=N)"


def budget_problems(study: Study) -> list[Problem]:
    """Every static figure of the study beyond its limits (empty: within budget)."""
    lim = study.limit
    problems: list[Problem] = []
    line, tt = study.line, study.timetable
    if line is not None and len(line.stations) > lim.max_stations:
        problems.append(Problem("line.stations", f"{len(line.stations):,} stations",
                                f"at most {lim.max_stations:,} stations (limits.max_stations); "
                                "fewer stations, " + _raise_hint("max_stations")))
    if tt is not None:
        problems += _period_problems(study, tt)
    if line is not None and tt is not None and line.n_interstations > 0:
        problems += _position_problems(study)
    if study.run is not None:
        run = study.run
        steps = run.t_s_s / run.time_step_s
        if steps > lim.max_time_steps:
            path, value = (("run.time_step_s", run.time_step_s)
                           if run.t_s_s / _DEFAULT_RUN_STEP_S <= lim.max_time_steps
                           else ("run.t_s_s", run.t_s_s))
            problems.append(Problem(path, value, (
                f"a run of at most {lim.max_time_steps:,} time steps (limits.max_time_steps): "
                f"t_s_s / time_step_s = {run.t_s_s:g} s / {run.time_step_s:g} s = "
                f"{count(steps)} steps; a longer step or a shorter run, "
                + _raise_hint("max_time_steps"))))
    return problems


def _period_problems(study: Study, tt: Timetable) -> list[Problem]:
    lim = study.limit
    problems: list[Problem] = []
    if len(tt.periods) > lim.max_periods:
        problems.append(Problem("timetable.periods", f"{len(tt.periods):,} periods",
                                f"at most {lim.max_periods:,} periods (limits.max_periods); "
                                "fewer periods, " + _raise_hint("max_periods")))
    step = tt.time_step_s
    if tt.mode == "day":
        span = max(p.end_s for p in tt.periods) - min(p.start_s for p in tt.periods)
        if span / step > lim.max_time_steps:
            problems.append(Problem("timetable.time_step_s", step, (
                f"a step giving at most {lim.max_time_steps:,} time steps for the day "
                f"(limits.max_time_steps): its periods span {span:,.0f} s, i.e. "
                f"{count(span / step)} steps; a longer step, " + _raise_hint("max_time_steps"))))
        return problems
    for k, p in enumerate(tt.periods):
        steps = p.headway_s / step
        if steps <= lim.max_time_steps:
            continue
        by_step = p.headway_s / _DEFAULT_FLEET_STEP_S <= lim.max_time_steps
        path, value = (("timetable.time_step_s", step) if by_step
                       else (f"timetable.periods.{k}.headway_s", p.headway_s))
        problems.append(Problem(path, value, (
            f"at most {lim.max_time_steps:,} time steps in a period's fleet "
            f"(limits.max_time_steps; in steady_state mode one headway at "
            f"timetable.time_step_s): period {p.name!r} has {p.headway_s:g} s / {step:g} s = "
            f"{count(steps)} steps; " + ("a longer time step, " if by_step else
                                         "a shorter headway (or mode: day), ")
            + _raise_hint("max_time_steps"))))
        break   # one message for the key, not one per period
    return problems


def _position_problems(study: Study) -> list[Problem]:
    lim = study.limit
    line, tt = study.line, study.timetable
    kms = [s.km for s in line.stations]
    longest_m = max(abs(b - a) for a, b in itertools.pairwise(kms)) * 1e3
    runs = len(tt.periods) * 2 * line.n_interstations

    def per_run(step_m: float) -> float:
        return max(2.0, math.ceil(longest_m / step_m)) + 1

    step = study.driving.position_step_m
    where = (f"the longest interstation, {longest_m:,.0f} m, every {step:g} m")
    extent = ("line.stations", f"{len(kms):,} stations over {abs(kms[-1] - kms[0]):,.3f} km")
    problems = []
    if per_run(step) > lim.max_positions_per_run:   # the driving loop steps through them
        by_step = per_run(_DEFAULT_POSITION_STEP_M) <= lim.max_positions_per_run
        path, value = ("driving.position_step_m", step) if by_step else extent
        problems.append(Problem(path, value, (
            f"at most {lim.max_positions_per_run:,} positions per run "
            f"(limits.max_positions_per_run): {where} gives {count(per_run(step))}; "
            + ("a longer position step, " if by_step else "a shorter interstation, ")
            + _raise_hint("max_positions_per_run"))))
        return problems
    if runs * per_run(step) > lim.max_positions:   # every run is held in one array
        by_step = runs * per_run(_DEFAULT_POSITION_STEP_M) <= lim.max_positions
        path, value = ("driving.position_step_m", step) if by_step else extent
        problems.append(Problem(path, value, (
            f"at most {lim.max_positions:,} positions on the driving grid "
            f"(limits.max_positions): {runs:,} runs (periods x 2 directions x "
            f"interstations) x {count(per_run(step))} positions per run ({where}) = "
            f"{count(runs * per_run(step))}; "
            + ("a longer position step, " if by_step else "a shorter line or fewer periods, ")
            + _raise_hint("max_positions"))))
    return problems


def network_nodes(study: Study, n_trains: int) -> int:
    """Nodes of the network a fleet of ``n_trains`` is solved on: the trains, the
    substations and the ESS sites (one node each; the load flow adds at most a few)."""
    supply = study.supply
    if supply is None:
        return n_trains
    return n_trains + len(supply.substations) + len(supply.ess)


def fleet_problems(study: Study, path: str, value: object, name: str, n_steps: int,
                   n_trains: int, n_columns: int | None = None) -> list[Problem]:
    """A fleet of ``n_steps`` x ``n_trains`` (period ``name``; key ``path``, whose value is
    ``value``, drives its trains; ``n_columns`` trajectories, default one per train) against
    ``limits.max_trains`` and ``limits.max_cells``, before it is allocated."""
    lim = study.limit
    problems: list[Problem] = []
    if n_trains > lim.max_trains:
        problems.append(Problem(path, value, (
            f"at most {lim.max_trains:,} trains in service (limits.max_trains): "
            f"{name!r} needs {n_trains:,}; a longer headway, " + _raise_hint("max_trains"))))
    columns = n_trains if n_columns is None else n_columns
    nodes = network_nodes(study, columns)
    cells = n_steps * columns * nodes
    if cells > lim.max_cells:
        problems.append(Problem("timetable.time_step_s", study.timetable.time_step_s, (
            f"at most {lim.max_cells:,} cells (limits.max_cells, time steps x trains x "
            f"network nodes) in a fleet: {name!r} has {n_steps:,} x {columns:,} x "
            f"{nodes:,} = {count(cells)}; a longer time step, " + _raise_hint("max_cells"))))
    return problems
