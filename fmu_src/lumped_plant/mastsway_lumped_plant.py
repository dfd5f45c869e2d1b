"""FMU slave ``LumpedPlant``: the lumped two-mass reach truck.

Thin by design: the equations live in :mod:`mastsway.lumped` (see this
folder's README.md), the FMI behaviour in
:class:`mastsway_fmi.linear_plant.LinearPlantSlave`; this class only builds
the model from the parameters.
"""

import math

from mastsway.configure import plant_from_parameters
from mastsway.interfaces import lumped_plant_interface
from mastsway.lumped import mechanical_energy, momentum, state_space, sway_mode
from mastsway_fmi.linear_plant import LinearPlantSlave


class LumpedPlant(LinearPlantSlave):
    """Reach-truck mast sway, lumped two-mass model."""

    INTERFACE = lumped_plant_interface()

    def _build(self, parameters):
        mast, drive_mode, initial = plant_from_parameters(parameters)
        omega, zeta = sway_mode(mast, drive_mode)
        extra = {
            "mechanical_energy": lambda x: _energy(mast, x),
            "momentum": lambda x: momentum(mast, x.tolist()),
            "lumped_tractor_mass": lambda x: mast.tractor_mass,
            "tip_mass": lambda x: mast.tip_mass,
            "mast_stiffness": lambda x: mast.stiffness,
            "mast_damping": lambda x: mast.damping,
            "sway_frequency": lambda x: omega / (2.0 * math.pi),
            "sway_damping_ratio": lambda x: zeta,
        }
        return state_space(mast, drive_mode), initial, extra


def _energy(mast, state):
    """:func:`mechanical_energy` on Python floats (the same operations, faster than on
    numpy scalars); on the numpy state where a float power overflows (numpy gives inf)."""
    try:
        return mechanical_energy(mast, state.tolist())
    except OverflowError:
        return mechanical_energy(mast, state)
