"""Sizing of wayside ESS and reversible substation inverters: a package, one idea a file.

- :mod:`essize.sizing.program`: the convex program of one site (CVXPY + Clarabel), written
  out in its docstring;
- :mod:`essize.sizing.economics`: capital recovery, discounted replacement, cost data;
- :mod:`essize.sizing.coupling`: the network in the sizing loop (the plan the program picks
  is the plan the network confirms);
- :mod:`essize.sizing.joint`: the sites' programs joined by the substations' metered peaks
  (a demand charge with the network in the loop);
- :mod:`essize.sizing.verification`: a plan in the network beside its prediction;
- :mod:`essize.sizing.study`: the alternatives of a study, compared (:func:`size`).

The names below are the package's API (and what earlier code imported from the module).
"""

from essize.sizing.economics import (
    N_PLANES,
    RATE_ZERO,
    REPLACEMENT_FRACTIONS,
    Economics,
    crf,
    replacement_planes,
)
from essize.sizing.program import (
    _PROGRAMS,
    DEFAULT_SOLVER,
    OK_STATUSES,
    PROGRAM_CACHE_SIZE,
    RETRY_OPTIONS,
    ZERO_KW,
    ZERO_KWH,
    Bounds,
    SiteData,
    SiteProgram,
    SiteSolution,
    _nothing,
    _program,
    profile_windows,
)
from essize.sizing.study import (
    BEST_TIE_EUR,
    AlternativeResult,
    SizingResult,
    _sites,
    size,
)
from essize.sizing.verification import controller_thresholds, supply_energy, verify_sizing

__all__ = [
    "BEST_TIE_EUR", "DEFAULT_SOLVER", "N_PLANES", "OK_STATUSES", "PROGRAM_CACHE_SIZE",
    "RATE_ZERO", "REPLACEMENT_FRACTIONS", "RETRY_OPTIONS", "ZERO_KW", "ZERO_KWH",
    "_PROGRAMS", "AlternativeResult", "Bounds", "Economics", "SiteData", "SiteProgram",
    "SiteSolution", "SizingResult", "_nothing", "_program", "_sites", "controller_thresholds",
    "crf", "profile_windows", "replacement_planes", "size", "supply_energy",
    "verify_sizing",
]
