"""FMU slave ``ProofMassActuator``: proof mass, spring, damper and force
generator at the mast tip, integrated inside the FMU.

Physics: :mod:`mastsway.proof_mass` (README.md here). Each step holds the
inputs (tip acceleration, deflection and its rate), or ramps them with input
derivatives, and advances the stroke with
:class:`mastsway.proof_mass.StrokeIntegrator`: exactly while the generator
force is within its limit, with the end stops. After the first step at a step
size the steps run in C (native_proof_mass.c here, ``_stroke_kernel``), with the
same operations.
"""

import math

import numpy as np

from mastsway.configure import proof_mass_design, proof_mass_from_parameters
from mastsway.interfaces import proof_mass_interface
from mastsway.parameters import ParameterError
from mastsway.proof_mass import StrokeIntegrator
from mastsway_fmi import (advance_ramped_inputs, any_nonzero, check_inputs_finite,
                          check_step_size, finite_or_fail, parameter_values, resolved_step,
                          trace)
from mastsway_fmi.base import MastswaySlave, _shared_scalar


class _SharedStrokeIntegrator(StrokeIntegrator):
    """The integrator with its end-stop contact and impact count in memory the native
    step writes too (floats: 1.0 / -1.0 / 0.0 and the count)."""

    locked = _shared_scalar("+1 at the upper stop, -1 at the lower, 0 free")
    impacts = _shared_scalar("end-stop impacts so far")


class ProofMassActuator(MastswaySlave):
    """Tuned-mass damper or active proof-mass actuator at the mast tip."""

    INTERFACE = proof_mass_interface()
    RAMPED_INPUTS = ("tip_acceleration", "deflection", "deflection_rate")

    def _getters(self):
        return {
            "tip_force": lambda: self._integrator.tip_force(
                self._x, self.tip_acceleration, self.deflection, self.deflection_rate),
            "stroke": lambda: float(self._x[0]),
            "stroke_rate": lambda: float(self._x[1]),
            "generator_force": self._generator,
            "end_stop_impacts": lambda: int(self._integrator.impacts),
            "tuned_stiffness": lambda: self._pma.stiffness,
            "tuned_damping": lambda: self._pma.damping,
            "applied_target_frequency": lambda: self._target[0],
            "applied_target_modal_mass": lambda: self._target[1],
            **{f"applied_{name}": (lambda i=i: self._pma.state_gains[i]) for i, name in
               enumerate(("gain_deflection", "gain_deflection_rate", "gain_stroke",
                          "gain_stroke_rate"))},
        }

    def do_step(self, current_time, step_size):
        check_step_size(self, step_size)
        inputs = [self.tip_acceleration, self.deflection, self.deflection_rate]
        check_inputs_finite(self, self.RAMPED_INPUTS, inputs)
        h = resolved_step(step_size)  # the maps of h to 10 digits, as the native step's
        rates = self._take_input_rates()
        x = self._integrator.step(self._x, inputs, h, rates)
        finite_or_fail(self, "the proof-mass stroke", x)
        self._x[:] = x  # in place: the native step writes this array too
        if any_nonzero(rates):
            advance_ramped_inputs(self, self.RAMPED_INPUTS, inputs, rates, h)
        trace(self, current_time + step_size)
        return True

    def _stroke_kernel(self, step_size: float) -> list:
        """For the native step (native_proof_mass.c here, fmu_src/fmi_runtime/README.md):
        :meth:`do_step` without Python at ``step_size``. [address of the parameters
        (h, m_p, k_p, c_p, the feedback row, F_max, L, e, then A and B of the linear and
        of the held system, then the maps of the linear system over h and of the held one
        over h / 16, NaN where they overflow), their number, addresses of the stroke, of
        the contact and of the impact count, of the input rates, the slots of
        tip_acceleration, deflection, deflection_rate, tip_force, stroke, stroke_rate,
        generator_force, and of the Integer output end_stop_impacts]; [] while a trace
        is written."""
        if getattr(self, "_trace", None) is not None:
            return []
        integrator, pma = self._integrator, self._pma
        h = resolved_step(step_size)
        values = [h, pma.mass, pma.stiffness, pma.damping, *pma.feedback_row().tolist(),
                  pma.force_limit, pma.stroke_limit, pma.restitution]
        for name in ("linear", "held"):
            a, b = integrator.systems[name]
            values += [*a, *b[0], *b[1]]
        # the maps the C must find too (it checks them, then makes its own at any tau)
        for name, tau in (("linear", h), ("held", h / integrator.SATURATED_SUBSTEPS)):
            m = len(integrator.systems[name][1][0])
            try:
                phi, gamma0, gamma1 = integrator.maps(name, tau)
                values += [*phi, *gamma0[0], *gamma0[1], *gamma1[0], *gamma1[1]]
            except ParameterError:  # they overflow: the C finds that too
                values += [math.nan] * (4 + 4 * m)
        self._kernel_parameters = np.array(values)  # alive while the runtime holds it
        slots = dict(zip(self._output_names, self._output_slots()))
        return [int(self._kernel_parameters.ctypes.data), len(values), int(self._x.ctypes.data),
                _shared_scalar.address(integrator, "locked"),
                _shared_scalar.address(integrator, "impacts"),
                int(self._input_rates.ctypes.data),
                *(self._INPUT_SLOTS[name] for name in self.RAMPED_INPUTS),
                *(slots[name] for name in ("tip_force", "stroke", "stroke_rate",
                                           "generator_force")),
                self._integer_output_slots()["end_stop_impacts"]]

    def _dynamic_state(self):
        return {"x": [float(v) for v in self._x], "locked": int(self._integrator.locked),
                "impacts": int(self._integrator.impacts), "rates": self._input_rates.tolist()}

    def _restore_dynamic(self, dynamic):
        self._x[:] = np.array(dynamic["x"], dtype=float)
        self._integrator.locked = int(dynamic["locked"])
        self._integrator.impacts = int(dynamic["impacts"])
        self._input_rates[:] = np.array(dynamic["rates"], dtype=float)

    def _configure(self):
        values = parameter_values(self, self.INTERFACE)
        self._pma, x = proof_mass_from_parameters(values)
        self._x = np.array(x, dtype=float)  # (s, s'), written in place from now on
        self._target = proof_mass_design(values)
        self._integrator = _SharedStrokeIntegrator(self._pma)

    def _generator(self):
        if self._integrator.locked:
            x = (self._integrator.locked * self._pma.stroke_limit, 0.0)
        else:
            x = self._x
        value = self._integrator.force(x, self.deflection, self.deflection_rate)
        return value if math.isfinite(value) else 0.0
