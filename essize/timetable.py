"""Timetable and fleet: from a line, a train and service periods to the position, speed,
mass and pantograph power of every train on a common time grid.

Service model. Trains run terminal to terminal in both directions (up = towards higher
chainage), stopping at every station for its dwell time, and turn round at each terminal in
at least ``turnaround_s``. Each service period has one headway and one load pattern.

``steady_state`` (default): within a period the timetable is periodic with the headway h,
so the whole fleet repeats every h. A train's round trip takes
C_min = T_up + T_down + 2 turnaround; the period needs N = ceil(C_min / h) trains and the
cycle is stretched to C = N h (the slack is added as layover, half at each terminal).
Train j is the cycle shifted by j h, and one headway [0, h) describes the period fully:
the fleet at t + h is the fleet at t with each train replaced by the next.

``day``: departures from the up terminal every headway through each period, down
departures mirrored (offset by the up trip time plus turnaround); vehicles are assigned to
trips at each terminal, the latest arrived ready train first (which needs the fewest
vehicles for fixed departures); a train is in service from a departure to its last arrival
before a long wait (then stabled, see ``_day_fleet``); a period's trains in service are
those counted at its middle, or one round trip after its start if that is later.

Powers on the grid are interval averages over [t, t + dt) (the difference of cumulative
energies), so that energies are conserved exactly by the grid; positions, speeds and masses
are the values at t. The time step is adjusted so that it divides the headway.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from essize.config import Line, Period, Study, Timetable
from essize.config.allocation import fleet_problems
from essize.driving import Lane, Runs, drive
from essize.errors import MISSING, ConfigError, Problem
from essize.line import DOWN, UP, LineGeometry

DIRECTIONS = ("up", "down")
J_PER_KWH = 3.6e6


@dataclass(frozen=True)
class Trajectory:
    """A piecewise description of one train over time: breakpoints ``t_s`` [s] with chainage
    ``km``, speed ``v_mps``, cumulative energies [J] (``e_elec_j`` at the pantograph,
    ``e_mech_j`` at the wheels, ``e_fric_j`` friction braking), the mass of the interval
    starting there [kg] and the direction (+1 up, -1 down, 0 standing at a terminal)."""

    t_s: np.ndarray
    km: np.ndarray
    v_mps: np.ndarray
    e_elec_j: np.ndarray
    e_mech_j: np.ndarray
    e_fric_j: np.ndarray
    mass_kg: np.ndarray
    direction: np.ndarray

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1] - self.t_s[0])

    def shifted(self, dt: float, energy: tuple[float, float, float] = (0.0, 0.0, 0.0)
                ) -> Trajectory:
        """The same trajectory ``dt`` later, with energies offset."""
        return Trajectory(self.t_s + dt, self.km, self.v_mps, self.e_elec_j + energy[0],
                          self.e_mech_j + energy[1], self.e_fric_j + energy[2], self.mass_kg,
                          self.direction)

    def sample(self, times: np.ndarray, period_s: float | None = None
               ) -> dict[str, np.ndarray]:
        """Values at ``times`` and interval-average powers between them (see
        :func:`_sample`)."""
        return _sample(self, np.asarray(times, dtype=float), period_s)

    def end_energy(self) -> tuple[float, float, float]:
        return float(self.e_elec_j[-1]), float(self.e_mech_j[-1]), float(self.e_fric_j[-1])

    def standing(self, until_s: float, aux_w: float, direction: int = 0) -> Trajectory:
        """Standing still at the last point until ``until_s`` (auxiliaries drawing)."""
        t0 = float(self.t_s[-1])
        e = self.end_energy()
        return Trajectory(np.array([t0, until_s]), np.repeat(self.km[-1], 2), np.zeros(2),
                          np.array([e[0], e[0] + aux_w * (until_s - t0)]),
                          np.repeat(e[1], 2), np.repeat(e[2], 2),
                          np.repeat(self.mass_kg[-1], 2), np.full(2, direction))


def concat(parts: list[Trajectory]) -> Trajectory:
    """Join trajectories that follow each other in time and energy."""
    return Trajectory(*(np.concatenate([getattr(p, f) for p in parts])
                        for f in ("t_s", "km", "v_mps", "e_elec_j", "e_mech_j", "e_fric_j",
                                  "mass_kg", "direction")))


def _run_trajectory(runs: Runs, i: int) -> Trajectory:
    lane = runs.lanes[i]
    n1 = runs.t_s.shape[1]
    zero = np.zeros(1)
    return Trajectory(runs.t_s[i], runs.km[i], runs.v_mps[i],
                      np.concatenate([zero, np.cumsum(runs.e_elec_j[i])]),
                      np.concatenate([zero, np.cumsum(runs.e_mech_j[i])]),
                      np.concatenate([zero, np.cumsum(runs.e_fric_j[i])]),
                      np.full(n1, runs.mass_kg[i]), np.full(n1, lane.direction))


def trip(runs: Runs, lane_ids: list[int], dwells_s: list[float], aux_w: float) -> Trajectory:
    """A terminal-to-terminal trip: the runs in order with the dwell at each intermediate
    station (``dwells_s[k]`` after run k); times from departure [s]."""
    parts: list[Trajectory] = []
    t, e = 0.0, (0.0, 0.0, 0.0)
    for k, i in enumerate(lane_ids):
        run = _run_trajectory(runs, i).shifted(t, e)
        parts.append(run)
        t, e = float(run.t_s[-1]), run.end_energy()
        if k < len(lane_ids) - 1 and dwells_s[k] > 0:
            stand = run.standing(t + dwells_s[k], aux_w, int(run.direction[-1]))
            stand = Trajectory(stand.t_s, stand.km, stand.v_mps, stand.e_elec_j,
                               stand.e_mech_j, stand.e_fric_j,
                               np.full(2, runs.mass_kg[lane_ids[k + 1]]), stand.direction)
            parts.append(stand)
            t, e = float(stand.t_s[-1]), stand.end_energy()
    return concat(parts)


@dataclass(frozen=True)
class Fleet:
    """Every train on one time grid (rows: times, columns: trains).

    ``km``, ``v_mps``, ``mass_t``, ``direction`` are values at ``t_s`` (NaN / 0 when out of
    service); ``p_mech_kw``, ``p_elec_kw`` (pantograph, physical convention, auxiliaries
    included), ``p_friction_kw`` are averages over [t, t + dt_s). ``periodic``: the grid is
    one headway of a steady state (the fleet repeats after it).
    """

    name: str
    t_s: np.ndarray
    dt_s: float
    trains: list[str]
    km: np.ndarray
    v_mps: np.ndarray
    mass_t: np.ndarray
    direction: np.ndarray
    p_mech_kw: np.ndarray
    p_elec_kw: np.ndarray
    p_friction_kw: np.ndarray
    periodic: bool

    @property
    def in_service(self) -> np.ndarray:
        """True where a train is in service."""
        return np.isfinite(self.km)

    def energy_kwh(self, column: str = "p_elec_kw") -> float:
        """Energy over the grid [kWh] (sum of interval averages times dt)."""
        return float(np.sum(getattr(self, column)) * self.dt_s / 3600.0)

    def to_frame(self) -> pd.DataFrame:
        """Tidy table: one row per train and time in service."""
        n_t, n = self.km.shape
        frame = pd.DataFrame({
            "fleet": self.name, "t_s": np.repeat(self.t_s, n),
            "train": np.tile(np.array(self.trains), n_t),
            "km": self.km.ravel(), "v_mps": self.v_mps.ravel(), "mass_t": self.mass_t.ravel(),
            "direction": np.where(self.direction.ravel() > 0, "up",
                                  np.where(self.direction.ravel() < 0, "down", "terminal")),
            "p_mech_kw": self.p_mech_kw.ravel(), "p_elec_kw": self.p_elec_kw.ravel(),
            "p_friction_kw": self.p_friction_kw.ravel()})
        return frame[np.isfinite(frame["km"].to_numpy())].reset_index(drop=True)


def _sample(traj: Trajectory, times: np.ndarray, period_s: float | None = None
            ) -> dict[str, np.ndarray]:
    """Values at ``times`` and interval-average powers over [t_k, t_k+1) [W].

    With ``period_s`` the trajectory repeats (a cycle starting at t = 0); otherwise times
    outside it are out of service (NaN position, zero power)."""
    t0, t_end = float(traj.t_s[0]), float(traj.t_s[-1])
    if period_s is not None:
        laps = np.floor((times - t0) / period_s)
        tau = times - laps * period_s
    else:
        laps = np.zeros_like(times)
        tau = np.clip(times, t0, t_end)
    out: dict[str, np.ndarray] = {}
    for name in ("e_elec_j", "e_mech_j", "e_fric_j"):
        values = getattr(traj, name)
        cum = np.interp(tau, traj.t_s, values) + laps * (values[-1] - values[0])
        dt = np.diff(times)
        out[name.replace("e_", "p_").replace("_j", "_w")] = np.diff(cum) / dt
    k = np.clip(np.searchsorted(traj.t_s, tau[:-1], side="right") - 1, 0, len(traj.t_s) - 1)
    out["km"] = np.interp(tau[:-1], traj.t_s, traj.km)
    out["v_mps"] = np.interp(tau[:-1], traj.t_s, traj.v_mps)
    out["mass_kg"] = traj.mass_kg[k]
    out["direction"] = traj.direction[k]
    if period_s is None:
        outside = (times[:-1] < t0) | (times[:-1] >= t_end)
        for name in ("km", "v_mps", "mass_kg"):
            out[name] = np.where(outside, np.nan, out[name])
        out["direction"] = np.where(outside, 0, out["direction"])
    return out


def _fleet(name: str, trajs: list[tuple[str, Trajectory, float | None]], times: np.ndarray,
           periodic: bool) -> Fleet:
    cols = [_sample(tr, times, per) for _, tr, per in trajs]

    def stack(key: str, scale: float = 1.0) -> np.ndarray:
        if not cols:
            return np.zeros((len(times) - 1, 0))
        return np.column_stack([c[key] for c in cols]) * scale

    return Fleet(name, times[:-1], float(times[1] - times[0]), [t for t, _, _ in trajs],
                 stack("km"), stack("v_mps"), stack("mass_kg", 1e-3),
                 stack("direction").astype(np.int8), stack("p_mech_w", 1e-3),
                 stack("p_elec_w", 1e-3), stack("p_fric_w", 1e-3), periodic)


# --------------------------------------------------------------------------------------
# Lanes of a study


@dataclass(frozen=True)
class LaneKey:
    period: str
    direction: str
    k: int  # interstation index in travel order


def _driving_rule(study: Study, a: int, b: int) -> tuple[float, float, float | None, str]:
    """(speed cap, coasting speed, target run time, key path) for the run a -> b."""
    names = [s.name for s in study.line.stations]
    cap, coast, target = math.inf, study.driving.coast_from_mps or math.inf, None
    path = "driving.coast_from_mps"
    for k, item in enumerate(study.driving.interstations):
        i, j = names.index(item.from_station), names.index(item.to_station)
        if (i, j) == (a, b) or (item.both_directions and (j, i) == (a, b)):
            cap = item.v_max_mps or cap
            coast = item.coast_from_mps or coast
            target = item.target_run_time_s
            path = f"driving.interstations.{k}"
    return cap, coast, target, path


def build_lanes(study: Study) -> tuple[list[Lane], dict[LaneKey, int]]:
    """One lane per period, direction and interstation (in travel order)."""
    line, tt = study.line, study.timetable
    lanes: list[Lane] = []
    index: dict[LaneKey, int] = {}
    n = line.n_interstations
    for p in tt.periods:
        for direction in DIRECTIONS:
            for k in range(n):
                a, b = (k, k + 1) if direction == "up" else (n - k, n - k - 1)
                cap, coast, target, path = _driving_rule(study, a, b)
                sa, sb = line.stations[a], line.stations[b]
                index[LaneKey(p.name, direction, k)] = len(lanes)
                lanes.append(Lane(sa.km * 1e3, sb.km * 1e3, UP if direction == "up" else DOWN,
                                  p.load(direction, k), cap, coast, target,
                                  f"{sa.name} -> {sb.name} ({p.name})", path))
    return lanes, index


# --------------------------------------------------------------------------------------
# The timetable result


@dataclass(frozen=True)
class TimetableResult:
    """Runs, trips, fleets and the planner's tables of one study."""

    study: Study
    runs: Runs
    lane_index: dict[LaneKey, int]
    trips: dict[tuple[str, str], Trajectory]
    interstations: pd.DataFrame
    stations: pd.DataFrame
    periods: pd.DataFrame
    fleets: dict[str, Fleet] = field(repr=False)

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form (``essize timetable --json``)."""
        def records(frame: pd.DataFrame) -> list[dict]:
            return [{k: (v.item() if hasattr(v, "item") else v) for k, v in row.items()}
                    for row in frame.to_dict(orient="records")]
        return {"mode": self.study.timetable.mode, "interstations": records(self.interstations),
                "stations": records(self.stations), "periods": records(self.periods)}


def _dwells(line: Line, direction: str) -> list[float]:
    n = line.n_interstations
    order = range(1, n) if direction == "up" else range(n - 1, 0, -1)
    return [line.dwell_of(i) for i in order]


def _min_headway(study: Study, runs: Runs, index: dict[LaneKey, int], period: Period
                 ) -> tuple[float, str]:
    """Shortest headway the period's runs allow at an intermediate station [s] and where.

    Station headway (after the TCQSM's structure, clearance + dwell + margin): the leader
    dwells, then clears the platform (runs its own length L from standstill); meanwhile the
    follower must stay a train length plus its service braking distance from top speed,
    L + v_top^2 / (2 b), short of the stopping point; it then needs the approach time to stop.
    """
    line, train = study.line, study.train
    n = line.n_interstations
    length, b = train.length_m, train.service_deceleration_mps2 or math.inf
    best, where = 0.0, ""
    for direction in DIRECTIONS:
        dwells = _dwells(line, direction)
        for k in range(n - 1):  # station between run k (arriving) and run k + 1 (leaving)
            arr, dep = index[LaneKey(period.name, direction, k)], index[LaneKey(
                period.name, direction, k + 1)]
            clear = float(np.interp(min(length, runs.s_m[dep, -1]), runs.s_m[dep],
                                    runs.t_s[dep]))
            s_arr = runs.s_m[arr]
            reach = length + runs.v_mps[arr].max() ** 2 / (2 * b)
            approach = float(runs.t_s[arr, -1] - np.interp(max(s_arr[-1] - reach, 0.0), s_arr,
                                                            runs.t_s[arr]))
            need = dwells[k] + clear + approach + study.timetable.operating_margin_s
            if need > best:
                station = line.stations[k + 1 if direction == "up" else n - k - 1].name
                best = need
                where = (f"{station} ({direction}): dwell {dwells[k]:.0f} s + clearing "
                         f"{clear:.0f} s + approach {approach:.0f} s")
    return best, where


@dataclass(frozen=True)
class TimetablePlan:
    """What the timetable knows before it allocates a fleet: the runs, the trips, the
    planner's per-period rows and (day mode) each vehicle's duty."""

    lanes: list[Lane]
    index: dict[LaneKey, int]
    runs: Runs
    trips: dict[tuple[str, str], Trajectory]
    period_rows: list[dict[str, Any]]
    duties: list[list[tuple[float, str, str]]] | None


def plan(study: Study) -> TimetablePlan:
    """Runs of every interstation, direction and period, the trips, the trains each period
    needs, checked against the headways the runs allow and the study's ``limits`` (trains
    in service, time steps x trains x network nodes), with no fleet allocated: what
    ``essize validate`` runs so that whatever it accepts, :func:`timetable` builds.

    Raises ConfigError for a study without line or timetable, a train that cannot run the
    line, a headway shorter than the dwell and run times allow, or a fleet beyond the
    limits.
    """
    if study.line is None or study.timetable is None:
        missing = [k for k in ("line", "timetable") if getattr(study, k) is None]
        raise ConfigError([Problem(k, MISSING, f"a {k}: block for this command") for k in missing])
    line, tt, train = study.line, study.timetable, study.train
    geo = LineGeometry.from_line(line)
    lanes, index = build_lanes(study)
    with np.errstate(over="ignore", invalid="ignore"):   # checked just below
        runs = drive(train, study.environment, geo, lanes, study.driving.position_step_m,
                     study.driving.remotor_below_mps)
    _check_finite_runs(runs)
    n = line.n_interstations
    trips = {(p.name, d): trip(runs, [index[LaneKey(p.name, d, k)] for k in range(n)],
                               _dwells(line, d), train.auxiliary_power_w)
             for p in tt.periods for d in DIRECTIONS}
    problems, period_rows = [], []
    for pk, p in enumerate(tt.periods):
        need, where = _min_headway(study, runs, index, p)
        if p.headway_s < need - 1e-9:
            problems.append(Problem(f"timetable.periods.{pk}.headway_s", p.headway_s,
                                    f"at least {need:.0f} s, the shortest headway the dwell and "
                                    f"run times allow at {where}"))
        t_up, t_down = trips[(p.name, "up")].duration_s, trips[(p.name, "down")].duration_s
        cycle_min = t_up + t_down + 2 * tt.turnaround_s
        trains = math.ceil(cycle_min / p.headway_s - 1e-9)
        period_rows.append({"name": p.name, "start_hhmm": p.start_hhmm, "end_hhmm": p.end_hhmm,
                            "headway_s": p.headway_s, "trains_in_service": trains,
                            "trip_time_up_s": t_up, "trip_time_down_s": t_down,
                            "cycle_time_s": cycle_min, "min_headway_s": need})
        if tt.mode != "day":
            steps = len(_grid(p.headway_s, tt.time_step_s)) - 1
            problems += [q for q in fleet_problems(
                study, f"timetable.periods.{pk}.headway_s", p.headway_s, p.name, steps, trains)
                if q.path not in {r.path for r in problems}]   # one message per key
    if problems:
        raise ConfigError(problems)
    duties = None
    if tt.mode == "day":
        duties = _duties(study, trips)
        steps, columns = _day_shape(study, trips, duties)
        problems = fleet_problems(study, "timetable.periods",
                                  f"{len(tt.periods)} periods", "the day", steps, len(duties),
                                  columns)
        if problems:
            raise ConfigError(problems)
    return TimetablePlan(lanes, index, runs, trips, period_rows, duties)


def _check_finite_runs(runs: Runs) -> None:
    """ConfigError if a run's times or energies are not finite numbers (an input such as
    train.mass_t = 1e308 overflows double precision): nothing non-finite goes further."""
    bad = [name for name, a in (("run times", runs.t_s), ("speeds", runs.v_mps),
                                ("energies", runs.e_elec_j), ("forces", runs.force_n))
           if not np.isfinite(a).all()]
    if bad:
        raise ConfigError([Problem("train", MISSING, (
            f"a train whose runs are finite numbers; its {', '.join(bad)} are not: an input "
            "is too large (or small) for double precision (check train.mass_t, the "
            "efficiencies and the train's forces, powers and resistance)"))])


def timetable(study: Study) -> TimetableResult:
    """Runs of every interstation, direction and period; trips; the fleet; the tables.

    Raises ConfigError as :func:`plan` does, before any fleet is allocated.
    """
    pl = plan(study)
    tt, train = study.timetable, study.train
    runs, index, trips = pl.runs, pl.index, pl.trips
    summary = runs.summary()
    inter = _interstation_table(study, pl.lanes, index, summary)
    stations = _station_table(study, inter)
    periods = pd.DataFrame(pl.period_rows)
    per_hour = stations.groupby("period", sort=False)["regenerated_kwh_per_h"].sum()
    periods["regenerated_kwh_per_h"] = periods["name"].map(per_hour).to_numpy()
    if tt.mode == "day":
        fleets, in_service = _day_fleet(study, trips, pl.duties)
        periods["trains_in_service"] = periods["name"].map(in_service).to_numpy()
    else:
        fleets = {p.name: _steady_fleet(p, trips, tt, train.auxiliary_power_w)
                  for p in tt.periods}
    return TimetableResult(study, runs, index, trips, inter, stations, periods, fleets)


def _interstation_table(study: Study, lanes: list[Lane], index: dict[LaneKey, int],
                        summary: pd.DataFrame) -> pd.DataFrame:
    line = study.line
    n = line.n_interstations
    names = ("distance_m", "run_time_s", "top_speed_mps", "traction_kwh", "braking_kwh",
             "friction_kwh", "mass_t", "load_factor")
    cols = {name: summary[name].to_numpy(dtype=float) for name in names}  # once, not per row
    rows = []
    for key, i in index.items():
        a, b = (key.k, key.k + 1) if key.direction == "up" else (n - key.k, n - key.k - 1)
        rows.append({"period": key.period, "direction": key.direction,
                     "from": line.stations[a].name, "to": line.stations[b].name,
                     **{name: float(cols[name][i]) for name in names}})
    return pd.DataFrame(rows)


def _station_table(study: Study, inter: pd.DataFrame) -> pd.DataFrame:
    """Energy returned at the pantograph on the run into each station, per arriving train
    and per hour (both directions), per period."""
    # the braking energies of the runs into each station, by (period, station, direction):
    # one pass over the interstations (not a filter of the table per station)
    into: dict[tuple[str, str, str], list[float]] = {}
    for period, to, direction, kwh in zip(inter["period"], inter["to"], inter["direction"],
                                          inter["braking_kwh"].to_numpy(dtype=float),
                                          strict=True):
        into.setdefault((period, to, direction), []).append(float(kwh))
    rows = []
    for p in study.timetable.periods:
        for st in study.line.stations:
            regen = {d: float(-np.sum(into[(p.name, st.name, d)]))
                     if (p.name, st.name, d) in into else 0.0 for d in DIRECTIONS}
            trains_per_h = 3600.0 / p.headway_s
            rows.append({"period": p.name, "station": st.name, "km": st.km,
                         "regenerated_kwh_up": regen["up"],
                         "regenerated_kwh_down": regen["down"],
                         "regenerated_kwh_per_h": (regen["up"] + regen["down"]) * trains_per_h})
    return pd.DataFrame(rows)


def _grid(duration_s: float, step_s: float) -> np.ndarray:
    n = max(1, round(duration_s / step_s))
    return np.linspace(0.0, duration_s, n + 1)


def _steady_fleet(p: Period, trips: dict, tt: Timetable, aux_w: float) -> Fleet:
    up, down = trips[(p.name, "up")], trips[(p.name, "down")]
    cycle_min = up.duration_s + down.duration_s + 2 * tt.turnaround_s
    n_trains = math.ceil(cycle_min / p.headway_s - 1e-9)
    cycle = n_trains * p.headway_s
    layover = tt.turnaround_s + (cycle - cycle_min) / 2
    parts = [up]
    lay_b = up.standing(up.t_s[-1] + layover, aux_w)
    parts.append(lay_b)
    d = down.shifted(float(lay_b.t_s[-1]), lay_b.end_energy())
    parts.append(d)
    parts.append(d.standing(cycle, aux_w))
    cyc = concat(parts)
    times = _grid(p.headway_s, tt.time_step_s)
    trajs = [(f"{p.name}-{j + 1}", cyc.shifted(-j * p.headway_s), cycle)
             for j in range(n_trains)]
    return _fleet(p.name, trajs, times, periodic=True)


def _departures(study: Study, trips: dict) -> list[tuple[float, str, str]]:
    """(time, direction, period) of every departure of the day, in time order."""
    tt = study.timetable
    out = []
    for p in tt.periods:
        offset = trips[(p.name, "up")].duration_s + tt.turnaround_s
        t = p.start_s
        while t < p.end_s - 1e-9:
            out.append((t, "up", p.name))
            out.append((t + offset, "down", p.name))
            t += p.headway_s
    return sorted(out)


def _duties(study: Study, trips: dict) -> list[list[tuple[float, str, str]]]:
    """Each vehicle's departures (time, direction, period) over the day: at each terminal
    the most recently arrived ready train departs first (see :func:`_day_fleet`)."""
    tt = study.timetable
    waiting: dict[str, list[tuple[float, int]]] = {"up": [], "down": []}  # by departing dir
    duties: list[list[tuple[float, str, str]]] = []
    for t, direction, period in _departures(study, trips):
        queue = waiting[direction]
        ready = [q for q in queue if q[0] <= t + 1e-9]
        if ready:
            pick = max(ready)
            queue.remove(pick)
            v = pick[1]
        else:
            v = len(duties)
            duties.append([])
        duties[v].append((t, direction, period))
        arrive = t + trips[(period, direction)].duration_s
        waiting["down" if direction == "up" else "up"].append((arrive + tt.turnaround_s, v))
    return duties


def _spells(duty: list[tuple[float, str, str]], trips: dict, stable_after: float
            ) -> list[list[tuple[float, str, str]]]:
    """A vehicle's departures split into spells of service: a wait at a terminal longer
    than ``stable_after`` [s] after an arrival stables the vehicle and starts a new one."""
    spells: list[list[tuple[float, str, str]]] = []
    arrived = None
    for t, direction, period in duty:
        if arrived is None or t - arrived > stable_after:
            spells.append([])
        spells[-1].append((t, direction, period))
        arrived = t + trips[(period, direction)].duration_s
    return spells


def _stable_after(tt: Timetable) -> float:
    """Terminal wait beyond which a train is stabled [s]: turnaround + 2 x the longest
    headway (a study assumption, C)."""
    return tt.turnaround_s + 2 * max(p.headway_s for p in tt.periods)


def _day_shape(study: Study, trips: dict, duties: list[list[tuple[float, str, str]]]
               ) -> tuple[int, int]:
    """(time steps, columns) of the day's fleet: the grid from the first period's start to
    the last arrival, and one column per spell of service (:func:`_spells`, as
    :func:`_day_fleet` builds them)."""
    tt = study.timetable
    start = min(p.start_s for p in tt.periods)
    end = max(t + trips[(period, d)].duration_s for duty in duties for t, d, period in duty)
    columns = sum(len(_spells(duty, trips, _stable_after(tt))) for duty in duties)
    return max(1, math.ceil((max(end, start) - start) / tt.time_step_s)), columns


def _day_fleet(study: Study, trips: dict, duties: list[list[tuple[float, str, str]]]
               ) -> tuple[dict[str, Fleet], dict[str, int]]:
    """Vehicles assigned to the day's departures; the day's fleet.

    At each terminal the most recently arrived train that has completed its turnaround
    departs first (last in, first out); this needs the fewest vehicles, like any rule that
    uses a waiting train whenever there is one, and leaves the trains not needed after a peak
    idle, so that they can be withdrawn. A train that waits at a terminal longer than
    turnaround + 2 x the longest headway is stabled meanwhile: out of service, auxiliaries
    off (a study assumption, C). ``duties``: from :func:`_duties`.
    """
    tt, aux = study.timetable, study.train.auxiliary_power_w
    trajs = []
    for v, duty in enumerate(duties):
        spells = _spells(duty, trips, _stable_after(tt))
        for b, spell in enumerate(spells):
            parts: list[Trajectory] = []
            for t, direction, period in spell:
                if parts:
                    parts.append(parts[-1].standing(t, aux))
                e = parts[-1].end_energy() if parts else (0.0, 0.0, 0.0)
                parts.append(trips[(period, direction)].shifted(t, e))
            suffix = "" if len(spells) == 1 else f"/{b + 1}"
            trajs.append((f"train-{v + 1}{suffix}", concat(parts), None))
    start = min(p.start_s for p in tt.periods)
    end = max(float(tr.t_s[-1]) for _, tr, _ in trajs)
    n = max(1, math.ceil((end - start) / tt.time_step_s))
    times = start + tt.time_step_s * np.arange(n + 1)
    fleet = _fleet("day", trajs, times, periodic=False)
    # trains in service of a period: the count at its middle, away from the transitions
    # (trains of the previous period are still completing their trips after it ends)
    # and once the first trains of the period could have come round (after a round trip)
    in_service = {}
    for p in tt.periods:
        round_trip = (trips[(p.name, "up")].duration_s + trips[(p.name, "down")].duration_s
                      + 2 * tt.turnaround_s)
        t_count = min(max(0.5 * (p.start_s + p.end_s), p.start_s + round_trip),
                      p.end_s - tt.time_step_s)
        k = int(np.clip(np.searchsorted(fleet.t_s, t_count), 0, len(fleet.t_s) - 1))
        in_service[p.name] = int(fleet.in_service[k].sum())
    return {"day": fleet}, in_service


def run_fleet(study: Study) -> Fleet:
    """The paper's single train (Section IV, Fig. 3-4) as a fleet: the study's
    trapezoidal ``run:`` (eq. 17-19) from the line's first station towards the next, on
    the up track, sampled every ``run.time_step_s`` from t = 0 to standstill at t_s.

    Powers are the run's instantaneous values at the middle of each step (the step's
    average to second order; :func:`essize.regen.run_state`, the run's convention,
    auxiliaries included); position and speed are at the start of the step. ConfigError
    if the study has no run or line, or the run leaves the line."""
    from essize.regen import run_state

    problems = [Problem(key, MISSING, "needed to put the paper's single run on the network")
                for key in ("run", "line") if getattr(study, key) is None]
    if problems:
        raise ConfigError(problems)
    run, line = study.run, study.line
    dt = run.time_step_s
    t = np.arange(0.0, run.t_s_s, dt)
    start_km = line.stations[0].km
    at_start, mid = run_state(study, t), run_state(study, t + 0.5 * dt)
    end_km = start_km + float(run_state(study, np.array([run.t_s_s]))["x_m"][0]) / 1e3
    if end_km > line.last_km + 1e-6:
        raise ConfigError([Problem("run", f"{end_km - start_km:.4g} km",
                                   f"a run that ends on the line (it starts at "
                                   f"{line.stations[0].name}, km {start_km:g}, and the line "
                                   f"ends at km {line.last_km:g})")])
    one = np.ones((len(t), 1))
    mass_t = study.train.loaded_mass_kg(run.load_factor) / 1e3
    return Fleet(name="run", t_s=t, dt_s=dt, trains=["train"],
                 km=(start_km + at_start["x_m"] / 1e3)[:, None], v_mps=at_start["v_mps"][:, None],
                 mass_t=mass_t * one, direction=one.copy(),
                 p_mech_kw=mid["p_mech_w"][:, None] / 1e3,
                 p_elec_kw=mid["p_elec_w"][:, None] / 1e3,
                 p_friction_kw=mid["p_friction_w"][:, None] / 1e3, periodic=False)
