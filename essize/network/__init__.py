"""DC traction network: substations with rectifier diodes, conductors whose resistance
follows the trains, trains as constant-power loads and sources with on-board braking
resistors; the nonlinear nodal equations solved at every time step. The whole model, its
states and what its energy figures include: docs/network-model.md.

Circuit (paper Section IV, Fig. 4, generalised to a line and a fleet). Each track is one
loop conductor (positive plus return, ``supply.conductors``, Ohm/km) along the chainage;
both tracks are bonded at every bonded node: substation (its busbar; kept when out of
service only where ``bonds_tracks_when_out``), ESS and cross bond (``supply.cross_bonds_km``,
a track paralleling post). Nodes: one per bonded node (shared by both tracks) and one per
train (on its track). Between neighbouring nodes of a track the conductance is
1 / (r |dx|) (|dx| floored at ``MIN_SPACING_M``).

Devices (current injected into the network, A; each law in :mod:`~essize.network.laws`):

- substation s: an ideal source U_0 behind R_s with a diode, I = max((U_0 - V) / R_s, 0),
  U_0 and R_s from the substation's data (:func:`substation_source`); reversible: below
  that, an inverter returns power to the AC side above U_on, I = -min((V - U_on) / R_d,
  P_inv / V). At the AC side a rectifier draws V I + I^2 R_loss (R_loss the dissipative
  part of R_s) and an inverter returns its DC power times its efficiency.
- train drawing P > 0: constant power I = -P / V down to the full-power voltage U_full
  (EN 50163 U_min1); below it traction is curtailed: the current falls linearly from
  P / U_full at U_full to zero at U_zero, so that every demand has a solution (the rule of
  a train's line-voltage current limitation, EN 50388 sec. 12 in spirit; U_zero is a
  modelling choice, ``supply.zero_power_voltage_v``, default 0.8 U_full).
- train regenerating P < 0: I = |P| / V while V <= U_max (the highest voltage at which it
  may regenerate, EN 50163); above, the braking chopper regulates the voltage at U_max and
  its resistor burns the rest (paper Table I: R_ch switched in above V_ref), modelled as
  I = max(|P| / V - G_ch (V - U_max), 0) with a stiff G_ch = ``CHOPPER_S``, so the voltage
  stays within I_burnt / G_ch of U_max (0.5 V at 5 kA). The resistor burns at most the
  train's own regenerated power (reached at V*, :func:`chopper_voltage`): voltage above
  U_max that comes from the substations or other trains is not dissipated by trains.
- wayside ESS: a converter charging above one threshold and discharging below another,
  within its power rating and its state-of-charge window.

Solver: Newton-Raphson on F(V) = G V - I(V) = 0, each law evaluated in the state its
current voltage gives (diode conducting or blocked, converter on or off, traction curtailed,
chopper on). A diode's or converter's corner at its threshold is rounded by a parabola over
+/- ``KINK_V`` = 0.5 V: the law stays continuous with a continuous slope, which keeps the
iteration from cycling across the corner; the diode never conducts backwards, and within
0.5 V of U_0 it passes at most 0.5 V / (4 R_s) (a few amperes). The choppers' limit is
applied in a second pass; steps where no current can flow are set to the level the line
floats at. Converged when a step's largest voltage update is below ``tol_v``; otherwise
:class:`~essize.errors.ConvergenceError` names the first failing step. Two paths, the
same iteration and the same laws, chosen by :class:`Solver` (passed in, never a global):
compiled per step (numba) or batched over steps in NumPy (the reference).

The package, one idea a file:

- :mod:`~essize.network.model`: the network in SI units (:class:`NetworkModel`,
  :class:`EssModel`, the substations' sources from their data);
- :mod:`~essize.network.laws`: every device law (and the conductor's), written once for
  both paths;
- :mod:`~essize.network.jit`: compiled or not (numba), chosen once per process;
- :mod:`~essize.network.linsolve`: the structured linear solves (Thomas algorithm and
  Schur complement along the conductor chains), batched and per step, and the dense
  baseline;
- :mod:`~essize.network.newton`: the batched NumPy Newton iteration (the reference);
- :mod:`~essize.network.kernel`: the Newton iteration compiled per step;
- :mod:`~essize.network.stacks`: a stack of independent steps by either path (warm
  starts, trains in service);
- :mod:`~essize.network.storage`: the state of charge (availability by stored energy, the
  stacks with storage, :class:`StepCache`, the walk and its cyclic start);
- :mod:`~essize.network.solver`: :func:`solve` and :class:`Solver`;
- :mod:`~essize.network.result`: :class:`NetworkResult` and its energy balances;
- :mod:`~essize.network.fleet`: a fleet on the network (:func:`simulate_fleet`,
  :class:`NetworkRun`).
"""

from essize.network.fleet import NetworkRun, simulate_fleet
from essize.network.laws import CHOPPER_S, KINK_V, chopper_voltage
from essize.network.model import (
    IDLE_TRACK,
    MIN_SPACING_M,
    EssModel,
    NetworkModel,
    rated_source,
    rectifier_source,
    substation_source,
)
from essize.network.result import BALANCE_KEYS, NetworkResult, close_balance
from essize.network.solver import Solver, shared_steps, solve
from essize.network.storage import StepCache

__all__ = [
    "BALANCE_KEYS",
    "CHOPPER_S",
    "IDLE_TRACK",
    "KINK_V",
    "MIN_SPACING_M",
    "EssModel",
    "NetworkModel",
    "NetworkResult",
    "NetworkRun",
    "Solver",
    "StepCache",
    "chopper_voltage",
    "close_balance",
    "rated_source",
    "rectifier_source",
    "shared_steps",
    "simulate_fleet",
    "solve",
    "substation_source",
]
