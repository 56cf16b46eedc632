"""The loop, a user's law and the API's parts under hostile input (issue 21, items 7–20).

One test per class of fault: what the loop records is bounded in memory (a child process
under ``resource.setrlimit``); a law's or a user controller's τ that is no finite (nv,)
vector is refused, never broadcast or cast; a controller's fault ends the loop and the
report says it; a position margin that leaves a joint no range is refused; a controller
called while a call of it runs raises; periods equal to round-off are one; the error that
ended the loop survives a failing ``close()``; a plant, interface or controller lacking
what is called on it is named.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
import threading

import numpy as np
import pytest

import absmc
from absmc.errors import (
    ConcurrentCallError,
    ConfigurationError,
    NonFiniteError,
    ShapeError,
)
from absmc.loop import MAX_LOOP_PERIODS, SimulatedInterface, run_loop
from absmc.plants import PinocchioPlant

pytestmark = pytest.mark.filterwarnings("ignore:the control step runs in Python")

H = 2.0**-10  # a period exact in binary [s]
Q0 = np.array([0.1, 0.1])


class Arm:
    """A still 2-joint arm; ``fail_write``/``fail_close``: the exception those raise."""

    realtime = False

    def __init__(self, q=Q0, fail_write=None, fail_close=None, nan_from=None):
        self.q, self.nan_from = q, nan_from
        self.fail_write, self.fail_close = fail_write, fail_close
        self.reads, self.written, self.closed = 0, [], 0

    def read(self):
        self.reads += 1
        q = np.array(self.q, dtype=float)
        if self.nan_from is not None and self.reads > self.nan_from:
            q[1] = np.nan
        return q, np.zeros(2)

    def write(self, tau):
        if self.fail_write is not None:
            raise self.fail_write
        self.written.append(np.array(tau))

    def close(self):
        self.closed += 1
        if self.fail_close is not None:
            raise self.fail_close


class Returns:
    """A duck-typed controller (no absmc base class) returning ``tau`` every call."""

    dt = H

    def __init__(self, tau):
        self.tau = tau

    def reset(self, q0, v0=None):
        pass

    def __call__(self, q, v, q_d, v_d, a_d, tau_applied=None):
        return self.tau


def still(t):
    return Q0, np.zeros(2), np.zeros(2)


# ---------------------------------------------------------------- 7: bounded memory
CHILD = textwrap.dedent("""
    import resource, sys, time
    import numpy as np
    from absmc.errors import ConfigurationError
    from absmc.loop import MAX_LOOP_PERIODS, run_loop

    H = 2.0 ** -10

    class Ctrl:
        dt = H
        def reset(self, q0, v0=None): pass
        def __call__(self, q, v, q_d, v_d, a_d, tau_applied=None): return np.zeros(2)

    class Arm:
        realtime = False
        def __init__(self, stop_at=None): self.n, self.stop_at = 0, stop_at
        def read(self):
            self.n += 1
            if self.n == self.stop_at: raise KeyboardInterrupt
            return np.zeros(2), np.zeros(2)
        def write(self, tau): pass

    ref = lambda t: (np.zeros(2), np.zeros(2), np.zeros(2))
    def vm():  # the address space taken now [bytes]
        line = next(l for l in open("/proc/self/status") if l.startswith("VmSize"))
        return int(line.split()[1]) * 1024
    _, hard = resource.getrlimit(resource.RLIMIT_AS)
    resource.setrlimit(resource.RLIMIT_AS, (vm() + 256 * 2**20, hard))  # 256 MiB more
    resource.setrlimit(resource.RLIMIT_CPU, (60, resource.getrlimit(resource.RLIMIT_CPU)[1]))
    start = time.monotonic()
    try:
        run_loop(Ctrl(), ref, Arm(), duration=1e9, late_limit=10**9)
    except ConfigurationError as exc:
        assert "run it in parts" in str(exc), exc
    else:
        raise AssertionError("duration=1e9 ran")
    assert time.monotonic() - start < 1.0
    # the longest run allowed (1 GiB of record), stopped after 1000 periods: no 1 GiB taken
    try:
        run_loop(Ctrl(), ref, Arm(stop_at=1000), duration=MAX_LOOP_PERIODS * H, late_limit=10**9)
    except KeyboardInterrupt:
        pass
    report = run_loop(Ctrl(), ref, Arm(), duration=200_000 * H, late_limit=10**9)
    assert report.periods == 200_000, report
    print("ok", resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
""")


def test_what_the_loop_records_is_bounded_and_an_endless_duration_refused_at_once():
    res = subprocess.run([sys.executable, "-c", CHILD], capture_output=True, text=True,
                         timeout=240)
    assert res.returncode == 0, res.stderr[-2000:]
    assert res.stdout.startswith("ok")
    with pytest.raises(ConfigurationError, match=r"1.02e\+12 periods .* run it in parts"):
        run_loop(Returns(np.zeros(2)), still, Arm(), duration=1e9)
    assert MAX_LOOP_PERIODS * 16 <= 2**30


# ---------------------------------------------------------------- 7: a law's output
class ShapedLaw(absmc.SMC):
    """A user's law (python path) returning ``out``."""

    out = None

    def law(self, z1, dz1, a_d, v, terms):
        return self.out


class PlainLaw(absmc.Controller):
    """A user's law on the plain base class."""

    out = None

    def _reset_state(self):
        pass

    def law(self, z1, dz1, a_d, v, terms):
        return self.out


BAD_TORQUES = {
    "(3,)": np.zeros(3), "(2, 1)": np.zeros((2, 1)), "(1,)": np.zeros(1), "scalar": 1.0,
    "0-d array": np.array(2.0), "str": "12", "str array": np.array(["1", "2"]),
    "complex": np.array([1 + 1j, 2.0]), "bool": np.array([True, False]), "None": None,
    "ragged": [1.0, [2.0]], "objects": np.array([1.0, None], dtype=object),
}


@pytest.mark.parametrize("make", [ShapedLaw, PlainLaw], ids=["CompiledController", "Controller"])
@pytest.mark.parametrize("bad", BAD_TORQUES.values(), ids=BAD_TORQUES.keys())
def test_a_laws_torque_that_is_no_real_nv_vector_is_a_shape_error_naming_the_law(paper, make,
                                                                                  bad):
    ctrl = make(paper, absmc.Gains.paper())
    ctrl.out = bad
    ctrl.reset(Q0)
    with pytest.raises(ShapeError, match=rf"{make.__name__}\.law\(\) returned .*shape \(2,\)"):
        ctrl(Q0, np.zeros(2), Q0, np.zeros(2), np.zeros(2))
    with pytest.raises(ShapeError, match=r"\.law\(\) returned"):  # not numpy's ValueError
        absmc.simulate(ctrl, absmc.paper_reference(), duration=0.01)


@pytest.mark.parametrize("good", [[1, 2], np.array([1, 2]), np.array([1.0, 2.0], np.float32),
                                  (1.5, -2.5)])
def test_a_laws_real_vector_of_any_numeric_type_is_taken_as_floats(paper, good):
    ctrl = ShapedLaw(paper, absmc.Gains.paper())
    ctrl.out = good
    ctrl.reset(Q0)
    tau = ctrl(Q0, np.zeros(2), Q0, np.zeros(2), np.zeros(2))
    assert tau.dtype == np.float64 and tau.shape == (2,)
    np.testing.assert_array_equal(tau, np.asarray(good, dtype=float))


@pytest.mark.parametrize("bad, error", [(np.zeros(3), ShapeError), ("12", ShapeError),
                                        (np.array([1.0, np.nan]), NonFiniteError)])
def test_a_user_controllers_bad_torque_is_never_written_or_recorded(paper, bad, error):
    arm = Arm()
    with pytest.raises(error):
        run_loop(Returns(bad), still, arm, duration=10 * H)
    assert arm.written == [] and arm.closed == 1

    class Duck(absmc.SMC):  # an absmc subclass overriding the call itself
        def __call__(self, q, v, q_d, v_d, a_d, tau_applied=None):
            return bad

    with pytest.raises(error if error is ShapeError else absmc.DivergenceError):
        absmc.simulate(Duck(paper), absmc.paper_reference(), duration=0.01)


# ---------------------------------------------------------------- 9: a controller's fault
@pytest.mark.parametrize("arm, safety, cause, at", [
    (Arm(nan_from=9), absmc.Safety(hold_periods=5), "measurement not finite", 13),
    (Arm(q=[0.1, 3.2]), absmc.Safety(position_margin=0.1), "position limit reached", 0),
], ids=["nan reads from period 8", "past a position limit"])
def test_a_controller_fault_ends_the_loop_and_the_report_says_which_when_and_why(
        paper, arm, safety, cause, at):
    ctrl = absmc.NDOABSMC(paper, absmc.Gains.paper(), dt=1e-3, safety=safety)
    report = run_loop(ctrl, absmc.paper_reference(), arm, duration=0.05)
    assert ctrl.fault is not None and ctrl.fault.cause == cause
    assert report.fault is not None
    assert (report.fault.cause, report.fault.joint) == (ctrl.fault.cause, ctrl.fault.joint)
    assert report.fault.time == pytest.approx(at * 1e-3) == pytest.approx(ctrl.fault.time)
    assert report.periods == len(arm.written) == at + 1  # the fault period's τ is written
    np.testing.assert_array_equal(arm.written[-1], ctrl.tau)  # the layer's fault torque
    assert arm.closed == 1
    assert f"the controller's safety fault at t = {at * 1e-3:g} s" in report.text()
    assert cause in report.text() and "the loop stopped" in report.text()


# ---------------------------------------------------------------- 10: the position margin
def test_a_position_margin_that_leaves_a_joint_no_range_is_refused_naming_it(paper, ur5):
    with pytest.raises(ConfigurationError, match=r"position_margin = 100 rad leaves joint "
                                                 r"'joint1' no free range"):
        absmc.NDOABSMC(paper, safety=absmc.Safety(position_margin=100))
    half = (ur5.upper_position_limit - ur5.lower_position_limit) / 2  # elbow: π
    with pytest.raises(ConfigurationError, match="'elbow_joint'"):
        absmc.NDOABSMC(ur5, safety=absmc.Safety(position_margin=float(half[2])))
    absmc.NDOABSMC(ur5, safety=absmc.Safety(position_margin=float(half[2]) * 0.9))
    absmc.NDOABSMC(ur5, safety=absmc.Safety(position_margin=0.0))


# ---------------------------------------------------------------- 12: concurrent calls
class Gate:
    """Wraps a step so that the first call waits inside until released."""

    def __init__(self, step):
        self.step, self.inside, self.release = step, threading.Event(), threading.Event()

    def __call__(self, *args):
        self.inside.set()
        assert self.release.wait(10)
        return self.step(*args)


class GatedArray(Gate):
    """An array-like whose conversion, inside the controller's call, waits until released."""

    def __init__(self, values):
        super().__init__(lambda: np.array(values, dtype=float))

    def __array__(self, dtype=None, copy=None):
        return self()


def _second_call_while_first_waits(ctrl, gate, first_args=None):
    args = (Q0, np.zeros(2), Q0, np.zeros(2), np.zeros(2))
    first = threading.Thread(target=ctrl, args=args if first_args is None else first_args)
    first.start()
    assert gate.inside.wait(10)
    try:
        with pytest.raises(ConcurrentCallError, match="still running"):
            ctrl(*args)
    finally:
        gate.release.set()
        first.join(10)
    assert np.all(np.isfinite(ctrl(*args)))  # the flag is down again


@pytest.mark.parametrize("native", ["1", "0"], ids=["native", "bindings"])
def test_a_second_call_during_a_compiled_step_raises(monkeypatch, robot_copy, native):
    monkeypatch.setenv("ABSMC_NATIVE", native)
    ctrl = absmc.NDOABSMC(robot_copy("paper"), absmc.Gains.paper())
    ctrl.reset(Q0)
    assert ctrl.path.name != "python"
    gate = GatedArray(Q0)  # q_d as an array-like: converted inside the compiled step's call
    _second_call_while_first_waits(ctrl, gate, (Q0, np.zeros(2), gate, np.zeros(2), np.zeros(2)))


def test_a_second_call_during_a_python_law_raises(paper):
    class Waits(absmc.SMC):
        def law(self, z1, dz1, a_d, v, terms):
            return self.gate(z1, dz1, a_d, v, terms)

    ctrl = Waits(paper, absmc.Gains.paper())
    ctrl.gate = Gate(lambda *args: absmc.SMC.law(ctrl, *args))
    ctrl.reset(Q0)
    _second_call_while_first_waits(ctrl, ctrl.gate)


def test_four_threads_on_one_controller_are_refused_not_interleaved(ur5):
    ctrl = absmc.NDOABSMC(ur5)
    q, z = ur5.q_home.copy(), np.zeros(ur5.nv)
    ctrl.reset(q)
    errors, taus = [], []
    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)  # switch threads often, inside the calls too
    try:
        def work():
            for _ in range(1000):
                try:
                    taus.append(ctrl(q, z, q, z, z))
                except ConcurrentCallError as exc:
                    errors.append(exc)
        threads = [threading.Thread(target=work) for _ in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(60)
    finally:
        sys.setswitchinterval(interval)
    assert len(errors) + len(taus) == 4000
    assert errors, "no concurrent entry detected"
    assert all(np.all(np.isfinite(tau)) for tau in taus)


# ---------------------------------------------------------------- 18: periods to round-off
def test_periods_equal_to_round_off_are_one_and_different_ones_are_printed_in_full(paper):
    ctrl = absmc.NDOABSMC(paper, absmc.Gains.paper(), dt=0.0003)
    arm = SimulatedInterface(PinocchioPlant(paper.copy(), 0.1 * 0.003), Q0, realtime=False)
    assert run_loop(ctrl, absmc.paper_reference(), arm, duration=0.003).periods == 10
    result = absmc.simulate(ctrl, absmc.paper_reference(), duration=0.003,
                            plant=PinocchioPlant(paper.copy(), 0.1 * 0.003))
    assert len(result.t) == 11
    arm = SimulatedInterface(PinocchioPlant(paper.copy(), 0.0003000001), Q0, realtime=False)
    with pytest.raises(ConfigurationError, match=r"dt = 0\.0003000001 s differs from the "
                                                 r"loop period 0\.0003 s"):
        run_loop(ctrl, absmc.paper_reference(), arm, duration=0.003)


# ---------------------------------------------------------------- 19: close() that raises
@pytest.mark.parametrize("first", [OSError("bus error"), KeyboardInterrupt()],
                         ids=["write error", "ctrl-c"])
def test_the_error_that_ended_the_loop_survives_a_failing_close(first):
    arm = Arm(fail_write=first, fail_close=RuntimeError("close failed"))
    with pytest.raises(type(first)) as caught:
        run_loop(Returns(np.zeros(2)), still, arm, duration=10 * H)
    assert caught.value is first and arm.closed == 1
    assert isinstance(first.__context__, RuntimeError)  # the second, chained
    assert "then interface.close() raised RuntimeError: close failed" in first.__notes__


def test_a_failing_close_after_a_normal_end_or_a_fault_is_the_error(paper):
    arm = Arm(fail_close=RuntimeError("close failed"))
    with pytest.raises(RuntimeError, match="close failed"):
        run_loop(Returns(np.zeros(2)), still, arm, duration=10 * H)
    ctrl = absmc.NDOABSMC(paper, absmc.Gains.paper(), dt=1e-3, safety=absmc.Safety())
    arm = Arm(nan_from=2, fail_close=RuntimeError("close failed"))
    with pytest.raises(RuntimeError) as caught:
        run_loop(ctrl, absmc.paper_reference(), arm, duration=0.05)
    assert any("measurement not finite" in note for note in caught.value.__notes__)


# ---------------------------------------------------------------- 20: parts that lack methods
class NotAPlant:
    dt, nq, nv = 1e-3, 2, 2


@pytest.mark.parametrize("plant", [NotAPlant(), object(), "paper"])
def test_a_plant_that_is_no_plant_says_what_a_plant_provides(paper, plant):
    ctrl = absmc.NDOABSMC(paper, absmc.Gains.paper())
    with pytest.raises(ConfigurationError, match=r"absmc\.plants\.Plant .*advance\(tau\)"):
        absmc.simulate(ctrl, absmc.paper_reference(), duration=0.01, plant=plant)
    with pytest.raises(ConfigurationError, match=r"absmc\.plants\.Plant .*advance\(tau\)"):
        SimulatedInterface(plant, Q0)


def test_an_interface_or_controller_lacking_a_method_is_named_before_anything_runs(paper):
    class NoWrite:
        def read(self):
            raise AssertionError("read before the check")

    ctrl = absmc.NDOABSMC(paper, absmc.Gains.paper(), dt=H)
    with pytest.raises(ConfigurationError, match=r"interface\.write\(\).*NoWrite"):
        run_loop(ctrl, still, NoWrite(), duration=10 * H)
    with pytest.raises(ConfigurationError, match=r"controller\.reset"):
        run_loop(object(), still, Arm(), duration=10 * H, period=H)
    with pytest.raises(ConfigurationError, match=r"reference\(t\)"):
        run_loop(ctrl, None, Arm(), duration=10 * H)
    with pytest.raises(ConfigurationError, match="absmc.Controller"):
        absmc.simulate(Returns(np.zeros(2)), absmc.paper_reference(), duration=0.01)
