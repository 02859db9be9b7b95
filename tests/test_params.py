"""Parameter defaults come from the paper; invalid values name field, value and range."""

import dataclasses

import pytest

from dynamics.params import (
    ArmParams,
    BaseParams,
    RigParams,
    SuspensionArmParams,
    SystemParams,
    TensionLoopParams,
    TwoLinkParams,
    WireParams,
    kgf_to_newton,
)


def test_paper_values_are_the_defaults():
    arm = ArmParams()
    assert arm.mass_kg == 25.0 and arm.length_m == 1.4
    assert WireParams().sensor_max_N == pytest.approx(147.1, abs=0.01)
    assert TensionLoopParams().natural_frequency_hz == 7.8
    assert RigParams().sample_period_s == 0.01


def test_the_default_wires_can_hold_the_default_arm():
    params = SystemParams()
    usable = params.rig.wires.usable_max_N
    g = params.rig.gravity_m_s2
    assert params.robot.arm.lumped_mass_at_j5_kg * g < usable
    assert params.robot.arm.lumped_mass_at_j3_kg * g < usable


def test_counterbalance_puts_the_tip_arm_centre_of_mass_on_j5():
    arm = ArmParams()
    l3 = arm.link_lengths_m[2]
    moment = (arm.link_masses_kg[2] * l3 / 2 + (arm.motor_masses_kg[5] + arm.tool_mass_kg) * l3
              - arm.counterbalance_mass_kg * arm.counterbalance_offset_m)
    assert moment == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize(
    ("make", "field", "text"),
    [
        (lambda: ArmParams(link_masses_kg=(-1.0, 2.5, 1.5)), "link_masses_kg", ">= 0"),
        (lambda: ArmParams(link_lengths_m=(0.5, 0.5, 0.5)), "link_lengths_m", "sum to length_m = 1.4"),
        (lambda: ArmParams(tool_mass_kg=1.0), "mass_kg", "must equal the sum"),
        (lambda: ArmParams(torque_limits_Nm=(40.0,) * 5), "torque_limits_Nm", "6 entries"),
        (lambda: ArmParams(position_lower_rad=(3.0,) * 6), "position_lower_rad", "below position_upper"),
        (lambda: BaseParams(mass_kg=0.0), "mass_kg", "> 0"),
        (lambda: WireParams(sensor_max_N=5.0), "sensor_max_N", "must exceed"),
        (lambda: TensionLoopParams(friction_compensation=1.5), "friction_compensation", "[0, 1]"),
        (lambda: SuspensionArmParams(lower=(-1.0, -0.1, -1.0, 0.1)), "lower", "prismatic"),
        (lambda: SuspensionArmParams(lower=(-1.0, 0.1, 2.7, 0.1)), "lower",
         "entry 2 (2.7) must be below upper[2] (2.6)"),
        (lambda: SuspensionArmParams(beam_lengths_m=(1.6,)), "beam_lengths_m", "must have 2 entries, has 1"),
        (lambda: BaseParams(com_m=(0.0, float("inf"), 0.5)), "com_m", "must be finite"),
        (lambda: TwoLinkParams(position_upper_rad=(1.57, -2.6)), "position_lower_rad",
         "entry 1 (-2.6) must be below position_upper_rad[1] (-2.6)"),
        (lambda: TwoLinkParams(link_lengths_m=(0.5, float("nan"))), "link_lengths_m", "finite"),
        (lambda: RigParams(sample_period_s=-0.01), "sample_period_s", "> 0"),
    ],
)
def test_invalid_values_name_the_field_value_and_range(make, field, text):
    with pytest.raises(ValueError) as info:
        make()
    message = str(info.value)
    assert f".{field} = " in message and text in message


def test_a_tension_range_that_cannot_hold_the_arm_is_refused():
    weak = WireParams(sensor_max_N=kgf_to_newton(8.0))
    with pytest.raises(ValueError, match=r"sensor_max_N = .*gimbal_J5.*must carry 100\.6 N"):
        SystemParams(rig=RigParams(wires=weak))


def test_parameters_are_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        ArmParams().mass_kg = 30.0


def test_two_link_constant_tensions_follow_eq_30():
    p = TwoLinkParams()
    t1, t2 = p.constant_tensions_N(9.81)
    assert t1 == pytest.approx((p.joint2_mass_kg + sum(p.link_masses_kg) / 2) * 9.81)
    assert t2 == pytest.approx((p.tip_mass_kg + p.link_masses_kg[1] / 2) * 9.81)


def test_sequence_fields_are_stored_as_float_tuples():
    arm = ArmParams(torque_limits_Nm=[40, 40, 25, 10, 10, 5])
    assert arm.torque_limits_Nm == (40.0, 40.0, 25.0, 10.0, 10.0, 5.0)
    assert all(type(v) is float for v in arm.torque_limits_Nm)
