"""Tests of absmc.references: sinusoids, the paper's reference, user functions."""

from __future__ import annotations

import numpy as np
import pytest

from absmc.errors import NonFiniteError, ShapeError
from absmc.references import FunctionReference, Reference, SinusoidReference, paper_reference
from absmc.robot import Robot

INERTIAL = (
    '<inertial><origin xyz="0.5 0 0"/><mass value="1"/>'
    '<inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>'
)
WHEEL_ARM_URDF = f"""<?xml version="1.0"?>
<robot name="wheel_arm">
  <link name="base"/><link name="a">{INERTIAL}</link><link name="b">{INERTIAL}</link>
  <joint name="spin" type="continuous">
    <parent link="base"/><child link="a"/><axis xyz="0 0 1"/>
  </joint>
  <joint name="elbow" type="revolute">
    <parent link="a"/><child link="b"/><origin xyz="1 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.5" upper="1.5" effort="10" velocity="3"/>
  </joint>
</robot>
"""


@pytest.fixture(scope="module")
def wheel_arm(tmp_path_factory):
    path = tmp_path_factory.mktemp("urdf") / "wheel_arm.urdf"
    path.write_text(WHEEL_ARM_URDF)
    return Robot.from_urdf(path)


def central_difference(f, t, h=1e-5):
    return (f(t + h) - f(t - h)) / (2 * h)


def test_paper_reference():
    ref = paper_reference()
    assert isinstance(ref, Reference)
    np.testing.assert_array_equal(ref.amplitude, [0.2, 0.2])
    np.testing.assert_allclose(ref.omega, [0.35 * np.pi] * 2, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(ref.phase, [0.0, 0.0])
    np.testing.assert_array_equal(ref.center, [0.0, 0.0])
    np.testing.assert_allclose(ref.velocity_amplitude, [0.2 * 0.35 * np.pi] * 2)
    for t in np.random.default_rng(0).uniform(0, 10, 20):
        q, v, a = ref(t)
        w = 0.35 * np.pi
        np.testing.assert_allclose(q, [0.2 * np.sin(w * t)] * 2, atol=1e-15)
        np.testing.assert_allclose(v, [0.2 * w * np.cos(w * t)] * 2, atol=1e-15)
        np.testing.assert_allclose(a, [-0.2 * w**2 * np.sin(w * t)] * 2, atol=1e-15)
    q0, v0, a0 = ref(0.0)
    np.testing.assert_array_equal(q0, [0.0, 0.0])
    np.testing.assert_allclose(v0, [0.07 * np.pi] * 2)
    # 2 % of the amplitudes: the settling bands of docs/design.md §6
    assert 0.02 * ref.amplitude[0] == pytest.approx(0.004)
    assert 0.02 * ref.velocity_amplitude[0] == pytest.approx(0.0044, abs=1e-4)


def test_sinusoid_derivatives_match_finite_differences():
    rng = np.random.default_rng(123)
    ref = SinusoidReference(amplitude=[0.3, -0.1, 0.25], omega=[1.0, 2.5, 0.4],
                            center=[0.1, -0.2, 0.3], phase=[0.0, 1.0, -2.0])
    for t in rng.uniform(0.0, 20.0, 30):
        q, v, a = ref(t)
        assert q.shape == v.shape == a.shape == (3,)
        np.testing.assert_allclose(v, central_difference(lambda s: ref(s)[0], t), atol=1e-8)
        np.testing.assert_allclose(a, central_difference(lambda s: ref(s)[1], t), atol=1e-8)
    np.testing.assert_allclose(ref(0.0)[0], [0.1, -0.2 + (-0.1) * np.sin(1.0),
                                             0.3 + 0.25 * np.sin(-2.0)])


def test_sinusoid_broadcasts_scalars():
    ref = SinusoidReference(amplitude=[0.1, 0.2], omega=2.0, phase=0.5)
    np.testing.assert_array_equal(ref.omega, [2.0, 2.0])
    np.testing.assert_array_equal(ref.phase, [0.5, 0.5])
    scalar = SinusoidReference(amplitude=0.1, omega=1.0)
    assert scalar.amplitude.shape == (1,) and scalar(0.3)[0].shape == (1,)


def test_sinusoid_with_a_robot_broadcasts_to_nv(wheel_arm):
    ref = SinusoidReference(amplitude=0.2, omega=1.0, robot=wheel_arm)
    assert ref.amplitude.shape == (wheel_arm.nv,)
    q, v, a = ref(0.7)
    assert q.shape == (wheel_arm.nq,) and v.shape == a.shape == (wheel_arm.nv,)


def test_sinusoid_on_a_continuous_joint_uses_the_lie_group(wheel_arm):
    center = wheel_arm.integrate(wheel_arm.neutral(), np.array([3.0, 0.2]))
    ref = SinusoidReference(amplitude=[0.5, 0.1], omega=[1.3, 0.7], center=center,
                            robot=wheel_arm)
    rng = np.random.default_rng(9)
    for t in rng.uniform(0.0, 10.0, 10):
        q, v, a = ref(t)
        # (cos, sin) of the continuous joint stays on the unit circle
        assert np.hypot(q[0], q[1]) == pytest.approx(1.0, abs=1e-12)
        # q̇_d is the tangent-space derivative of q_d: (q(t+h) ⊖ q(t−h)) / 2h
        h = 1e-5
        fd = wheel_arm.difference(ref(t - h)[0], ref(t + h)[0]) / (2 * h)
        np.testing.assert_allclose(v, fd, atol=1e-7)
        # and q_d = q_c ⊕ A sin(ω t)
        offset = ref.amplitude * np.sin(ref.omega * t)
        np.testing.assert_allclose(wheel_arm.difference(center, q), offset, atol=1e-12)


def test_default_center_with_a_robot_is_its_neutral_configuration(wheel_arm):
    ref = SinusoidReference(amplitude=0.2, omega=1.0, robot=wheel_arm)
    np.testing.assert_array_equal(ref.center, wheel_arm.neutral())
    q, _, _ = ref(1.0)
    assert np.hypot(q[0], q[1]) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(wheel_arm.difference(wheel_arm.neutral(), q),
                               [0.2 * np.sin(1.0)] * 2, atol=1e-12)


def test_center_of_the_wrong_size_is_refused(wheel_arm):
    with pytest.raises(ShapeError, match="center"):
        SinusoidReference(amplitude=[0.1, 0.2], omega=1.0, center=[0.0, 0.0, 0.0])
    with pytest.raises(ShapeError, match="center"):
        SinusoidReference(amplitude=0.1, omega=1.0, center=[0.0, 0.0], robot=wheel_arm)


def test_mismatched_lengths_are_a_shape_error():
    with pytest.raises(ShapeError):
        SinusoidReference(amplitude=[0.1, 0.2], omega=[1.0, 2.0, 3.0])
    with pytest.raises(ShapeError):
        SinusoidReference(amplitude=[0.1, 0.2], omega=1.0, phase=[0.0, 0.1, 0.2])


@pytest.mark.parametrize("kwargs", [
    {"amplitude": [0.1, np.nan], "omega": 1.0},
    {"amplitude": [0.1, 0.2], "omega": np.inf},
    {"amplitude": [0.1, 0.2], "omega": 1.0, "phase": [0.0, np.nan]},
    {"amplitude": [0.1, 0.2], "omega": 1.0, "center": [np.inf, 0.0]},
])
def test_non_finite_parameters_are_refused(kwargs):
    with pytest.raises(NonFiniteError):
        SinusoidReference(**kwargs)


def test_function_reference():
    ref = FunctionReference(lambda t: [t, t**2], lambda t: [1.0, 2 * t], lambda t: (0, 2))
    assert isinstance(ref, Reference)
    q, v, a = ref(3.0)
    for x in (q, v, a):
        assert isinstance(x, np.ndarray) and x.dtype == float
    np.testing.assert_array_equal(q, [3.0, 9.0])
    np.testing.assert_array_equal(v, [1.0, 6.0])
    np.testing.assert_array_equal(a, [0.0, 2.0])


def test_reference_is_abstract():
    with pytest.raises(TypeError):
        Reference()


@pytest.mark.parametrize("make", [
    lambda arm: paper_reference(),
    lambda arm: SinusoidReference([0.1, 0.3], [1.0, 2.5], center=[0.2, -0.1], phase=[0.0, 0.7]),
    lambda arm: SinusoidReference(0.2, 1.1, robot=arm),  # continuous joint: sample by sample
    lambda arm: FunctionReference(lambda t: np.sin([t, 2 * t]), lambda t: np.cos([t, t]),
                                  lambda t: -np.sin([t, t])),
])
def test_sample_gives_what_calls_give_bit_for_bit(make, wheel_arm):
    ref = make(wheel_arm)
    times = 1e-3 * np.arange(2001)
    nq = 3 if getattr(ref, "robot", None) is wheel_arm else 2
    rows = ref.sample(times, nq, 2)
    for k in (0, 1, 777, 2000):
        for got, want in zip(rows, ref(times[k]), strict=True):
            np.testing.assert_array_equal(got[k], want)


def test_sample_refuses_a_robot_of_another_size():
    with pytest.raises(ShapeError, match="nq=2, nv=2; expected nq=6, nv=6"):
        paper_reference().sample(np.zeros(3), 6, 6)
