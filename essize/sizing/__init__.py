"""Sizing of wayside ESS and reversible substation inverters: a package, one idea a file.

- :mod:`essize.sizing.economics`: capital recovery, discounted replacement, cost data;
- :mod:`essize.sizing.windows`: a site's data for its program (the profiles' windows,
  netted and compressed; the metering intervals);
- :mod:`essize.sizing.program`: the convex program of one site (CVXPY + Clarabel), one
  function per family of constraints, written out in its docstring;
- :mod:`essize.sizing.solution`: one site's optimum, and the solution that invests nothing;
- :mod:`essize.sizing.screen`: the small program that proves where no ESS pays;
- :mod:`essize.sizing.program_cache`: the compiled programs a process keeps, and the jobs that
  solve them;
- :mod:`essize.sizing.joint`: the sites' programs joined by the substations' metered peaks
  (a demand charge with the network in the loop);
- :mod:`essize.sizing.alternative`: one alternative's plan and its totals;
- :mod:`essize.sizing.thresholds`: the controllers' voltage thresholds (the defaults, their
  moves);
- :mod:`essize.sizing.probe`: the network linearised around a plan (a probe simulated, each
  step's values);
- :mod:`essize.sizing.trials`: a plan tried in the network (its simulation, the loop's log);
- :mod:`essize.sizing.coupling`: the network in the sizing loop (the plan the program picks
  is the plan the network confirms);
- :mod:`essize.sizing.search`: the local search around the network-consistent plan;
- :mod:`essize.sizing.verification`: a plan in the network beside its prediction;
- :mod:`essize.sizing.study`: the alternatives of a study, compared (:func:`size`).

The names below are the package's API. They are loaded on first use (PEP 562's module
``__getattr__``), so importing one submodule imports only what it needs: the plans
(:mod:`essize.plans`) take the economics and the controller thresholds from here while
the verification and the coupling loop evaluate plans, and a command that sizes nothing
imports no CVXPY.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from essize.sizing.alternative import AlternativeResult
    from essize.sizing.economics import (
        N_PLANES,
        RATE_ZERO,
        REPLACEMENT_FRACTIONS,
        Economics,
        crf,
        replacement_planes,
    )
    from essize.sizing.program import (
        DEFAULT_SOLVER,
        OK_STATUSES,
        RETRY_OPTIONS,
        Bounds,
        SiteProgram,
    )
    from essize.sizing.program_cache import PROGRAM_CACHE_SIZE, ProgramCache, current_programs
    from essize.sizing.solution import ZERO_KW, ZERO_KWH, SiteSolution, no_investment
    from essize.sizing.study import BEST_TIE_EUR, SizingResult, size, sizing_sites
    from essize.sizing.thresholds import controller_thresholds
    from essize.sizing.verification import supply_energy, verify_sizing
    from essize.sizing.windows import SiteData, profile_windows

# each public name -> the submodule that defines it
_HOME = {
    **dict.fromkeys(("N_PLANES", "RATE_ZERO", "REPLACEMENT_FRACTIONS", "Economics", "crf",
                     "replacement_planes"), "economics"),
    **dict.fromkeys(("DEFAULT_SOLVER", "OK_STATUSES", "RETRY_OPTIONS", "Bounds",
                     "SiteProgram"), "program"),
    **dict.fromkeys(("ZERO_KW", "ZERO_KWH", "SiteSolution", "no_investment"), "solution"),
    **dict.fromkeys(("SiteData", "profile_windows"), "windows"),
    **dict.fromkeys(("PROGRAM_CACHE_SIZE", "ProgramCache", "current_programs"),
                   "program_cache"),
    "AlternativeResult": "alternative",
    "controller_thresholds": "thresholds",
    **dict.fromkeys(("supply_energy", "verify_sizing"), "verification"),
    **dict.fromkeys(("BEST_TIE_EUR", "SizingResult", "size", "sizing_sites"), "study"),
}
_SUBMODULES = ("alternative", "coupling", "economics", "joint", "probe", "program", "program_cache",
               "screen", "search", "solution", "study", "thresholds", "trials",
               "verification", "windows")

__all__ = [
    "BEST_TIE_EUR", "DEFAULT_SOLVER", "N_PLANES", "OK_STATUSES", "PROGRAM_CACHE_SIZE",
    "RATE_ZERO", "REPLACEMENT_FRACTIONS", "RETRY_OPTIONS", "ZERO_KW", "ZERO_KWH",
    "AlternativeResult", "Bounds", "Economics", "ProgramCache", "SiteData", "SiteProgram",
    "SiteSolution", "SizingResult", "controller_thresholds", "crf", "current_programs",
    "no_investment",
    "profile_windows", "replacement_planes", "size", "sizing_sites", "supply_energy",
    "verify_sizing",
]


def __getattr__(name: str) -> Any:
    """A public name from its submodule (imported on first use), or a submodule."""
    if name in _HOME:
        return getattr(importlib.import_module(f"{__name__}.{_HOME[name]}"), name)
    if name in _SUBMODULES:
        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__, *_SUBMODULES})
