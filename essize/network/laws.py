"""The laws of the network's devices and conductors, each written once.

Every function here is elementwise: the batched NumPy iteration
(:mod:`essize.network.newton`) calls it on arrays (steps x nodes, broadcast against the
devices' parameters), the compiled kernel (:mod:`essize.network.kernel`) calls the same
function, compiled, on the scalars of one node (:func:`essize.network.jit.law`; branches by
:func:`~essize.network.jit.select`). The iterations around them (which slope is kept, the
trust region, the corner stops) are in those modules; the formulas are here.

Signs and units (SI): a current is what a device injects into the network [A] (> 0 a
substation feeding the line, < 0 a train drawing), a slope is dI/dV [S], a power drawn from
the line is > 0 [W] (an ESS charging, a train's traction), energies in J, voltages in V.
The model, its states and its sources: docs/network-model.md ("Devices and their laws").
"""

from __future__ import annotations

import numpy as np

from essize.network.jit import law, select

KINK_V = 0.5          # half-width of the rounded corner of diode and converter laws [V]
CHOPPER_S = 1e4       # droop of a braking chopper regulating at U_max [S] (0.1 mOhm)


@law
def soft_relu(x, width):
    """max(x, 0) with its corner rounded over [-w, w] by a parabola (C1): the value
    (x + w)^2 / (4 w) and the slope (x + w) / (2 w) inside, x and 1 above, 0 and 0 below
    (x and w in the unit of the argument, here V). The rounding keeps the Newton iteration
    from cycling across the corner (docs/network-model.md, "Substation")."""
    inside = np.abs(x) < width
    value = select(x >= width, x, select(inside, (x + width) ** 2 / (4 * width), 0.0))
    slope = select(x >= width, 1.0, select(inside, (x + width) / (2 * width), 0.0))
    return value, slope


@law
def diode(v, u0_v, r_ohm):
    """A substation's rectifier: an ideal source U_0 [V] behind R_s [Ohm] with a diode,
    I = max((U_0 - V) / R_s, 0) [A], its corner rounded over +/- ``KINK_V`` (it never
    conducts backwards; within 0.5 V of U_0 it passes at most 0.5 V / (4 R_s)), and the
    slope dI/dV [S] (paper Section IV, Fig. 4; docs/network-model.md, "Substation")."""
    ramp, d_ramp = soft_relu(u0_v - v, KINK_V)
    return ramp / r_ohm, -d_ramp / r_ohm


@law
def threshold_converter(v, on_v, droop_ohm, cap_w, sign):
    """A converter that conducts beyond a voltage threshold V_on [V] with a droop R_d
    [Ohm] and a power cap P_cap [W]: I = sign min(relu(sign (V_on - V)) / R_d, P_cap / V)
    [A], flowing in when ``sign`` = +1 (an ESS discharging below V_on) or out when -1 (an
    inverter returning power, an ESS charging, above V_on); its corner rounded over +/-
    ``KINK_V``. The slope for the iteration matrix [S]: -relu' / R_d on the droop, and
    -P_cap / V^2 on the cap (a positive conductance where the exact slope is negative:
    :func:`capped_sink`). Reversible substations and ESS, docs/network-model.md."""
    ramp, d_ramp = soft_relu(sign * (on_v - v), KINK_V)
    i_lin = ramp / droop_ohm
    vs = np.maximum(v, 1.0)
    i_cap = cap_w / vs
    current = sign * np.minimum(i_lin, i_cap)
    slope = select(i_lin > i_cap, -cap_w / vs**2, -d_ramp / droop_ohm)
    return current, slope


@law
def capped_sink(v, on_v, droop_ohm, cap_w):
    """P_cap / V^2 [S] where a converter that takes power above its threshold (an
    inverter, a charging ESS: :func:`threshold_converter` with ``sign`` = -1) is at its
    power cap, else 0: the magnitude of its exact slope there, dI/dV = P_cap / V^2 (a
    constant-power sink, I = -P_cap / V) (docs/network-model.md, "States and solver")."""
    ramp, _ = soft_relu(v - on_v, KINK_V)
    vs = np.maximum(v, 1.0)
    return select(ramp / droop_ohm > cap_w / vs, cap_w / vs**2, 0.0)


@law
def ess_current(v, cap_c_w, cap_d_w, v_ch, v_dis, droop_ohm):
    """A wayside ESS's current [A] at voltage ``v`` [V]: its charging converter above
    V_ch and its discharging converter below V_dis (:func:`threshold_converter`), with
    the charge and discharge caps [W] its state of charge allows."""
    return (threshold_converter(v, v_ch, droop_ohm, cap_c_w, -1.0)[0]
            + threshold_converter(v, v_dis, droop_ohm, cap_d_w, 1.0)[0])


@law
def constant_power_slope(v, p_w):
    """P / V^2 [S]: the magnitude of a constant-power load's exact slope, dI/dV of
    I = -P / V (V floored at 1 V)."""
    return p_w / np.maximum(v, 1.0) ** 2


@law
def traction(v, p_w, u_full_v, u_zero_v):
    """A train drawing P > 0 [W]: constant power, I = -P / V [A], down to the full-power
    voltage U_full (EN 50163 U_min1); below it traction is curtailed, the current falling
    linearly from P / U_full at U_full to zero at U_zero, I = -(P / U_full) clip((V -
    U_zero) / (U_full - U_zero), 0, 1), so that every demand has a solution (a train's
    line-voltage current limitation, EN 50388 sec. 12 in spirit). The slope [S]: at full
    power the admittance -P / V^2 (positive conductance: the exact slope
    :func:`constant_power_slope` is negative), curtailed the ramp's exact slope."""
    vs = np.maximum(v, 1.0)
    span = u_full_v - u_zero_v
    i_lim = p_w / u_full_v
    frac = np.minimum(np.maximum((v - u_zero_v) / span, 0.0), 1.0)
    full = v >= u_full_v
    current = select(full, -p_w / vs, -i_lim * frac)
    slope = select(full, -(p_w / vs**2), select(v > u_zero_v, -i_lim / span, 0.0))
    return current, slope


@law
def chopper_current(v, p_w, u_max_v):
    """The current [A] of a train regenerating |P| = -P [W] above U_max with its braking
    chopper on: I = |P| / V - G_ch (V - U_max), G_ch = ``CHOPPER_S`` (paper Table I: the
    resistor R_ch switched in above V_ref, as a stiff droop)."""
    return -p_w / np.maximum(v, 1.0) - CHOPPER_S * (v - u_max_v)


@law
def regeneration(v, p_w, u_max_v, clip):
    """A train regenerating P < 0 [W] (P = 0: idle): I = |P| / V [A] while V <= U_max (the
    highest voltage at which it may regenerate, EN 50163); above, the braking chopper
    regulates the voltage at U_max and its resistor burns the rest
    (:func:`chopper_current`). With ``clip``, the chopper's limit: it burns at most the
    train's own regenerated power, I >= 0 (reached at V*, :func:`chopper_voltage`);
    without, its law unlimited (the solver's first pass). The slope [S]: -|P| / V^2, and
    -G_ch more with the chopper on; 0 where it burns all."""
    vs = np.maximum(v, 1.0)
    i_chop = chopper_current(v, p_w, u_max_v)
    chop = (p_w < 0) & (v > u_max_v)
    silent = chop & (i_chop <= 0.0) & clip
    current = select(silent, 0.0, select(chop, i_chop, -p_w / vs))
    slope = select(silent, 0.0, select(chop, p_w / vs**2 - CHOPPER_S, p_w / vs**2))
    return current, slope


@law
def train(v, p_w, u_full_v, u_zero_v, u_max_v, clip):
    """A train's current [A] and slope [S]: :func:`traction` where it draws (P > 0),
    :func:`regeneration` otherwise."""
    i_load, d_load = traction(v, p_w, u_full_v, u_zero_v)
    i_regen, d_regen = regeneration(v, p_w, u_max_v, clip)
    load = p_w > 0
    return select(load, i_load, i_regen), select(load, d_load, d_regen)


@law
def chopper_draws_from_line(v, p_w, u_max_v):
    """Whether a braking train's chopper, its law unlimited, burns more than the train
    regenerates (its current :func:`chopper_current` below zero): it takes energy from the
    line (held above its V* by a substation or another braking train)."""
    return (p_w < 0) & (v > u_max_v) & (chopper_current(v, p_w, u_max_v) < 0.0)


@law
def chopper_voltage(u_max_v, p_regen_w):
    """The voltage V* [V] at which a braking chopper (droop ``CHOPPER_S`` above U_max)
    burns all of a regenerated power |P| [W]: |P| / V = G_ch (V - U_max), so
    V* = (U_max + sqrt(U_max^2 + 4 |P| / G_ch)) / 2 (U_max where nothing is regenerated).
    """
    return 0.5 * (u_max_v + np.sqrt(u_max_v**2 + 4.0 * p_regen_w / CHOPPER_S))


@law
def drawn_power(v, i):
    """The power a device draws from the line, P = -I V [W] (I injected [A], V [V]): a
    train's traction (> 0) or regeneration (< 0), an ESS charging (> 0)."""
    return -i * v


@law
def train_powers(v, i, p_w):
    """A train's exchange with the line P_train = -I V (drawn > 0) [W], and against its
    demand P [W]: burnt on board max(P_train - P, 0) where it brakes (P < 0), traction
    curtailed max(P - P_train, 0) where it draws (P > 0)."""
    p_train = drawn_power(v, i)
    resistor = np.maximum(select(p_w < 0, p_train - p_w, 0.0), 0.0)
    curtailed = np.maximum(select(p_w > 0, p_w - p_train, 0.0), 0.0)
    return p_train, resistor, curtailed


@law
def substation_ac_power(v, i, u0_v, r_ohm, r_loss_ohm, eta):
    """A substation's power at its AC side [W] (> 0 drawn from the grid): the rectifier's
    part of the current I_rect (:func:`diode`) draws V I_rect + I_rect^2 R_loss (R_loss
    [Ohm] the dissipative part of R_s), an inverter's part I - I_rect returns its DC power
    times its efficiency eta (docs/network-model.md, "Energy: what the figures include")."""
    i_rect = diode(v, u0_v, r_ohm)[0]
    return v * i_rect + i_rect**2 * r_loss_ohm + eta * v * (i - i_rect)


@law
def section_conductance(dx_m, r_ohm_per_m, min_m):
    """A conductor section's conductance G = 1 / (r |dx|) [S], r the loop resistance per
    metre [Ohm/m] and |dx| [m] at least ``min_m`` (docs/network-model.md, "Circuit")."""
    return 1.0 / (r_ohm_per_m * np.maximum(dx_m, min_m))


# --------------------------------------------------------------------------------------
# an ESS's state of charge (docs/network-model.md, "Storage couples the steps")


@law
def stored_step(p_w, eta_c, eta_d, dt_s):
    """The energy an ESS stores in a step of power P [W] (> 0 charging) and length dt [s]:
    eta_c P dt charging, P dt / eta_d (< 0) discharging [J]."""
    return select(p_w > 0, eta_c * p_w, p_w / eta_d) * dt_s


@law
def sides_open(e_j, e_min_j, e_max_j, slack_j):
    """Whether an ESS with stored energy E [J] may charge (room below E_max beyond the
    slack) and discharge (energy above E_min beyond it)."""
    return e_j < e_max_j - slack_j, e_j > e_min_j + slack_j


@law
def open_caps(e_j, p_max_w, e_min_j, e_max_j, slack_j):
    """An ESS's charge and discharge caps [W] at stored energy E [J]: each side open at
    its rating P_max while it may (:func:`sides_open`), else 0."""
    can_c, can_d = sides_open(e_j, e_min_j, e_max_j, slack_j)
    return select(can_c, p_max_w, 0.0), select(can_d, p_max_w, 0.0)


@law
def outside_window(e_j, e_min_j, e_max_j, slack_j):
    """Whether a stored energy [J] overfills (above E_max) or overdraws (below E_min) an
    ESS beyond the slack."""
    return (e_j > e_max_j + slack_j) | (e_j < e_min_j - slack_j)


@law
def cut_caps(e_j, p_max_w, e_min_j, e_max_j, eta_c, eta_d, dt_s):
    """An ESS's caps [W] cut to the room it has left for one step of dt [s] from stored
    energy E [J]: charge min(P_max, (E_max - E) / (eta_c dt)), discharge
    min(P_max, (E - E_min) eta_d / dt)."""
    return (np.minimum(p_max_w, np.maximum(e_max_j - e_j, 0.0) / (eta_c * dt_s)),
            np.minimum(p_max_w, np.maximum(e_j - e_min_j, 0.0) * eta_d / dt_s))
