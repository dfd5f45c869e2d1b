"""FMU slave ``ReachPlant``: the lumped plant's tip split by the reach ram.

Thin by design: the equations live in :mod:`mastsway.reach` (see this folder's
README.md), the FMI behaviour in :class:`mastsway_fmi.linear_plant.LinearPlantSlave`
(the exact step, and its native step: the linear plant's C, which takes any number
of states and inputs); this class only builds the model from the parameters.
"""

from mastsway.configure import reach_plant_from_parameters
from mastsway.interfaces import reach_plant_interface
from mastsway.reach import INPUTS, state_space
from mastsway_fmi.linear_plant import LinearPlantSlave


class ReachPlant(LinearPlantSlave):
    """Reach-truck mast sway with the reach ram: tractor, mast top, reach carriage."""

    INTERFACE = reach_plant_interface()
    RAMPED_INPUTS = INPUTS

    def _build(self, parameters):
        mast, drive_mode, locked, initial = reach_plant_from_parameters(parameters)
        extra = {
            "mast_top_mass": lambda x: mast.mast_top_mass,
            "reach_mass": lambda x: mast.reach_mass,
            "mast_stiffness": lambda x: mast.stiffness,
            "mast_damping": lambda x: mast.damping,
        }
        return state_space(mast, drive_mode, locked), initial[: 4 if locked else 6], extra
