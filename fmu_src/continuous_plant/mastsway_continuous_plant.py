"""FMU slave ``ContinuousPlant``: the mast as an Euler-Bernoulli beam.

Thin by design: the equations live in :mod:`mastsway.continuous` (see this
folder's README.md), the FMI behaviour in
:class:`mastsway_fmi.linear_plant.LinearPlantSlave`; this class only builds
the model from the parameters, and hands its native step
(native_continuous_plant.c here: the plants' linear step, then the energy and
momentum) the mass and stiffness matrices.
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
    #: computed by the native step too (_continuous_kernel): not left to Python
    NATIVE_EXTRAS = frozenset({"mechanical_energy", "momentum"})

    def _build(self, parameters):
        mast, drive_mode, initial = continuous_plant_from_parameters(parameters)
        model = state_space(mast, drive_mode)
        M, _, K = mast.matrices()
        # the rows as floats, once: the in-order sums read them at every call
        self._mass_rows, self._stiffness_rows = M.tolist(), K.tolist()
        poles = np.linalg.eigvals(model.A)
        oscillatory = np.abs(poles[np.abs(poles.imag) > 1e-9])
        first = float(np.min(oscillatory)) / (2.0 * math.pi) if oscillatory.size else 0.0
        extra = {
            "mechanical_energy": lambda x: self._energy_and_momentum(x)[0],
            "momentum": lambda x: self._energy_and_momentum(x)[1],
            "sway_frequency": lambda x: first,
            "mast_height": lambda x: mast.length,
            "applied_root_stiffness": lambda x: mast.root_stiffness,
            "applied_damping_ratio": lambda x: mast.damping_ratio,
        }
        self._mast = mast
        # for the C: the energy's forms (the outputs after an input set are the base's)
        self._kernel_matrices = np.concatenate([M.ravel(), K.ravel()])
        return model, initial, extra

    def _energy_and_momentum(self, state):
        return energy_and_momentum(self._mast, state, self._mass_rows, self._stiffness_rows)

    def _continuous_kernel(self, step_size: float) -> list[int]:
        """For the native step (native_continuous_plant.c here): the linear step's answer
        (:meth:`_linear_kernel`), then the address of [M by rows, K by rows (n x n
        each)], n, and the slots of mechanical_energy and momentum; [] while
        a trace is written."""
        linear = self._linear_kernel(step_size)
        if not linear:
            return []
        slots = dict(zip(self._output_names, self._output_slots()))
        n = len(self._mass_rows)
        self._kernel_energy = self._kernel_matrices  # alive while the runtime holds it
        return [*linear, int(self._kernel_energy.ctypes.data), n,
                slots["mechanical_energy"], slots["momentum"]]
