"""Reports: what a person reads, one idea a file.

- :mod:`essize.report.decision`: the decision in plain words and the tables for people
  (alternatives, the plan's devices and thresholds, verification, periods, energy balance);
- :mod:`essize.report.terminal`: the commands' terminal tables (rich) and CSV files;
- :mod:`essize.report.document`: the report folder of ``essize run`` (report.html, report.md,
  summary.json, manifest.json, the resolved study), written atomically.

The library computes (:mod:`essize.results` holds the figures); these modules only format
and write. Import what you need from the module that holds it (this package imports nothing, so
that ``essize profile`` loads no sizing and no plots).
"""
