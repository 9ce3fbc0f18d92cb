"""The house style of the plots and their small shared helpers.

Every plot of an ``essize run`` report comes as a ``*_figure`` function that returns the
matplotlib Figure (for notebooks and tests) and a ``plot_*`` function that writes it with
:func:`save_figure`. Every figure has a title, axis labels with units and a legend where it
shows several series; constrained layout keeps the labels inside, and PNGs are written with
``bbox_inches="tight"`` as well. :data:`WIDTH_IN` at :data:`DPI`: about 1100 px wide.

The non-interactive Agg backend is chosen here, before pyplot is imported (and in the
package's ``__init__``, which runs before any of its modules).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

DPI = 100
WIDTH_IN = 11.0
SCENARIO_STYLES = ("-", "--", ":", "-.")   # the load scenarios' line styles, in turn


def unit_label(key: str) -> str:
    """A result key as an axis label, words then the unit in brackets
    (``burnt_mwh_per_year`` -> ``burnt [MWh/yr]``; ``[-]`` for a key without a unit)."""
    from essize import fmt

    suffix = fmt.unit_suffix(key)       # the units of essize.fmt, one table for all outputs
    if suffix is None:
        return f"{key.replace('_', ' ')} [-]"
    return f"{key[:-len(suffix)].replace('_', ' ')} [{fmt.UNITS[suffix].text}]"


def save_figure(fig, path: Path, dpi: int = DPI) -> Path:
    """Write a figure as PNG (whatever sticks out of the canvas included) and free it."""
    fig.savefig(path, dpi=dpi, bbox_inches="tight", pad_inches=0.1)
    plt.close(fig)
    return Path(path)


def wrap(name: object, width: int = 14) -> str:
    """A long name on several lines (site names under a crowded axis)."""
    import textwrap

    return "\n".join(textwrap.wrap(str(name), width)) or str(name)


def category_ticks(ax, labels: list[str]) -> None:
    """Category labels on the x axis, slanted when they are many or long."""
    import numpy as np

    crowded = len(labels) > 6 or max((len(s) for s in labels), default=0) > 12
    ax.set_xticks(np.arange(len(labels)), [wrap(s, 18) for s in labels],
                  rotation=30 if crowded else 0, ha="right" if crowded else "center")


def thousands(ax, axis: str = "y") -> None:
    """Thousands separators on an axis (no exponent notation)."""
    from matplotlib.ticker import FuncFormatter

    fmt = FuncFormatter(lambda v, _pos: f"{v:,.0f}" if abs(v) >= 10 else f"{v:,.3g}")
    (ax.yaxis if axis == "y" else ax.xaxis).set_major_formatter(fmt)


NOISE = 1e-6   # relative to the largest value shown: below it a value is shown as 0


def amount(v: float, scale: float = 1.0) -> str:
    """A value for a bar label: thousands separators, two significant digits below 10, and
    0 for numerical noise (below :data:`NOISE` x ``scale`` or 0.005)."""
    if abs(v) < max(NOISE * abs(scale), 0.005):
        return "0"
    return f"{v:,.0f}" if abs(v) >= 10 else f"{v:.2g}"


def study_name(result) -> str:
    """The study's name for a title ("study" when it has none)."""
    return result.study.name or "study"
