"""The compiled site programs a process keeps, and the jobs that solve them.

Building a site's program (:class:`essize.sizing.program.SiteProgram`) and compiling it
costs more than solving it; its data, prices, costs and bounds are parameters, so another
alternative, a sweep over the economics or the coupling loop's next probe only sets them
and solves the compiled program again (CVXPY's DPP). A :class:`ProgramCache` holds them:

- ``compiled``: the nearest-site programs, by the profiles they were built from and their
  structure (:meth:`ProgramCache.program`);
- ``loaded_programs``: the inverter programs with the network's values, by site and
  capacity, into which each probe's data are loaded (:meth:`ProgramCache.loaded`).

The cache the jobs :func:`solve_cached` and :func:`solve_site` use, unless given another,
is held on the current session (:func:`current_programs`: one entry of
``essize.session.current().programs``), the only state the sizing keeps between calls. A
test or a notebook that wants programs built afresh clears it
(``current_programs().clear()``, or the whole session), runs in a session of its own
(``with essize.session.use(Session()):``) or passes a fresh ``ProgramCache()``. The sites'
programs are solved on the local cores (:mod:`essize.workers`), one job per site, so each
worker process fills its own session's cache.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence

from essize import session
from essize.config import Technology
from essize.session import LruCache
from essize.sizing.economics import Economics
from essize.sizing.program import Bounds, SiteProgram
from essize.sizing.screen import screened
from essize.sizing.solution import SiteSolution
from essize.sizing.windows import DEMAND_INTERVAL_S, SiteData

PROGRAM_CACHE_SIZE = 256  # nearest-site programs kept at most
LOADED_CACHE_SIZE = 64    # loaded inverter programs kept at most
CAPACITY_STEPS = 4        # a new loaded program's capacity: 2^(k / this) steps [-]
CAPACITY_SLACK = 1.5      # a loaded program serves data of at least 1 / this of it [-]


class ProgramCache:
    """Compiled site programs, reused while what they were built from is the same (the
    module docstring); the least recently used go first beyond ``PROGRAM_CACHE_SIZE`` and
    ``LOADED_CACHE_SIZE``."""

    def __init__(self) -> None:
        self.compiled: LruCache[tuple, SiteProgram] = LruCache(PROGRAM_CACHE_SIZE)
        self.loaded_programs: LruCache[tuple, SiteProgram] = LruCache(LOADED_CACHE_SIZE)

    def clear(self) -> None:
        """Forget every program."""
        self.compiled.clear()
        self.loaded_programs.clear()

    def __len__(self) -> int:
        return len(self.compiled) + len(self.loaded_programs)

    def program(self, key: tuple, alt: str, own: tuple[str, ...], data: SiteData,
                techs: tuple[Technology, ...], demand_charge: bool,
                interval_s: float = DEMAND_INTERVAL_S,
                devices: tuple[bool, bool] = (True, True)) -> SiteProgram:
        """The compiled program of a site, reused while the profiles (``key``) and the
        structure (the alternative's sites, the number of technologies, a demand charge or
        not and its metering interval) are the same: a sweep over prices, costs or
        technology data only sets its parameters."""
        cache_key = (key, alt, own, data.site, len(techs), demand_charge,
                     interval_s if demand_charge else None, devices)
        program = self.compiled.get(cache_key)
        if program is None:
            program = SiteProgram(data, techs, demand_charge, interval_s, devices)
            self.compiled.put(cache_key, program)
        else:
            program.techs = techs
        return program

    def loaded(self, data: SiteData, techs: tuple[Technology, ...], demand_charge: bool
               ) -> SiteProgram:
        """An inverter's program with the network's values, its data loaded
        (:meth:`SiteProgram.load`): the site's program of the least capacity that holds
        the data's surplus steps and at most ``CAPACITY_SLACK`` times them, or a new one of
        2^(k / CAPACITY_STEPS) steps. The coupling loop's probes give a site new data at
        every step with about as many steps, so its program is built once and then only
        its parameters are set (CVXPY's compiled form reused, DPP)."""
        n = max(int((data.surplus_kw > 0).sum()), 1)
        fits = [(p.capacity, k) for k, p in self.loaded_programs.items()
                if k[:3] == (data.site, len(techs), demand_charge)
                and n <= p.capacity <= CAPACITY_SLACK * n]
        if fits:
            program = self.loaded_programs.get(min(fits)[1])
            program.techs = techs
            program.load(data)
            return program
        capacity = math.ceil(2.0 ** (math.ceil(CAPACITY_STEPS * math.log2(n) - 1e-9)
                                     / CAPACITY_STEPS))
        program = SiteProgram(data, techs, demand_charge, devices=(False, True),
                              capacity=capacity)
        self.loaded_programs.put((data.site, len(techs), demand_charge, capacity), program)
        return program


def current_programs() -> ProgramCache:
    """The programs of the current session (:func:`essize.session.current`), kept in its
    ``programs`` under this module's name: made empty on first use."""
    kept = session.current().programs
    cache = kept.get(__name__)
    if cache is None:
        cache = ProgramCache()
        kept.put(__name__, cache)
    return cache


def solve_site(data: SiteData, techs: tuple[Technology, ...], demand_charge: bool,
               econ: Economics, allow_ess: bool, allow_inv: bool, solver: str, label: str,
               bounds: Sequence[Bounds | None], cache: ProgramCache | None = None
               ) -> list[SiteSolution]:
    """One site's program built (an inverter's with the network's values: from ``cache``,
    default :func:`current_programs`) and solved once per entry of ``bounds`` (a job for the local
    cores, :func:`essize.workers.map_runs`: its arguments and results pickle)."""
    if (allow_ess, allow_inv) == (False, True) and data.absorb_factor is not None:
        cache = current_programs() if cache is None else cache
        program = cache.loaded(data, techs, demand_charge)
    else:
        program = SiteProgram(data, techs, demand_charge, devices=(allow_ess, allow_inv))
    return [program.solve(econ, allow_ess, allow_inv, solver, label, b) for b in bounds]


def solve_cached(data: SiteData, key: tuple, alt: str, own: tuple[str, ...],
                 techs: tuple[Technology, ...], demand_charge: bool, econ: Economics,
                 allow_ess: bool, allow_inv: bool, solver: str, label: str,
                 interval_s: float = DEMAND_INTERVAL_S, cache: ProgramCache | None = None
                 ) -> tuple[SiteSolution, float]:
    """One site's program from ``cache`` (default :func:`current_programs`,
    :meth:`ProgramCache.program`) solved for one alternative, and the time its building
    took [s] (a job for the local cores). An ESS alone in the nearest-site picture is
    screened first (:func:`essize.sizing.screen.screened`): where no ESS pays, no program
    is built."""
    t0 = time.perf_counter()
    if allow_ess and not allow_inv and data.absorb_factor is None:
        nothing = screened(data, techs, demand_charge, econ, solver, label, interval_s)
        if nothing is not None:       # no ESS pays here: the program need not be built
            return nothing, 0.0
    cache = current_programs() if cache is None else cache
    program = cache.program(key, alt, own, data, techs, demand_charge, interval_s,
                            (allow_ess, allow_inv))
    build_s = time.perf_counter() - t0
    return program.solve(econ, allow_ess, allow_inv, solver, label), build_s
