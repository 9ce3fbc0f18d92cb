"""What a solve returns: every quantity per time step and device (:class:`NetworkResult`),
its DC and AC energy balances (:func:`close_balance`), and the helpers that cut, join and
widen results (steps taken from several solves, the trains' own columns, the substations
left out of the solver's view)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from essize.network.model import NetworkModel


@dataclass(frozen=True)
class NetworkResult:
    """Per time step (rows) and device (columns), SI units.

    ``v_train_v`` and ``v_sub_v`` node voltages (NaN for a substation out of service and
    not bonded: it is not in the network); ``i_sub_a`` substation currents (> 0 forward
    through the rectifier, < 0 reverse through an inverter); ``p_sub_w`` their DC output
    V I; ``p_sub_ac_w`` the same at the AC side (> 0 drawn from the grid: V I plus the
    source's losses I^2 R_loss; < 0 returned by an inverter: its DC power x its
    efficiency), so that ``p_sub_ac_w - p_sub_w`` is each substation's own losses;
    ``p_demand_w`` what each train asked for (> 0 traction, < 0 regenerated before any
    resistor); ``p_train_w`` what it exchanged with the network (drawn > 0, returned < 0);
    ``p_resistor_w`` burnt on board (>= 0); ``p_curtailed_w`` traction not delivered
    (>= 0); ``p_loss_w`` conductor losses per step; ``iterations`` Newton iterations per
    step; ``v_ess_v``, ``p_ess_w`` (> 0 charging) of each ESS and ``e_ess_j`` its stored
    energy at the start of each step [J]; ``v_bond_v`` the voltages at the cross bonds.
    """

    v_train_v: np.ndarray
    v_sub_v: np.ndarray
    i_sub_a: np.ndarray
    p_sub_w: np.ndarray
    p_demand_w: np.ndarray
    p_train_w: np.ndarray
    p_resistor_w: np.ndarray
    p_curtailed_w: np.ndarray
    p_loss_w: np.ndarray
    iterations: np.ndarray
    v_ess_v: np.ndarray
    p_ess_w: np.ndarray
    e_ess_j: np.ndarray
    v_bond_v: np.ndarray
    p_sub_ac_w: np.ndarray

    @property
    def v_nodes(self) -> np.ndarray:
        """All node voltages in the solver's order: substations, ESS, cross bonds, trains
        (steps, nodes) [V]."""
        return np.concatenate([self.v_sub_v, self.v_ess_v, self.v_bond_v, self.v_train_v],
                              axis=1)

    def energy_balance(self, dt_s: float) -> dict[str, float]:
        """Both energy balances over the steps [kWh] and their relative residuals.

        DC side: substations + ESS discharge = trains' net + conductor losses + resistor
        + ESS charge, with ``trains_net_kwh`` the traction delivered minus all energy
        regenerated at the pantographs before any resistor and ``substations_kwh`` the
        substations' net DC output (forward minus what inverters take).
        AC side: ``substations_ac_kwh`` (drawn from the grid) - ``returned_ac_kwh``
        (inverters, after their losses) = ``substations_kwh`` + ``substation_losses_kwh``
        (the sources' I^2 R_loss and the inverters' losses).
        """
        k = dt_s / 3.6e6
        # traction as delivered, regeneration as generated (before any resistor)
        trains_net = np.where(self.p_demand_w > 0, self.p_train_w, self.p_demand_w).sum() * k
        sub = self.p_sub_w.sum() * k
        loss = self.p_loss_w.sum() * k
        res = self.p_resistor_w.sum() * k
        charge = np.maximum(self.p_ess_w, 0.0).sum() * k
        discharge = -np.minimum(self.p_ess_w, 0.0).sum() * k
        ac_in = np.maximum(self.p_sub_ac_w, 0.0).sum() * k
        ac_out = np.maximum(-self.p_sub_ac_w, 0.0).sum() * k
        sub_loss = (self.p_sub_ac_w - self.p_sub_w).sum() * k
        return close_balance({
            "substations_kwh": float(sub), "trains_net_kwh": float(trains_net),
            "losses_kwh": float(loss), "resistor_kwh": float(res),
            "ess_charge_kwh": float(charge), "ess_discharge_kwh": float(discharge),
            "substations_ac_kwh": float(ac_in), "returned_ac_kwh": float(ac_out),
            "substation_losses_kwh": float(sub_loss)})


BALANCE_KEYS = ("substations_kwh", "trains_net_kwh", "losses_kwh", "resistor_kwh",
                "ess_charge_kwh", "ess_discharge_kwh", "substations_ac_kwh",
                "returned_ac_kwh", "substation_losses_kwh")


def close_balance(t: dict[str, float]) -> dict[str, float]:
    """An energy balance (the keys of :data:`BALANCE_KEYS`, kWh) with the relative
    residuals of its DC side (``residual_relative``) and AC side (``residual_ac_relative``)
    added; each residual is scaled by the largest term of its side."""
    # scaled by the largest flow: the substations' gross flows (their AC side) too, which
    # a net DC figure hides where inverters return what rectifiers draw
    dc_scale = max(abs(t["substations_kwh"]), abs(t["trains_net_kwh"]), t["losses_kwh"],
                   t["resistor_kwh"], t["ess_charge_kwh"], t["ess_discharge_kwh"],
                   t["substations_ac_kwh"], t["returned_ac_kwh"], 1e-12)
    t["residual_relative"] = (t["substations_kwh"] + t["ess_discharge_kwh"]
                              - t["trains_net_kwh"] - t["losses_kwh"] - t["resistor_kwh"]
                              - t["ess_charge_kwh"]) / dc_scale
    ac_scale = max(t["substations_ac_kwh"], t["returned_ac_kwh"], abs(t["substations_kwh"]),
                   t["substation_losses_kwh"], 1e-12)
    t["residual_ac_relative"] = (t["substations_ac_kwh"] - t["returned_ac_kwh"]
                                 - t["substations_kwh"] - t["substation_losses_kwh"]
                                 ) / ac_scale
    return t


TRAIN_FIELDS = ("v_train_v", "p_demand_w", "p_train_w", "p_resistor_w", "p_curtailed_w")


def join(parts: list[NetworkResult]) -> NetworkResult:
    """The steps of several results, one after another."""
    return NetworkResult(*(np.concatenate([getattr(r, f) for r in parts])
                           for f in NetworkResult.__dataclass_fields__))


def slice_steps(res: NetworkResult, a: int, b: int) -> NetworkResult:
    """Steps a..b-1 of a result."""
    return NetworkResult(*(getattr(res, f)[a:b] for f in NetworkResult.__dataclass_fields__))


def masked(res: NetworkResult, on: np.ndarray) -> NetworkResult:
    """NaN voltages for the trains out of service (``on`` False)."""
    fields = {f: getattr(res, f) for f in NetworkResult.__dataclass_fields__}
    fields["v_train_v"] = np.where(on, fields["v_train_v"], np.nan)
    return NetworkResult(**fields)


def with_stored(res: NetworkResult, e_start: np.ndarray) -> NetworkResult:
    """A result with the ESS's stored energies at the start of each step [J]."""
    fields = {f: getattr(res, f) for f in NetworkResult.__dataclass_fields__}
    fields["e_ess_j"] = e_start
    return NetworkResult(**fields)


def expand(res: NetworkResult, model: NetworkModel, keep: np.ndarray) -> NetworkResult:
    """Results of the solver's view (:func:`essize.network.model.node_view`) in the columns
    of every substation of ``model``: NaN voltage and no current or power where one is not
    in the network."""
    if len(keep) == len(model.x_m):
        return res
    fields_ = {f: getattr(res, f) for f in NetworkResult.__dataclass_fields__}
    for f in ("v_sub_v", "i_sub_a", "p_sub_w", "p_sub_ac_w"):
        full = np.full((len(res.v_sub_v), len(model.x_m)), np.nan if f == "v_sub_v" else 0.0)
        full[:, keep] = fields_[f]
        fields_[f] = full
    return NetworkResult(**fields_)
