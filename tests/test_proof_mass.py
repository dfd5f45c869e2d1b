"""The proof-mass actuator: tuning rules, LQR, limits, end stops.

References: the textbook two-degree-of-freedom absorber (main mass M on a
spring, absorber m = mu M on k_a, c_a), whose characteristic polynomial is
written here independently of the project's state-space assembly; python-
control's ``lqr``; energy bookkeeping for the end stops.
"""

import math

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cosim.analysis import linear_variant
from cosim.variants import run_variant
from mastsway.interfaces import default_proof_mass
from mastsway.lumped import DriveMode, LumpedMast
from mastsway.parameters import ParameterError, TruckParameters
from mastsway.proof_mass import (LqrWeights, ProofMass, StrokeIntegrator, TuningRule,
                                 closed_loop_sway, lqr_gains, sway_model, target_mode, tuning,
                                 tuned_modal_damping, tuned_spring_and_damper)

from tiers import sizes

TRUCK = TruckParameters()
MAST = LumpedMast.from_truck(TRUCK)
UNDAMPED = LumpedMast(MAST.tractor_mass, MAST.tip_mass, MAST.stiffness, 0.0)
MODE = DriveMode.ACCELERATION  # clamped base: the main system the rules assume
RULES = [TuningRule.DEN_HARTOG, TuningRule.WARBURTON, TuningRule.EQUAL_MODAL_DAMPING]
FREE_DECAY = {"operator.acceleration": 0.0, "operator.deceleration": 0.0,
              "plant.initial_deflection": 0.05}


def textbook_absorber_polynomial(mu, f, zeta_a, w0):
    """Characteristic polynomial of main mass + absorber, undamped main system:
    s^4 + 2 za f (1+mu) w0 s^3 + (1 + f^2 (1+mu)) w0^2 s^2 + 2 za f w0^3 s + f^2 w0^4."""
    return np.array([1.0, 2 * zeta_a * f * (1 + mu) * w0, (1 + f**2 * (1 + mu)) * w0**2,
                     2 * zeta_a * f * w0**3, f**2 * w0**4])


def damping_ratios(poles):
    return np.sort(-poles.real / np.abs(poles))


@pytest.mark.parametrize("rule", RULES)
def test_tuned_absorber_poles_match_the_textbook_model(rule):
    f0, modal = target_mode(UNDAMPED, MODE)
    m_p = 70.0
    kp, cp = tuned_spring_and_damper(rule, m_p, modal, f0)
    A = closed_loop_sway(UNDAMPED, MODE, ProofMass(m_p, kp, cp))
    f, zeta_a = tuning(rule, m_p / modal)
    # Compare polynomials, not roots: equal modal damping has a double root, whose
    # computed location is only good to sqrt(machine epsilon).
    expected = textbook_absorber_polynomial(m_p / modal, f, zeta_a, 2 * math.pi * f0)
    assert np.poly(A) == pytest.approx(expected, rel=1e-10)


@pytest.mark.parametrize("rule", [TuningRule.DEN_HARTOG, TuningRule.EQUAL_MODAL_DAMPING])
def test_modal_damping_is_the_rules_prediction(rule):
    f0, modal = target_mode(UNDAMPED, MODE)
    mu = 70.0 / modal
    kp, cp = tuned_spring_and_damper(rule, 70.0, modal, f0)
    zetas = damping_ratios(np.linalg.eigvals(closed_loop_sway(UNDAMPED, MODE,
                                                              ProofMass(70.0, kp, cp))))
    predicted = tuned_modal_damping(mu, tuning(rule, mu)[1])
    # f = 1/(1+mu): both modes share one damping ratio (4 f z^4 - (1+3f) z^2 + za^2 = 0).
    assert zetas == pytest.approx(np.full(4, predicted), rel=1e-6)
    if rule is TuningRule.EQUAL_MODAL_DAMPING:
        assert predicted == pytest.approx(math.sqrt(mu) / 2, rel=1e-12)


def test_rules_match_their_published_formulas():
    mu = 0.05
    assert tuning(TuningRule.DEN_HARTOG, mu) == pytest.approx(
        (1 / 1.05, math.sqrt(3 * mu / (8 * 1.05**3))))
    assert tuning(TuningRule.WARBURTON, mu) == pytest.approx(
        (math.sqrt(1 - mu / 2) / 1.05, math.sqrt(3 * mu / (8 * 1.05 * (1 - mu / 2)))))
    assert tuning(TuningRule.EQUAL_MODAL_DAMPING, mu) == pytest.approx(
        (1 / 1.05, math.sqrt(mu / 1.05)))


@pytest.mark.parametrize("rule", RULES)
def test_cosimulated_free_decay_agrees_with_the_poles(build_dir, rule):
    overrides = {**FREE_DECAY, "actuator.tuning_rule": int(rule)}
    run = run_variant("pma_passive", 1e-3, 20.0, build_dir, overrides)
    reference = linear_variant("pma_passive", overrides).response(run.result.time)
    error = np.max(np.abs(run.result["plant.deflection"] - reference))
    # The reference is the modal solution of those poles, so this is the agreement
    # of the co-simulated decay with them (0.1% of the peak, as for every variant).
    assert error <= 1e-3 * np.max(np.abs(reference))
    assert linear_variant("pma_passive", overrides).sway_damping() > 0.05


def test_actuator_force_signs_are_the_free_body_diagrams():
    # Physics notes item 6: F_g acts on the proof mass as -F_g / m_p.
    pma = ProofMass(70.0, 800.0, 50.0)
    model = sway_model(MAST, MODE, pma)
    # s'' = -(F_tip)/m_p - a_tip with F_tip = F_g (at s = s' = 0): -1/m_p - 1/m_tip.
    assert model.B[3, 0] == pytest.approx(-1 / 70.0 - 1 / MAST.tip_mass)
    # y'' gains +F_g/m_tip in the clamped case.
    assert model.B[1, 0] == pytest.approx(1 / MAST.tip_mass)
    # The proof mass spring pulls the tip: d(y'')/ds = +k_p/m_tip.
    assert model.A[1, 2] == pytest.approx(800.0 / MAST.tip_mass)


@pytest.mark.parametrize("drive_mode", list(DriveMode))
def test_lqr_gains_equal_python_control(drive_mode):
    pma, _, _ = default_proof_mass()
    w = LqrWeights()
    gains = lqr_gains(MAST, drive_mode, pma, w)
    model = sway_model(MAST, drive_mode, pma)
    K, _, _ = control.lqr(model.A, model.B, np.diag([1 / w.deflection_scale**2, 0,
                                                     1 / w.stroke_scale**2, 0]),
                          [[1 / w.force_scale**2]])
    assert np.asarray(gains) == pytest.approx(np.asarray(K).ravel(), rel=1e-8)
    active = ProofMass(pma.mass, pma.stiffness, pma.damping, control_mode=2, state_gains=gains)
    assert np.all(np.linalg.eigvals(closed_loop_sway(MAST, drive_mode, active)).real < 0)


def test_limits_are_never_exceeded_in_cosimulation(build_dir):
    limits = {"actuator.stroke_limit": 0.03, "actuator.force_limit": 80.0,
              "actuator.restitution": 0.3}
    # 8 s: the whole manoeuvre (both limits are first reached at about 1 s)
    run = run_variant("pma_active", 1e-3, 8.0, build_dir, limits)
    stroke = run.result["actuator.stroke"]
    force = run.result["actuator.generator_force"]
    assert np.all(np.isfinite(stroke)) and np.all(np.isfinite(run.result["plant.deflection"]))
    assert np.max(np.abs(stroke)) <= 0.03
    assert np.max(np.abs(force)) <= 80.0
    # Both limits were really reached.
    assert np.max(np.abs(stroke)) == pytest.approx(0.03)
    assert np.max(np.abs(force)) == pytest.approx(80.0)


@pytest.mark.parametrize("examples", sizes(100, 300))
def test_end_stops_never_create_energy(examples):
    # Tip at rest, no generator force: the proof mass's energy can only decrease.
    @settings(max_examples=examples, deadline=None)
    @given(stiffness=st.floats(0.0, 5e3), damping=st.floats(0.0, 300.0),
           restitution=st.floats(0.0, 1.0), v0=st.floats(-3.0, 3.0),
           s0=st.floats(-0.05, 0.05), h=st.sampled_from([1e-3, 1e-2, 5e-2]))
    def case(stiffness, damping, restitution, v0, s0, h):
        pma = ProofMass(70.0, stiffness, damping, stroke_limit=0.05, restitution=restitution)
        integrator = StrokeIntegrator(pma)
        x = np.array([s0, v0])

        def energy(x):
            return 0.5 * pma.mass * x[1] ** 2 + 0.5 * pma.stiffness * x[0] ** 2

        e0 = energy(x)
        for _ in range(200):
            x = integrator.step(x, (0.0, 0.0, 0.0), h)
            assert np.all(np.isfinite(x))
            assert abs(x[0]) <= 0.05 + 1e-15
            assert energy(x) <= e0 * (1 + 1e-9) + 1e-12

    case()


def test_a_dead_stop_absorbs_the_impact():
    pma = ProofMass(70.0, 0.0, 0.0, stroke_limit=0.05, restitution=0.0)
    integrator = StrokeIntegrator(pma)
    x = integrator.step(np.array([0.0, 1.0]), (0.0, 0.0, 0.0), 0.1)
    assert x == pytest.approx([0.05, 0.0])
    assert integrator.impacts == 1 and integrator.locked == 1
    elastic = StrokeIntegrator(ProofMass(70.0, 0.0, 0.0, stroke_limit=0.05, restitution=1.0))
    x = elastic.step(np.array([0.0, 1.0]), (0.0, 0.0, 0.0), 0.1)
    # Out 0.05 m, back 0.05 m at the same speed: at 0 m after 0.1 s.
    assert x == pytest.approx([0.0, -1.0], abs=1e-9)


@pytest.mark.parametrize("kwargs,name", [({"mass": 0.0}, "proof_mass"),
                                         ({"stroke_limit": 0.0}, "stroke_limit"),
                                         ({"restitution": 1.5}, "restitution"),
                                         ({"force_limit": float("nan")}, "force_limit")])
def test_bad_actuator_parameters(kwargs, name):
    base = dict(mass=70.0, stiffness=800.0, damping=50.0)
    with pytest.raises(ParameterError, match=rf"^{name} = "):
        ProofMass(**{**base, **kwargs})


@pytest.mark.parametrize("stroke_rate", [0.0, 0.05])
def test_a_destabilising_gain_saturates_instead_of_overflowing(stroke_rate):
    # Found by the property test: a 1 kg proof mass with +7098 N s/m of stroke-rate
    # feedback grows like e^{7098 t}; over a 0.1 s step the unsaturated law's
    # exact map overflows. The step must fall back to the saturated force (1 N
    # here), stay finite and keep within the limits.
    from mastsway.proof_mass import ControlMode

    pma = ProofMass(mass=1.0, stiffness=0.0, damping=0.0, control_mode=ControlMode.FULL_STATE,
                    state_gains=(0.0, 0.0, 0.0, 7098.0), force_limit=1.0, stroke_limit=1.0,
                    restitution=0.0)
    integrator = StrokeIntegrator(pma)
    x = np.array([0.0, stroke_rate])
    for _ in range(10):
        x = integrator.step(x, (0.0, 0.0, 0.0), 0.1)
        assert np.all(np.isfinite(x)) and abs(x[0]) <= 1.0
        assert abs(integrator.force(x, 0.0, 0.0)) <= 1.0
