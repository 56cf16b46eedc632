"""Tests of absmc.loop: the fixed-rate loop over read()/write(), its lateness and its fault.

Exact counts are asserted only on an injected fake clock; the real paced runs assert what
does not depend on the machine's speed (periods run, tracking, ordered finite percentiles).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import absmc
from absmc.errors import ConfigurationError, NonFiniteError
from absmc.loop import SPIN_S, LoopFault, SimulatedInterface, run_loop
from absmc.plants import PinocchioPlant

H = 2.0**-10  # a period exact in binary [s]: fake times add up without rounding
Q0 = np.array([0.1, 0.1])  # the paper's initial state (docs/design.md §5)


class FakeTime:
    """A clock that moves only when slept on, or by ``tick`` [s] on each reading."""

    def __init__(self, tick: float = 0.0):
        self.now = 0.0
        self.tick = tick
        self.sleeps: list[float] = []

    def clock(self) -> float:
        self.now += self.tick
        return self.now

    def sleep(self, seconds: float) -> None:
        assert seconds > 0
        self.sleeps.append(seconds)
        self.now += seconds


class TimedController:
    """Takes ``cost(k)`` [s] of fake time on its k-th call after the last reset."""

    dt = H

    def __init__(self, fake: FakeTime, cost):
        self.fake, self.cost = fake, cost
        self.applied: list = []

    def reset(self, q0, v0) -> None:
        self.k = 0
        self.applied = []

    def __call__(self, q, v, q_d, v_d, a_d, tau_applied=None):
        self.fake.now += self.cost(self.k)
        self.k += 1
        self.applied.append(tau_applied)
        return np.full(2, float(self.k))


class FakeArm:
    """Records when each period read and wrote, on the fake clock."""

    def __init__(self, fake: FakeTime, **attributes):
        self.fake = fake
        self.reads: list[float] = []
        self.writes: list[float] = []
        self.closed = 0
        vars(self).update(attributes)

    def read(self):
        self.reads.append(self.fake.now)
        return np.zeros(2), np.zeros(2)

    def write(self, tau):
        self.writes.append(self.fake.now)

    def close(self):
        self.closed += 1


def zero_reference(t):
    return np.zeros(2), np.zeros(2), np.zeros(2)


def fake_run(cost, *, periods=20, late_limit=5, arm=None, **options):
    fake = FakeTime()
    arm = arm if arm is not None else FakeArm(fake)
    arm.fake = fake
    ctrl = TimedController(fake, cost)
    report = run_loop(ctrl, zero_reference, arm, duration=periods * H, late_limit=late_limit,
                      spin=0.0, clock=fake.clock, sleep=fake.sleep, **options)
    # the first read is the reset's, before the grid; the grid starts at the second, t0
    t0 = arm.reads[1]
    return report, arm, ctrl, np.array(arm.reads[1:]) - t0, np.array(arm.writes) - t0


# ---------------------------------------------------------------- lateness and the fault
def test_a_controller_of_one_and_a_half_periods_is_late_every_period_and_faulted_after_n():
    for limit in (1, 3, 5):
        report, arm, _, starts, ends = fake_run(lambda k: 1.5 * H, late_limit=limit)
        assert report.periods == report.late == report.max_consecutive_late == limit
        assert report.fault == LoopFault(time=(limit - 1) * H, joint=None, cause="late",
                                         count=limit)
        assert len(arm.writes) == limit  # it stopped after the period that tripped it
        np.testing.assert_array_equal(starts, 1.5 * H * np.arange(limit))  # back to back
        assert np.all(ends > H * np.arange(1, limit + 1))  # every one past its deadline
        assert arm.closed == 1
        assert f"{limit} late periods in a row" in report.text()


def test_late_every_other_period_is_never_faulted_with_a_limit_of_two():
    report, arm, _, starts, _ = fake_run(lambda k: 1.5 * H if k % 2 == 0 else 0.25 * H,
                                         periods=20, late_limit=2)
    assert report.fault is None
    assert report.periods == 20
    assert report.late == 10
    assert report.max_consecutive_late == 1
    assert arm.closed == 1
    # the late period's successor starts at once, the next one back on the grid
    np.testing.assert_array_equal(starts[0::2], H * np.arange(0, 20, 2))
    np.testing.assert_array_equal(starts[1::2], H * np.arange(0, 20, 2) + 1.5 * H)


def test_deadlines_are_absolute_periods_go_back_on_the_grid_after_late_ones():
    costs = {3: 1.5 * H, 7: 1.2 * H, 8: 1.7 * H, 12: 0.9 * H}

    report, _, _, starts, ends = fake_run(lambda k: costs.get(k, 0.1 * H), periods=20)
    late = ends > H * np.arange(1, 21)
    assert np.flatnonzero(late).tolist() == [3, 7, 8]
    assert report.late == 3 and report.max_consecutive_late == 2
    for k in range(1, 20):
        if late[k - 1]:
            assert starts[k] == ends[k - 1] > k * H  # at once, behind the grid
        else:
            assert starts[k] == k * H  # on the grid t0 + k h: no drift from the late ones
    # jitter is the start's delay behind the grid [µs]; compute is read to write
    assert report.jitter.max == pytest.approx(max(starts - H * np.arange(20)) * 1e6)
    assert report.compute.max == pytest.approx(1.7 * H * 1e6)


def test_the_wait_sleeps_until_spin_before_the_deadline_then_spins():
    fake = FakeTime(tick=2.0**-20)  # ~1 µs per reading of the clock
    arm = FakeArm(fake)
    report = run_loop(TimedController(fake, lambda k: 0.1 * H), zero_reference, arm,
                      duration=10 * H, clock=fake.clock, sleep=fake.sleep)
    assert report.periods == 10 and report.late == 0
    assert len(fake.sleeps) == 9  # one sleep per wait: the rest of each wait is spinning
    assert all(s < H - SPIN_S for s in fake.sleeps)
    assert 0 <= report.jitter.max < 3 * fake.tick * 1e6  # within a few readings of the grid
    starts = np.array(arm.reads[1:])
    assert np.all(np.abs(starts - (starts[0] + H * np.arange(10))) < 3 * fake.tick)


def test_an_unpaced_interface_runs_back_to_back_and_counts_periods_longer_than_h():
    report, arm, _, starts, ends = fake_run(lambda k: (1.5 if k in (2, 5) else 0.1) * H,
                                            periods=10, arm=FakeArm(None, realtime=False))
    assert not report.paced
    assert report.late == 2 and report.fault is None
    np.testing.assert_array_equal(starts[1:], ends[:-1])  # no wait at all
    assert report.jitter == (0.0, 0.0, 0.0, 0.0)
    assert "unpaced" in report.text()


# ---------------------------------------------------------------- what the controller is given
def test_the_interfaces_applied_torque_is_passed_from_the_second_period():
    applied = np.array([0.5, -0.5])
    report, _, ctrl, _, _ = fake_run(lambda k: 0.0, periods=4,
                                     arm=FakeArm(None, tau_applied=applied))
    assert report.periods == 4
    assert ctrl.applied[0] is None
    assert all(a is applied for a in ctrl.applied[1:])


def test_on_period_counts_in_the_periods_work():
    fake = FakeTime()
    calls = []

    def slow_record(k, t, q, v, tau):
        calls.append((k, t))
        fake.now += 1.5 * H

    arm = FakeArm(fake)
    report = run_loop(TimedController(fake, lambda k: 0.0), zero_reference, arm,
                      duration=10 * H, late_limit=3, on_period=slow_record, spin=0.0,
                      clock=fake.clock, sleep=fake.sleep)
    assert calls == [(0, 0.0), (1, H), (2, 2 * H)]
    assert report.fault.count == 3 and report.compute.max == 0.0


# ---------------------------------------------------------------- ends: Ctrl-C, errors
def test_keyboard_interrupt_from_write_closes_the_interface_and_propagates():
    fake = FakeTime()

    class Interrupted(FakeArm):
        def write(self, tau):
            if len(self.reads) == 4:
                raise KeyboardInterrupt

    arm = Interrupted(fake)
    with pytest.raises(KeyboardInterrupt):
        run_loop(TimedController(fake, lambda k: 0.0), zero_reference, arm, duration=10 * H,
                 spin=0.0, clock=fake.clock, sleep=fake.sleep)
    assert arm.closed == 1


def test_a_controller_error_ends_the_loop_with_the_interface_closed():
    robot = absmc.load_robot("paper")
    ctrl = absmc.NDOABSMC(robot, absmc.Gains.paper(), dt=1e-3)
    fake = FakeTime()

    class Glitch(FakeArm):
        def read(self):
            super().read()
            q = Q0.copy()
            if len(self.reads) == 3:
                q[1] = np.nan
            return q, np.zeros(2)

    arm = Glitch(fake)
    with pytest.raises(NonFiniteError):
        run_loop(ctrl, absmc.paper_reference(), arm, duration=0.01, spin=0.0, clock=fake.clock,
                 sleep=fake.sleep)
    assert arm.closed == 1
    assert len(arm.writes) == 1


@pytest.mark.parametrize("options, match", [
    ({"duration": 0.5 * H}, "at least one period"),
    ({"duration": math.inf}, "at least one period"),
    ({"late_limit": 0}, "late_limit"),
    ({"late_limit": True}, "late_limit"),
    ({"late_limit": 2.0}, "late_limit"),
    ({"spin": -1e-6}, "spin"),
    ({"period": 2 * H}, "controller's dt"),
])
def test_invalid_options_are_refused_before_anything_is_read(options, match):
    fake = FakeTime()
    arm = FakeArm(fake)
    options = {"duration": 10 * H} | options
    with pytest.raises(ConfigurationError, match=match):
        run_loop(TimedController(fake, lambda k: 0.0), zero_reference, arm, **options)
    assert arm.reads == [] and arm.closed == 0


def test_a_period_and_plant_of_different_rates_are_refused():
    robot = absmc.load_robot("paper")
    ctrl = absmc.NDOABSMC(robot, absmc.Gains.paper(), dt=1e-3)
    arm = SimulatedInterface(PinocchioPlant(robot.copy(), 2e-3), Q0)
    with pytest.raises(ConfigurationError, match="interface's dt"):
        run_loop(ctrl, absmc.paper_reference(), arm, duration=0.1)


def test_a_simulated_interface_starts_the_plant_at_q0_at_t_0():
    robot = absmc.load_robot("paper")
    d = absmc.paper_disturbance(seed=0)
    plant = PinocchioPlant(robot, 1e-3, disturbance=d)
    arm = SimulatedInterface(plant, Q0, [0.0, 0.5], periods=10)
    q, v = arm.read()
    np.testing.assert_array_equal(q, Q0)
    np.testing.assert_array_equal(v, [0.0, 0.5])
    np.testing.assert_array_equal(arm.tau_applied, [0.0, 0.0])
    # t = 0 again after the warm-up step
    np.testing.assert_allclose(plant.disturbance, d(0.0, Q0, np.array([0.0, 0.5])), atol=1e-12)
    q[0] = 7.0  # a copy: the loop may keep it
    assert plant.q[0] == Q0[0]


# ---------------------------------------------------------------- real, paced runs
@pytest.mark.parametrize("dt", [1e-3, 2e-3])
def test_a_paced_run_on_the_paper_arm_tracks_and_equals_the_simulation(dt):
    robot = absmc.load_robot("paper")
    ref = absmc.paper_reference()
    arm = SimulatedInterface(PinocchioPlant(robot.copy(), dt, substeps=2), Q0)
    ctrl = absmc.NDOABSMC(robot, absmc.Gains.paper(), dt=dt)
    # no fault on a busy machine: this test is about the loop's numbers, not its speed
    report = run_loop(ctrl, ref, arm, duration=0.2, late_limit=10**6)
    assert report.periods == round(0.2 / dt) and report.fault is None and report.paced
    for p in (report.jitter, report.compute):
        assert all(math.isfinite(x) for x in p)
        assert 0 <= p.p50 <= p.p90 <= p.p99 <= p.max
    z1 = arm.plant.q - ref(0.2)[0]
    assert np.max(np.abs(z1)) < 0.5 * np.max(np.abs(Q0 - ref(0.0)[0]))  # 0.1 rad at t = 0
    # the loop gives the controller what absmc.simulate does: the same run
    sim = absmc.simulate(absmc.NDOABSMC(robot, absmc.Gains.paper(), dt=dt), ref, q0=Q0,
                         duration=0.2, plant=PinocchioPlant(robot.copy(), dt, substeps=2))
    np.testing.assert_allclose(arm.plant.q, sim.q[-1], rtol=0, atol=1e-12)
    np.testing.assert_allclose(arm.plant.v, sim.v[-1], rtol=0, atol=1e-12)
    lines = report.text().splitlines()
    assert len(lines) == 2
    assert lines[0].startswith(f"{1 / dt / 1e3:g} kHz loop" if dt < 2e-3 else "500 Hz loop")
    assert f"{report.periods} periods: jitter p50" in lines[0]


def test_an_unpaced_simulated_run_is_the_same_run():
    robot = absmc.load_robot("paper")
    ref = absmc.paper_reference()
    paced = SimulatedInterface(PinocchioPlant(robot.copy(), 1e-3, substeps=2), Q0)
    fast = SimulatedInterface(PinocchioPlant(robot.copy(), 1e-3, substeps=2), Q0,
                              realtime=False)
    for arm in (paced, fast):
        run_loop(absmc.NDOABSMC(robot, absmc.Gains.paper()), ref, arm, duration=0.05,
                 late_limit=10**6)
    np.testing.assert_array_equal(paced.plant.q, fast.plant.q)
