"""FMU slave ``ContinuousPlant``: the mast as an Euler-Bernoulli beam.

Thin by design: the equations live in :mod:`mastsway.continuous` (see this
folder's README.md), the FMI behaviour in
:class:`mastsway_fmi.linear_plant.LinearPlantSlave`; this class only builds
the model from the parameters.
"""

import math

import numpy as np

from mastsway.configure import continuous_plant_from_parameters
from mastsway.continuous import energy_and_momentum, state_space
from mastsway.interfaces import continuous_plant_interface
from mastsway_fmi.linear_plant import LinearPlantSlave


class ContinuousPlant(LinearPlantSlave):
    """Reach-truck mast sway, continuous mast by assumed modes."""

    INTERFACE = continuous_plant_interface()

    def _build(self, parameters):
        mast, drive_mode, initial = continuous_plant_from_parameters(parameters)
        model = state_space(mast, drive_mode)
        M, _, K = mast.matrices()
        poles = np.linalg.eigvals(model.A)
        oscillatory = np.abs(poles[np.abs(poles.imag) > 1e-9])
        first = float(np.min(oscillatory)) / (2.0 * math.pi) if oscillatory.size else 0.0
        extra = {
            "mechanical_energy": lambda x: energy_and_momentum(mast, x, M, K)[0],
            "momentum": lambda x: energy_and_momentum(mast, x, M, K)[1],
            "sway_frequency": lambda x: first,
            "mast_height": lambda x: mast.length,
            "applied_root_stiffness": lambda x: mast.root_stiffness,
            "applied_damping_ratio": lambda x: mast.damping_ratio,
        }
        return model, initial, extra
