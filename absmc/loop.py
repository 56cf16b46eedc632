"""A fixed-rate control loop over a robot's two-method interface: read the state, write τ.

This is the shape of a robot SDK's torque-control callback: once per period h the loop
reads the measured state, asks the controller for τ (its safety layer, when it has one,
runs inside that call: :class:`absmc.safety.Safety`) and writes it. Periods start on the
absolute grid t0 + k·h, so they do not drift. The loop
measures each period's start jitter (actual start − scheduled start) and compute time
(read, reference, control and write), counts late periods (work ended after the period's
deadline t0 + (k+1)·h) and stops with a :class:`LoopFault` after ``late_limit`` late periods
in a row. The controller is the same object :func:`absmc.simulate` runs
(docs/design.md §9): reset once from the first measurement, then called once per period.

Wiring to a vendor SDK takes a class with ``read()`` and ``write()`` (no SDK is a
dependency of absmc; ``vendor`` below stands for yours)::

    class MyArm:
        def __init__(self, host):
            self.arm = vendor.connect(host)
            self.arm.enable_torque_mode()

        def read(self):                       # measured q [rad], q̇ [rad/s]
            s = self.arm.get_joint_state()
            return np.asarray(s.position), np.asarray(s.velocity)

        def write(self, tau):                 # τ [N·m], held by the drives until the next write
            self.arm.set_joint_torques(tau.tolist())

        def close(self):                      # called on every exit: end, fault, error, Ctrl-C
            self.arm.hold_position()

    ctrl = absmc.NDOABSMC(absmc.load_robot("arm.urdf"), dt=1e-3)
    report = absmc.loop.run_loop(ctrl, ref, MyArm("192.168.1.10"), duration=30.0)
    print(report.text())                      # jitter and compute percentiles, late periods

An SDK that calls *you* once per period (a callback) has its own clock; there, call the
controller in the callback as the README's loop does, and this module's
:class:`SimulatedInterface` serves for rehearsing the timing on the desk.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple, Protocol

import numpy as np

from absmc.errors import ConfigurationError

if TYPE_CHECKING:
    from absmc.controllers.base import Controller
    from absmc.plants.base import Plant
    from absmc.references import Reference

#: The last part of each wait [s] spent spinning on the clock instead of sleeping: it
#: covers the operating system's wake-up latency (timer slack, about 50–100 µs on Linux).
SPIN_S = 200e-6


class RobotInterface(Protocol):
    """What the loop needs of a robot: read the measured state, write a torque.

    Optional attributes the loop uses when present:

    - ``close()``: called once when the loop ends, however it ends.
    - ``tau_applied``: the torque (nv,) [N·m] the actuators really applied over the last
      period (after their own limits); the controller's observer then books it instead of
      the commanded τ.
    - ``realtime``: ``False`` to run the periods back to back instead of at wall-clock rate.
    - ``dt``: the interface's own period [s]; it must equal the loop's.
    """

    def read(self) -> tuple[np.ndarray, np.ndarray]:
        """The measured state now: q (nq,) and q̇ (nv,), in the controller's coordinates."""

    def write(self, tau: np.ndarray) -> None:
        """Command the joint torque τ (nv,) [N·m], to be held until the next write."""


class SimulatedInterface:
    """A :class:`~absmc.plants.Plant` behind the :class:`RobotInterface`.

    ``write`` advances the plant by one period under τ, so simulated time runs at the rate
    the loop calls it; pacing is the loop's job (``realtime`` only tells it whether to).
    The plant is reset at (q0, q̇0) here, advanced once under zero torque (so that its
    first step's one-off costs, such as compiling, fall outside the loop), reset again, and
    its disturbance at t = 0 evaluated (which samples the first block of its time-only
    part ahead, docs/design.md §9).

    Args:
        plant: The simulated arm, its period ``plant.dt`` the loop's.
        q0: Initial configuration (nq,).
        v0: Initial velocity (nv,) [rad/s]; zero by default.
        periods: The run's length in periods, when known (the plant may prepare for them).
        realtime: ``True``: the loop paces the periods at wall-clock rate (jitter and
            lateness as on a robot); ``False``: back to back, as fast as they run.

    Raises:
        ShapeError, NonFiniteError: q0 or q̇0 is not a finite vector of its size.
    """

    def __init__(self, plant: Plant, q0, v0=None, *, periods: int | None = None,
                 realtime: bool = True):
        v0 = np.zeros(plant.nv) if v0 is None else v0
        plant.reset(q0, v0, periods=periods)
        plant.advance(np.zeros(plant.nv))
        plant.reset(q0, v0, periods=periods)
        plant.disturbance  # noqa: B018 -- evaluated once per sample; the first is done here
        self.plant = plant
        self.dt = plant.dt
        self.realtime = bool(realtime)

    def read(self) -> tuple[np.ndarray, np.ndarray]:
        """Copies of the plant's q (nq,) and q̇ (nv,) now."""
        return self.plant.q.copy(), self.plant.v.copy()

    def write(self, tau: np.ndarray) -> None:
        """Hold τ (nv,) [N·m] over one period: the plant advances by ``dt``.

        Raises:
            DivergenceError: The plant's state became non-finite or left its bounds.
        """
        self.plant.advance(tau)

    @property
    def tau_applied(self) -> np.ndarray:
        """The torque the plant applied over the last period (nv,) [N·m], after its limits."""
        return self.plant.tau_applied


class LoopFault(NamedTuple):
    """Why the loop stopped early: a :class:`absmc.safety.SafetyFault`'s fields, and a count.

    Attributes:
        time: Loop time t = k·h [s] of the period that tripped the fault.
        joint: The joint concerned: ``None``, a timing fault concerns none.
        cause: ``"late"``: ``count`` periods in a row ended after their deadline.
        count: Consecutive late periods when the loop stopped (its ``late_limit``).
    """

    time: float
    joint: str | None
    cause: str
    count: int

    def __str__(self) -> str:
        return f"{self.count} late periods in a row, the last at t = {self.time:.6g} s"


class Percentiles(NamedTuple):
    """p50, p90, p99 and the maximum of a per-period time, in [µs]."""

    p50: float
    p90: float
    p99: float
    max: float

    @classmethod
    def of(cls, seconds: np.ndarray) -> Percentiles:
        """The percentiles of ``seconds`` (one or more values [s]) in [µs]."""
        p50, p90, p99, top = np.percentile(seconds, [50, 90, 99, 100]) * 1e6
        return cls(float(p50), float(p90), float(p99), float(top))


@dataclass(frozen=True)
class LoopReport:
    """What a :func:`run_loop` measured.

    Attributes:
        period: The loop period h [s].
        periods: Periods run (the last one included when a fault stopped the loop).
        late: Periods whose work ended after their deadline.
        max_consecutive_late: The longest run of late periods.
        jitter: Start jitter (actual − scheduled start) percentiles [µs]; zeros when the
            periods ran back to back (``paced`` False).
        compute: Read + reference + control + write time percentiles [µs].
        fault: Why the loop stopped early, or ``None`` when it ran the whole duration.
        paced: Whether the periods were paced at wall-clock rate.
    """

    period: float
    periods: int
    late: int
    max_consecutive_late: int
    jitter: Percentiles
    compute: Percentiles
    fault: LoopFault | None
    paced: bool

    def text(self) -> str:
        """Two or three lines for a terminal: rate, jitter, compute, late periods, fault."""
        hz = 1.0 / self.period
        rate = f"{hz / 1e3:.4g} kHz" if hz >= 1e3 else f"{hz:.4g} Hz"
        j, c = self.jitter, self.compute
        timing = (f"jitter p50 {j.p50:.0f} µs, p90 {j.p90:.0f} µs, p99 {j.p99:.0f} µs, "
                  f"max {j.max:.0f} µs" if self.paced else "unpaced (back to back)")
        lines = [f"{rate} loop, {self.periods} periods: {timing}",
                 f"compute p50 {c.p50:.0f} µs, p99 {c.p99:.0f} µs, max {c.max:.0f} µs; "
                 f"{self.late} late (at most {self.max_consecutive_late} in a row)"]
        if self.fault is not None:
            lines.append(f"fault: {self.fault}; the loop stopped")
        return "\n".join(lines)


def run_loop(
    controller: Controller,
    reference: Reference,
    interface: RobotInterface,
    *,
    duration: float,
    late_limit: int = 5,
    period: float | None = None,
    on_period: Callable[[int, float, np.ndarray, np.ndarray, np.ndarray], None] | None = None,
    spin: float = SPIN_S,
    clock: Callable[[], float] = time.perf_counter,
    sleep: Callable[[float], None] = time.sleep,
) -> LoopReport:
    """Run ``controller`` on ``interface`` at a fixed period for ``duration``.

    First the controller is reset at the first measurement, called once there (so that
    one-off costs of a first call, such as compiling its kernels, fall before the first
    period; nothing is written) and reset again. Then period k = 0 … N − 1,
    N = round(duration / h), starts at t0 + k·h and does: read (q, q̇); the reference at
    t = k·h; τ = controller(…, tau_applied=), given the interface's ``tau_applied`` from
    k = 1 on when it has one; write τ; ``on_period(k, t, q, q̇, τ)`` when given. Then it
    sleeps until ``spin`` before the next start and spins on ``clock`` for the rest. A
    period whose work (``on_period`` included) ends after t0 + (k+1)·h is late; the next
    one then starts at once, and the grid is kept: deadlines are absolute, so a loop that
    falls behind catches up rather than drifts.

    Args:
        controller: A :class:`~absmc.controllers.Controller` (``reset(q0, v0)``,
            ``ctrl(q, v, q_d, v_d, a_d, tau_applied=None) -> τ``).
        reference: ``reference(t) -> (q_d, q̇_d, q̈_d)``, t in [s] from the first period.
        interface: The robot: ``read()``, ``write(tau)``, optionally ``close()``,
            ``tau_applied``, ``realtime`` and ``dt`` (:class:`RobotInterface`).
        duration: Run length [s].
        late_limit: Late periods in a row that stop the loop with a fault (≥ 1).
        period: h [s]; the controller's ``dt`` by default, and it must equal it.
        on_period: Called after each write, e.g. to record; its time counts in the period's
            work (lateness), not in the compute time.
        spin: The last part of each wait spent spinning on the clock [s] (≥ 0).
        clock: Monotonic time [s].
        sleep: ``sleep(seconds)``.

    Returns:
        The report: periods, late counts, jitter and compute percentiles, the fault.

    Raises:
        ConfigurationError: Period, duration, ``late_limit`` or ``spin`` not valid, or the
            interface's ``dt`` differs from the period.
        KeyboardInterrupt: Re-raised after the interface is closed.

    Any exception of the controller or the interface (an
    :class:`~absmc.errors.AbsmcError` such as a ``DivergenceError``) ends the loop and
    propagates; the interface's ``close()`` is called on every exit.
    """
    h = _period(controller, interface, period)
    if not (math.isfinite(duration) and duration >= h):
        raise ConfigurationError(f"duration = {duration!r} must be finite and at least one "
                                 f"period ({h:g} s)")
    if isinstance(late_limit, bool) or not isinstance(late_limit, int) or late_limit < 1:
        raise ConfigurationError(f"late_limit = {late_limit!r} must be a whole number ≥ 1")
    if not (math.isfinite(spin) and spin >= 0):
        raise ConfigurationError(f"spin = {spin!r} must be a finite number ≥ 0 [s]")
    n = round(duration / h)
    paced = bool(getattr(interface, "realtime", True))
    reports_applied = hasattr(interface, "tau_applied")
    jitter, compute = np.zeros(n), np.zeros(n)
    late = in_a_row = worst = 0
    fault = None
    try:
        q, v = interface.read()
        q_d, v_d, a_d = reference(0.0)
        controller.reset(q, v)
        controller(q, v, q_d, v_d, a_d)  # warm-up: a first call's one-off costs
        controller.reset(q, v)
        t0 = clock()
        for k in range(n):
            scheduled = t0 + k * h
            if paced:
                _wait(scheduled, clock, sleep, spin)
            start = clock()
            if not paced:
                scheduled = start
            t = k * h
            q, v = interface.read()
            q_d, v_d, a_d = reference(t)
            applied = interface.tau_applied if reports_applied and k else None
            tau = controller(q, v, q_d, v_d, a_d, tau_applied=applied)
            interface.write(tau)
            end = clock()
            if on_period is not None:
                on_period(k, t, q, v, tau)
                done = clock()
            else:
                done = end
            jitter[k], compute[k] = start - scheduled, end - start
            if done > scheduled + h:
                late += 1
                in_a_row += 1
                worst = max(worst, in_a_row)
                if in_a_row >= late_limit:
                    fault = LoopFault(time=t, joint=None, cause="late", count=in_a_row)
                    break
            else:
                in_a_row = 0
    finally:
        close = getattr(interface, "close", None)
        if close is not None:
            close()
    periods = k + 1
    return LoopReport(period=h, periods=periods, late=late, max_consecutive_late=worst,
                      jitter=Percentiles.of(jitter[:periods]),
                      compute=Percentiles.of(compute[:periods]), fault=fault, paced=paced)


def _period(controller, interface, period: float | None) -> float:
    """The loop period h [s]: ``period`` or the controller's dt, checked against both."""
    dt = getattr(controller, "dt", None)
    h = dt if period is None else period
    if h is None or not (math.isfinite(h) and h > 0):
        raise ConfigurationError(f"loop period = {h!r} must be a finite number > 0 [s] "
                                 "(give period= for a controller without dt)")
    for owner, value in (("controller", dt), ("interface", getattr(interface, "dt", None))):
        if value is not None and value != h:
            raise ConfigurationError(f"the {owner}'s dt = {value:g} s differs from the loop "
                                     f"period {h:g} s")
    return float(h)


def _wait(deadline: float, clock: Callable[[], float], sleep: Callable[[float], None],
          spin: float) -> None:
    """Return at ``clock() ≥ deadline``: sleep until ``spin`` before it, then spin."""
    while True:
        left = deadline - clock()
        if left <= 0:
            return
        if left > spin:
            sleep(left - spin)
