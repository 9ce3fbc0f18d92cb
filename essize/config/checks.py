"""Consistency checks across keys, run after each block validated on its own; each returns
every problem with its key path."""

from __future__ import annotations

import difflib
from collections.abc import Callable

from essize.config.allocation import budget_problems
from essize.config.driving import Driving
from essize.config.line import Line
from essize.config.scenarios import Scenario
from essize.config.study import Study
from essize.config.supply import Supply
from essize.config.timetable import Timetable, parse_hhmm
from essize.errors import MISSING, ConfigError, Problem

#: builds (and validates) the study of one scenario: :func:`essize.config.scenario_study`
ScenarioBuilder = Callable[[Study, Scenario], Study]

# --------------------------------------------------------------------------------------
# Consistency checks across keys (each returns every problem with its key path)


def _check_profile(segments: list, name: str, start: float, end: float,
                   contiguous: bool) -> list[Problem]:
    problems: list[Problem] = []
    prev_end = start
    for k, seg in enumerate(segments):
        path = f"line.{name}.{k}"
        if seg.to_km <= seg.from_km:
            problems.append(Problem(f"{path}.to_km", seg.to_km,
                                    f"greater than from_km = {seg.from_km}"))
        if seg.from_km < start - 1e-9 or seg.to_km > end + 1e-9:
            problems.append(Problem(path, MISSING, f"a segment inside the line "
                                    f"[{start}, {end}] km; got [{seg.from_km}, {seg.to_km}]"))
        if contiguous and abs(seg.from_km - prev_end) > 1e-9:
            kind = "gap" if seg.from_km > prev_end else "overlap"
            problems.append(Problem(f"{path}.from_km", seg.from_km,
                                    f"{prev_end} (the previous segment's end): a {kind} in "
                                    f"the {name} profile"))
        elif not contiguous and seg.from_km < prev_end - 1e-9:
            problems.append(Problem(f"{path}.from_km", seg.from_km,
                                    f">= {prev_end}: {name} must be in order and not overlap"))
        prev_end = max(prev_end, seg.to_km) if not contiguous else seg.to_km
    if contiguous and segments and abs(prev_end - end) > 1e-9:
        problems.append(Problem(f"line.{name}.{len(segments) - 1}.to_km", prev_end,
                                f"{end} (the end of the line): the {name} profile must cover "
                                "the whole line"))
    return problems


def check_line(line: Line) -> list[Problem]:
    """Stations in chainage order with unique names and dwell times; profiles covering the
    line without gaps or overlaps; curves inside it and apart."""
    problems: list[Problem] = []
    names: set[str] = set()
    for i, st in enumerate(line.stations):
        if st.name in names:
            problems.append(Problem(f"line.stations.{i}.name", st.name, "a unique station name"))
        names.add(st.name)
        if i and st.km <= line.stations[i - 1].km:
            problems.append(Problem(f"line.stations.{i}.km", st.km,
                                    f"a chainage above {line.stations[i - 1].km} "
                                    f"({line.stations[i - 1].name}): stations in order"))
        if st.dwell_s is None and line.dwell_s is None:
            problems.append(Problem(f"line.stations.{i}.dwell_s", MISSING,
                                    "a dwell time here or a default line.dwell_s"))
        if not (line.first_km - 1e-9 <= st.km <= line.last_km + 1e-9):
            problems.append(Problem(f"line.stations.{i}.km", st.km,
                                    f"a chainage inside the line [{line.first_km}, "
                                    f"{line.last_km}] km"))
    if line.first_km >= line.last_km:
        problems.append(Problem("line.end_km", line.last_km, f"above start_km {line.first_km}"))
        return problems
    for name, segs, contiguous in (("gradients", line.gradients, True),
                                   ("speed_limits", line.speed_limits, True),
                                   ("curves", line.curves, False)):
        if segs:
            problems += _check_profile(segs, name, line.first_km, line.last_km, contiguous)
    return problems


def check_timetable(tt: Timetable, line: Line | None) -> list[Problem]:
    """Clock times valid and periods in order without overlap; unique names; per-interstation
    load lists as long as the line has interstations; a line to run on."""
    problems: list[Problem] = []
    if line is None:
        problems.append(Problem("line", MISSING, "a line: block for the timetable to run on"))
    prev_end, prev_name, names = -1.0, "", set()
    for k, p in enumerate(tt.periods):
        path = f"timetable.periods.{k}"
        if p.name in names:
            problems.append(Problem(f"{path}.name", p.name, "a unique period name"))
        names.add(p.name)
        bad = [k for k in ("start_hhmm", "end_hhmm") if _bad_clock(getattr(p, k))]
        for key in bad:
            problems.append(Problem(f"{path}.{key}", getattr(p, key),
                                    "a clock time 'HH:MM' between '00:00' and '24:00'"))
        if bad:
            continue
        start, end = p.start_s, p.end_s
        if end <= start:
            problems.append(Problem(f"{path}.end_hhmm", p.end_hhmm,
                                    f"a time after start_hhmm {p.start_hhmm!r}"))
        if start < prev_end:
            problems.append(Problem(f"{path}.start_hhmm", p.start_hhmm,
                                    f"no earlier than the end of period {prev_name!r}: "
                                    "periods in clock order, not overlapping"))
        prev_end, prev_name = end, p.name
        if p.load_factors is not None and line is not None:
            for direction in ("up", "down"):
                lf = getattr(p.load_factors, direction)
                if lf is not None and len(lf) != line.n_interstations:
                    problems.append(Problem(f"{path}.load_factors.{direction}", lf,
                                            f"one load factor per interstation: "
                                            f"{line.n_interstations} values, got {len(lf)}"))
    return problems


def _bad_clock(text: str) -> bool:
    try:
        parse_hhmm(text)
    except ValueError:
        return True
    return False


def check_driving(driving: Driving, line: Line | None) -> list[Problem]:
    """Interstation instructions name adjacent stations of the line."""
    problems: list[Problem] = []
    if not driving.interstations:
        return problems
    if line is None:
        return [Problem("driving.interstations", MISSING, "a line: block")]
    index = {st.name: i for i, st in enumerate(line.stations)}
    for k, item in enumerate(driving.interstations):
        path = f"driving.interstations.{k}"
        for key in ("from_station", "to_station"):
            name = getattr(item, key)
            if name not in index:
                near = difflib.get_close_matches(name, list(index), n=1)
                hint = f" (did you mean {near[0]!r}?)" if near else ""
                problems.append(Problem(f"{path}.{key}", name, f"a station of the line{hint}"))
        a, b = index.get(item.from_station), index.get(item.to_station)
        if a is not None and b is not None and abs(a - b) != 1:
            problems.append(Problem(path, MISSING, f"adjacent stations; {item.from_station!r} "
                                    f"and {item.to_station!r} are not neighbours"))
    return problems


def check_supply(supply: Supply, line: Line | None) -> list[Problem]:
    """Substations inside the line, in chainage order, with unique names."""
    problems: list[Problem] = []
    names: set[str] = set()
    for k, sub in enumerate(supply.substations):
        path = f"supply.substations.{k}"
        if sub.name in names:
            problems.append(Problem(f"{path}.name", sub.name, "a unique substation name"))
        names.add(sub.name)
        if k and sub.km <= supply.substations[k - 1].km:
            problems.append(Problem(f"{path}.km", sub.km, "substations in chainage order"))
        if line is not None and not (line.first_km - 1e-9 <= sub.km <= line.last_km + 1e-9):
            problems.append(Problem(f"{path}.km", sub.km, f"a chainage inside the line "
                                    f"[{line.first_km}, {line.last_km}] km"))
    if supply.substations and not any(sub.in_service for sub in supply.substations):
        problems.append(Problem("supply.substations", [s.name for s in supply.substations],
                                "at least one substation in service"))
    for k, km in enumerate(supply.cross_bonds_km):
        path = f"supply.cross_bonds_km.{k}"
        if line is not None and not (line.first_km - 1e-9 <= km <= line.last_km + 1e-9):
            problems.append(Problem(path, km, f"a chainage inside the line "
                                    f"[{line.first_km}, {line.last_km}] km"))
        if km in supply.cross_bonds_km[:k]:
            problems.append(Problem(path, km, "a chainage not listed before"))
    sites = names | {st.name for st in line.stations} if line is not None else names
    for k, ess in enumerate(supply.ess):
        if ess.site not in sites:
            near = difflib.get_close_matches(ess.site, sorted(sites), n=1)
            hint = f" (did you mean {near[0]!r}?)" if near else ""
            problems.append(Problem(f"supply.ess.{k}.site", ess.site,
                                    f"a station or substation name{hint}"))
    return problems


def check_study(study: Study, scenario_study: ScenarioBuilder) -> list[Problem]:
    """Every cross-key check of a validated study (PyPSA-style consistency checks), then
    the allocation budget (:mod:`essize.config.allocation`), then each scenario's study,
    built by ``scenario_study`` (:func:`essize.config.scenario_study`, which validates it
    with these checks in turn)."""
    problems: list[Problem] = []
    if study.line is not None:
        problems += check_line(study.line)
    if study.timetable is not None:
        problems += check_timetable(study.timetable, study.line)
    problems += check_driving(study.driving, study.line)
    if study.supply is not None:
        problems += check_supply(study.supply, study.line)
    if study.sizing is not None:
        problems += check_sizing(study)
    if not problems:   # the figures assume a consistent study (stations in order, ...)
        problems += budget_problems(study)
    if study.scenarios is not None and not problems:
        problems += check_scenarios(study, scenario_study)
    return problems


def check_sizing(study: Study) -> list[Problem]:
    """Sites that exist, windows that make sense, alternatives without duplicates."""
    problems: list[Problem] = []
    sz = study.sizing
    stations = [s.name for s in study.line.stations] if study.line is not None else []
    subs = [s.name for s in study.supply.substations] if study.supply is not None else []
    if study.line is None or study.timetable is None or study.supply is None:
        problems.append(Problem("sizing", MISSING, "line:, timetable: and supply: blocks "
                                "(sizing works on the network's profiles)"))
    for key, allowed, what in (("ess_sites", stations + subs, "stations or substations"),
                               ("inverter_sites", subs, "substations")):
        for k, name in enumerate(getattr(sz, key) or []):
            if name not in allowed:
                close = difflib.get_close_matches(name, allowed, n=1)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                listed = ", ".join(allowed[:20]) + (", ..." if len(allowed) > 20 else "")
                problems.append(Problem(f"sizing.{key}.{k}", name, f"one of the {what}"
                                        f"{hint}: {listed}"))
        problems += _repeats(f"sizing.{key}", list(getattr(sz, key) or []), "")
    for k, tech in enumerate(sz.technologies or []):
        if tech.soc_min >= tech.soc_max:
            problems.append(Problem(f"sizing.technologies.{k}.soc_min", tech.soc_min,
                                    f"below soc_max = {tech.soc_max}"))
    problems += _repeats("sizing.technologies", [t.name for t in sz.technologies or []],
                         ".name")
    return problems + _repeats("sizing.alternatives", list(sz.alternatives), "")


def _repeats(path: str, names: list[str], suffix: str) -> list[Problem]:
    return [Problem(f"{path}.{k}{suffix}", name, "a name not listed before")
            for k, name in enumerate(names) if names.index(name) != k]


def check_scenarios(study: Study, scenario_study: ScenarioBuilder) -> list[Problem]:
    """Unique names, at most 366 days in all, and every scenario a valid study (built by
    ``scenario_study``, which raises ConfigError for an invalid one)."""
    problems: list[Problem] = []
    scenarios = study.scenarios or []
    if not scenarios:
        problems.append(Problem("scenarios", [], "at least one scenario, or no scenarios key"))
    names = [sc.name for sc in scenarios]
    for k, sc in enumerate(scenarios):
        if names.index(sc.name) != k:
            problems.append(Problem(f"scenarios.{k}.name", sc.name, "a name not used before"))
    problems += _check_outages(study, scenarios)
    if problems:
        return problems
    total = sum(sc.days_per_year for sc in scenarios)
    if total > 366.0:
        problems.append(Problem("scenarios", total,
                                "days_per_year adding up to at most 366 days"))
    for k, sc in enumerate(scenarios):
        if any(key == "scenarios" or key.startswith("scenarios.") for key in sc.changes):
            problems.append(Problem(f"scenarios.{k}.changes", sorted(sc.changes),
                                    "changes to keys outside the scenarios block"))
            continue
        if sc.load_factor_scale != 1.0 and study.timetable is None:
            problems.append(Problem(f"scenarios.{k}.load_factor_scale", sc.load_factor_scale,
                                    "1.0 without a timetable: block (nothing to scale)"))
            continue
        try:
            scenario_study(study, sc)
        except ConfigError as exc:
            told: dict[str, list[Problem]] = {}
            for p in exc.problems:
                q = _scenario_problem(k, sc, p)
                told.setdefault(q.path, []).append(q)
            for same in told.values():   # one problem per key, the first cause
                q = same[0]
                more = f" (and {len(same) - 1} more)" if len(same) > 1 else ""
                problems.append(Problem(q.path, q.value, q.expected + more))
    return problems


def _check_outages(study: Study, scenarios: list[Scenario]) -> list[Problem]:
    """Every substation a scenario takes out of service exists, and is named once."""
    problems = []
    subs = [sub.name for sub in study.supply.substations] if study.supply else []
    for k, sc in enumerate(scenarios):
        for j, out in enumerate(sc.out_of_service):
            path = f"scenarios.{k}.out_of_service.{j}"
            if out not in subs:
                close = difflib.get_close_matches(out, subs, n=1)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                problems.append(Problem(path, out, f"a substation of supply.substations"
                                        f"{hint}: " + (", ".join(subs) or "there are none")))
            elif sc.out_of_service.index(out) != j:
                problems.append(Problem(path, out, "a substation not listed before"))
    return problems


def _scenario_problem(k: int, sc: Scenario, p: Problem) -> Problem:
    """A problem of a scenario's study, told at the scenario key that caused it."""
    for key in sc.changes:
        if p.path == key or p.path.startswith(key + "."):
            return Problem(f"scenarios.{k}.changes.{key}", sc.changes[key],
                           f"{p.expected} (at {p.path})" if p.path != key else p.expected)
    if sc.out_of_service and p.path.startswith("supply.substations"):
        return Problem(f"scenarios.{k}.out_of_service", list(sc.out_of_service),
                       f"an outage that leaves a valid supply, but {p.expected}")
    if sc.load_factor_scale != 1.0 and p.path.startswith("timetable.periods"):
        return Problem(f"scenarios.{k}.load_factor_scale", sc.load_factor_scale,
                       f"a scale that keeps every load factor valid, but {p.path} would be "
                       f"{p.value:.4g} ({p.expected})")
    return Problem(f"scenarios.{k}", sc.name, f"a scenario whose study is valid, but "
                   f"{p.path or '<study>'} = {p.value!r} is not {p.expected}")
