"""essize: sizing wayside energy storage and reversible substations for DC rail.

The library in the order of its stages, one idea a module (each formula cites its
equation or source in its docstring, with units):

- ``config``: YAML studies to validated, frozen models, a module per block
  (``config.train``, ``config.line``, ``config.supply``, ``config.sizing``, ...), the
  cross-key checks (``config.checks``) and the allocation budget (``config.allocation``);
  it depends on no physics.
- ``dynamics`` (paper eq. 1-16: resistance, gradient, tractive power), ``effort`` (effort
  tables F(v)), ``regen`` (eq. 17-25: phase energies), ``paper`` (the paper reproduced).
- ``line``, ``driving``, ``timetable``: geometry, minimum-time runs, trips and fleets.
- ``network``: the DC traction network, a package: ``network.model`` (the circuit built
  from a study), ``network.laws`` (every device law, once), ``network.newton`` and
  ``network.kernel`` (the Newton iteration, batched NumPy and compiled per step),
  ``network.linsolve`` (the structured linear solve), ``network.storage`` (state of
  charge), ``network.solver`` (``solve``, ``Solver``), ``network.fleet``
  (``simulate_fleet``) and ``network.result`` (energy balances).
- ``profiles``: per-site surplus and demand of every scenario and period; ``results``:
  their figures over a year (``ProfileResult.annual``), computed once and read by all.
- ``sizing``: the convex programs (``sizing.program``, by constraint family), the
  economics, the network in the loop (``sizing.coupling``, ``sizing.probe``,
  ``sizing.search``), the verification and the study's alternatives (``sizing.study``);
  ``plans``: any plan in the network.
- ``pipeline`` (the stages in order), ``sweep``, ``compare``, ``sensitivity``.
- ``report`` (the decision in words, terminal tables, the run folder) and ``plots``.
- ``cli``: typer only. Around them: ``errors``, ``fmt`` (numbers for people),
  ``outputs`` (atomic writes), ``progress``, ``workers`` (the local cores), ``session``
  (what a process remembers between calls), ``disk_cache`` (timetables on disk),
  ``stage_checks`` (``essize validate`` beyond the keys), ``init_study``,
  ``blas_threads``.
"""

__version__ = "0.1.0"
