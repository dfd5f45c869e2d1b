"""FMU slave ``LumpedPlant``: the lumped two-mass reach truck.

Thin by design: the equations live in :mod:`mastsway.lumped` (see this
folder's README.md), the FMI behaviour in
:class:`mastsway_fmi.linear_plant.LinearPlantSlave`; this class only builds
the model from the parameters.
"""

import math

from mastsway.configure import plant_from_parameters
from mastsway.interfaces import lumped_plant_interface
from mastsway.lumped import energy_form, momentum_form, state_space, sway_mode
from mastsway_fmi.linear_plant import LinearPlantSlave


class LumpedPlant(LinearPlantSlave):
    """Reach-truck mast sway, lumped two-mass model."""

    INTERFACE = lumped_plant_interface()

    def _build(self, parameters):
        mast, drive_mode, initial = plant_from_parameters(parameters)
        omega, zeta = sway_mode(mast, drive_mode)
        extra = {
            # forms of the state: the runtime computes them after its own steps too
            "mechanical_energy": energy_form(mast),
            "momentum": momentum_form(mast),
            "lumped_tractor_mass": lambda x: mast.tractor_mass,
            "tip_mass": lambda x: mast.tip_mass,
            "mast_stiffness": lambda x: mast.stiffness,
            "mast_damping": lambda x: mast.damping,
            "sway_frequency": lambda x: omega / (2.0 * math.pi),
            "sway_damping_ratio": lambda x: zeta,
        }
        return state_space(mast, drive_mode), initial, extra

