"""The compiled step and simulator compute what the plain implementation does (issue 5).

tests/reference_impl.py is the slow, plain NumPy version; every run here must match it to
1e-12. No timing: scripts/benchmark.py measures speed.
"""

import numpy as np
import pinocchio as pin
import pytest
import reference_impl as ref

import absmc

TOL = 1e-12
FIELDS = ("q", "v", "z1", "tau", "d", "d_hat", "D_hat")


def _assert_same(lib: absmc.SimulationResult, plain: dict, ctrl=None, tol: float = TOL):
    for name in FIELDS:
        atol = ref.agreement(lib.controller, plain[name]) if tol == TOL else tol
        np.testing.assert_allclose(getattr(lib, name), plain[name], rtol=0, atol=atol,
                                   err_msg=name)
    if plain["mdot_norm_sup"] is not None:
        assert lib.info["mdot_norm_sup"] == pytest.approx(plain["mdot_norm_sup"], rel=TOL)
        if ctrl is not None:  # the eigenvalue checks the bounds skipped lost no sup
            assert ctrl.observer.m_max_sup == pytest.approx(plain["m_max_sup"], rel=TOL)


def _both(name, robot, gains, reference, **kw):
    ctrl = absmc.make_controller(name, robot, gains)
    lib = absmc.simulate(ctrl, reference, **kw)
    plain = ref.simulate(name, robot, ctrl.gains, reference, **kw)  # its own, where it has them
    return lib, plain, ctrl


def _paper_kw(duration):
    return dict(duration=duration, disturbance=absmc.paper_disturbance(0, 2),
                q0=np.array([0.1, 0.1]), substeps=4)


@pytest.mark.slow
def test_ten_second_paper_run_matches_the_plain_version():
    robot = absmc.load_robot("paper")
    _assert_same(*_both("ndo_absmc", robot, absmc.Gains.paper(), absmc.paper_reference(),
                        **_paper_kw(10.0)))


@pytest.mark.parametrize("name", ref.every_controller())
def test_paper_run_matches_the_plain_version_for_every_controller(name):
    robot = absmc.load_robot("paper")
    _assert_same(*_both(name, robot, absmc.Gains.paper(), absmc.paper_reference(),
                        **_paper_kw(2.0)))


def _ur5_case(robot_copy):
    robot = robot_copy("ur5")
    center = np.array([0.0, -1.0, 1.0, 0.0, 0.5, 0.0])
    reference = absmc.SinusoidReference(np.full(6, 0.2), 0.35 * np.pi, center=center)
    eta = tuple((3.0 * np.diag(robot.mass_matrix(center))) ** 2)  # as in test_ndo
    return robot, absmc.Gains(eta=eta), reference


@pytest.mark.parametrize("name", ref.every_controller())
def test_ur5_run_matches_the_plain_version(name, robot_copy):
    if name in ref.DIVERGING:
        pytest.skip(f"{name}: rounding grows in this disturbed run (reference_impl.DIVERGING)")
    robot, gains, reference = _ur5_case(robot_copy)
    lib, plain, ctrl = _both(name, robot, gains, reference, duration=1.0, substeps=2,
                       disturbance=absmc.paper_disturbance(0, 6), q0=reference(0.0)[0] + 0.05)
    _assert_same(lib, plain, ctrl)


@pytest.mark.parametrize("name", ref.every_controller())
def test_continuous_joints_match_the_plain_version(name, robot_copy):
    robot = robot_copy("double_pendulum_continuous")
    assert (robot.nq, robot.nv) == (4, 2) and not robot.is_vector_space
    reference = absmc.SinusoidReference(0.2, 0.35 * np.pi, robot=robot)
    q0 = robot.integrate(reference(0.0)[0], np.array([0.1, 0.1]))
    eta = tuple((3.0 * np.diag(robot.mass_matrix(q0))) ** 2)  # light links: softer η
    lib, plain, ctrl = _both(name, robot, absmc.Gains(eta=eta), reference, duration=1.0,
                       disturbance=absmc.paper_disturbance(0, 2), q0=q0)
    _assert_same(lib, plain, ctrl)
    np.testing.assert_allclose(np.hypot(lib.q[:, 0], lib.q[:, 1]), 1.0, atol=1e-12)


@pytest.mark.parametrize("name", ["paper", "ur5", "xarm7"])
def test_vector_space_models_integrate_and_differ_by_plain_addition(name, robot_copy):
    robot = robot_copy(name)
    assert robot.is_vector_space
    rng = np.random.default_rng(5)
    for _ in range(50):
        q, dv = rng.uniform(-4, 4, robot.nq), rng.uniform(-4, 4, robot.nv)
        np.testing.assert_array_equal(pin.integrate(robot.model, q, dv), q + dv)
        q1 = rng.uniform(-4, 4, robot.nq)
        np.testing.assert_array_equal(pin.difference(robot.model, q, q1), q1 - q)


def test_models_with_other_joints_are_not_vector_spaces(robot_copy):
    assert not robot_copy("kinova").is_vector_space  # continuous joints, nq ≠ nv


class SameLawPythonPath(absmc.NDOABSMC):
    """Overrides the law (calling the built-in one), which selects the python path."""

    compiled_law = None

    def law(self, z1, dz1, a_d, v, terms):
        return super().law(z1, dz1, a_d, v, terms)


class ForeignObserver(absmc.NonlinearDisturbanceObserver):
    """The NDO with its own update(): not run inside the kernel, but called."""

    def update(self, v, terms, tau_prev):
        return super().update(v, terms, tau_prev)


@pytest.mark.parametrize("make", [
    lambda r, g: SameLawPythonPath(r, g),
    lambda r, g: absmc.NDOABSMC(r, g, observer=ForeignObserver(g.eps, 1e-3)),
])
def test_python_path_computes_what_the_compiled_step_does(make):
    robot = absmc.load_robot("paper")
    gains = absmc.Gains.paper()
    kw = _paper_kw(1.0)
    fast = absmc.simulate(absmc.NDOABSMC(robot, gains), absmc.paper_reference(), **kw)
    generic = make(robot, gains)
    assert generic.path.name == "python"
    slow = absmc.simulate(generic, absmc.paper_reference(), **kw)
    for name in FIELDS:
        np.testing.assert_allclose(getattr(slow, name), getattr(fast, name), rtol=0, atol=TOL)


def test_inputs_of_any_array_like_give_the_same_torque(robot_copy):
    robot = robot_copy("ur5")
    rng = np.random.default_rng(8)
    x = rng.uniform(-1, 1, (5, 6))
    taus = []
    for convert in (lambda a: a.copy(), list, lambda a: np.asfortranarray(np.stack([a, a]))[0],
                    lambda a: np.repeat(a, 2)[::2]):
        ctrl = absmc.NDOABSMC(robot, absmc.Gains())
        ctrl.reset(x[0])
        taus.append([ctrl(*(convert(a) for a in x)) for _ in range(3)])
    for other in taus[1:]:
        np.testing.assert_array_equal(other, taus[0])
    ctrl = absmc.NDOABSMC(robot, absmc.Gains())
    ctrl.reset(x[0])
    tau = ctrl(*(np.round(a).astype(int) for a in x))  # integer arrays are converted
    ctrl.reset(x[0])
    np.testing.assert_array_equal(tau, ctrl(*(np.round(a) for a in x)))


def test_bad_input_leaves_the_state_untouched():
    robot = absmc.load_robot("paper")
    args = [np.array([0.1, 0.2]), np.array([0.3, -0.1]), np.zeros(2), np.zeros(2), np.zeros(2)]
    a, b = absmc.NDOABSMC(robot), absmc.NDOABSMC(robot)
    a.reset(args[0])
    b.reset(args[0])
    a(*args)
    b(*args)
    with pytest.raises(absmc.NonFiniteError):
        a(args[0], np.array([np.nan, 0.0]), *args[2:])
    with pytest.raises(absmc.ShapeError):
        a(args[0], args[1], np.zeros(3), *args[3:])
    np.testing.assert_array_equal(a(*args), b(*args))
    np.testing.assert_array_equal(a.D_hat, b.D_hat)
    np.testing.assert_array_equal(a.d_hat, b.d_hat)


@pytest.mark.parametrize("name", ["smc", "absmc", "ndo_absmc"])
def test_estimate_buffers_are_what_the_properties_say(name, robot_copy):
    robot = robot_copy("ur5")
    ctrl = absmc.make_controller(name, robot, absmc.Gains.for_robot(robot))
    rng = np.random.default_rng(3)
    x = rng.uniform(-0.5, 0.5, (5, 6))
    ctrl.reset(x[0])
    buffers = ctrl.estimate_buffers()
    for _ in range(4):
        tau = ctrl(*x)
        np.testing.assert_array_equal(ctrl.tau, tau)
        for buffer, value in zip(buffers, (ctrl.d_hat, ctrl.D_hat), strict=True):
            if value is None:
                assert buffer is None
            else:
                np.testing.assert_array_equal(buffer, value)
    assert all(b is None or np.any(b != 0) for b in buffers)  # they did move
