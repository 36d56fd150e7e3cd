"""The paper's reward: energy against comfort.

``R_t = -rho * lambda_E * P_t - (1 - rho) * lambda_P * PPD_t * 1[occupied] * 1[PPD_t > 20]``

with ``P_t`` the HVAC electric power (W) and ``PPD_t`` Fanger's predicted percentage
dissatisfied (%). EnergyPlus computes PPD even for empty zones, so the comfort term is
masked by occupancy.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Where P_t comes from: the ``Electricity:HVAC`` meter over the time step (default), or the
#: facility "Total HVAC Electricity Demand Rate", which here also holds a constant ~571 W
#: water-heater load.
POWER_SOURCES = ("meter", "facility")


@dataclass(frozen=True)
class Reward:
    """Reward weights (defaults: the paper's).

    Attributes
    ----------
    energy_weight : rho, the weight of energy against comfort.
    lambda_energy : scale of power, per W.
    lambda_comfort : scale of PPD, per %.
    ppd_threshold : PPD (%) above which discomfort is penalised (ASHRAE 55: 20 %).
    """

    energy_weight: float = 0.5
    lambda_energy: float = 1e-4
    lambda_comfort: float = 0.1
    ppd_threshold: float = 20.0

    def terms(self, power_w: np.ndarray | float, ppd: np.ndarray | float,
              occupants: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """The energy and comfort terms (both <= 0; the reward is their sum).

        Parameters
        ----------
        power_w : HVAC electric power, W.
        ppd : occupant-weighted Fanger PPD, %.
        occupants : people in the building (count).
        """
        power_w, ppd, occupants = np.asarray(power_w, float), np.asarray(ppd, float), np.asarray(occupants, float)
        energy = (-self.energy_weight * self.lambda_energy) * power_w
        penalised = (occupants > 0) & (ppd > self.ppd_threshold)
        comfort = (-(1.0 - self.energy_weight) * self.lambda_comfort) * (ppd * penalised)
        return energy, comfort

    def scalar_terms(self, power_w: float, ppd: float, occupants: float) -> tuple[float, float]:
        """:meth:`terms` of one time step, in plain floats (the env's hot path at 1 step/h)."""
        energy = (-self.energy_weight * self.lambda_energy) * power_w
        penalised = occupants > 0 and ppd > self.ppd_threshold
        comfort = (-(1.0 - self.energy_weight) * self.lambda_comfort) * ppd if penalised else 0.0
        return energy, comfort
