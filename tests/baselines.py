"""What the baselines' tests share: the UR5 sinusoid, a closed loop against its plain version,
and the same run on the native and the bindings paths."""

import numpy as np
import reference_impl as ref

import absmc


def sinusoid(robot):
    """The reference of the baselines' tests: 0.2 rad about home at 0.35π rad/s."""
    return absmc.SinusoidReference(np.full(robot.nv, 0.2), 0.35 * np.pi, center=robot.q_home)


def assert_plain_numbers(name, robot, fields=("q", "v", "tau")):
    """A 0.5 s native run of ``name`` has its plain NumPy version's numbers, to 1e-12."""
    ctrl = absmc.make_controller(name, robot)
    assert ctrl.path.name == "native", ctrl.path
    kw = dict(duration=0.5, q0=robot.q_home + 0.05, substeps=1)
    lib = absmc.simulate(ctrl, sinusoid(robot), **kw)
    plain = ref.simulate(name, robot, ctrl.gains, sinusoid(robot), **kw)
    for field in fields:
        if getattr(lib, field) is None or np.isnan(plain[field]).all():
            continue
        scale = max(1.0, np.abs(plain[field]).max())
        np.testing.assert_allclose(getattr(lib, field), plain[field], rtol=0,
                                   atol=1e-12 * scale, err_msg=field)
    return ctrl


def native_and_bindings(name, robot_copy, monkeypatch, fields):
    """The same 0.3 s UR5 run on both paths, equal to 1e-10; the two controllers."""
    robot = robot_copy("ur5")
    native = absmc.make_controller(name, robot)
    assert native.path.name == "native", native.path
    monkeypatch.setenv("ABSMC_NATIVE", "0")
    slow_robot = robot_copy("ur5")
    bindings = absmc.make_controller(name, slow_robot)
    assert bindings.path.name == "bindings", bindings.path
    kw = dict(duration=0.3, q0=robot.q_home + 0.05, substeps=1)
    a = absmc.simulate(native, sinusoid(robot), **kw)
    b = absmc.simulate(bindings, sinusoid(slow_robot), **kw)
    for field in fields:
        x, y = getattr(a, field), getattr(b, field)
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-10 * max(1.0, np.abs(y).max()),
                                   err_msg=field)
    return native, bindings
