"""The ``limits`` block: what a study may allocate, and how large a YAML file may be.

Each limit is a count checked before anything of that size is allocated
(:mod:`essize.config.allocation` for the study's own figures, :mod:`essize.config.reading` for
the YAML ones); a study beyond one is refused with the key that drives it and the figure.
The defaults let a study up to about ten times the bundled example metro's service day run
within a few GB; raise one on purpose with ``--set limits.KEY=N`` (or in the file). The
YAML limits apply while a file is read, so only ``--set`` (or
:func:`essize.config.reading.yaml_limits` in Python) can raise them for the file itself;
set in the file they are checked like the others but cannot raise the limits the file was
read under.
"""

from __future__ import annotations

from typing import Annotated

from pydantic import BeforeValidator, Field

from essize.config.base import StrictModel
from essize.config.reading import MAX_FILE_BYTES, MAX_INT_DIGITS, MAX_YAML_DEPTH, MAX_YAML_NODES


def _whole(value: object) -> object:
    """A count written as a float (``2e9``) is that count, if it is a whole number."""
    if isinstance(value, float) and value.is_integer():
        return int(value)
    return value


Count = Annotated[int, BeforeValidator(_whole), Field(ge=1)]


class Limits(StrictModel):
    """Allocation budget of a study (docs/cli.md, "Limits"; defaults sized in data/README.md)."""

    max_stations: Count = Field(1_000, description="stations on the line [-]")
    max_periods: Count = Field(500, description="service periods of the timetable [-]")
    max_positions: Count = Field(
        5_000_000, description="positions of the driving grid: runs x positions per run [-]")
    max_positions_per_run: Count = Field(
        100_000, description="positions of one run on the driving grid [-]")
    max_time_steps: Count = Field(
        2_000_000, description="time steps of one period's fleet or of the single run [-]")
    max_trains: Count = Field(1_000, description="trains in service in one period [-]")
    max_cells: Count = Field(
        1_000_000_000, description="time steps x trains x network nodes of one period [-]")
    max_yaml_depth: Count = Field(MAX_YAML_DEPTH, description="YAML nesting levels [-]")
    max_yaml_nodes: Count = Field(
        MAX_YAML_NODES, description="YAML nodes, aliases expanded [-]")
    max_int_digits: Count = Field(MAX_INT_DIGITS, description="digits of a YAML integer [-]")
    max_file_bytes: Count = Field(MAX_FILE_BYTES, description="size of a YAML file [bytes]")


YAML_LIMIT_KEYS = ("max_yaml_depth", "max_yaml_nodes", "max_int_digits", "max_file_bytes")


DEFAULT_LIMITS = Limits()
