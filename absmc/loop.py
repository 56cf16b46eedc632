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

from absmc.errors import ConfigurationError, NonFiniteError

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from absmc.controllers.base import Controller
    from absmc.plants.base import Plant
    from absmc.references import Reference

__all__ = ["SPIN_S", "LoopFault", "LoopReport", "Percentiles", "RobotInterface",
           "SimulatedInterface", "run_loop"]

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
    - ``tau_measured``: the torque (nv,) [N·m] the drives exert now, as measured (a
      joint-torque sensor's reading); read once, before the first period, an absmc
      controller's safety layer starts its rate limit from it (bumpless start,
      docs/design.md §8.5). Without it, from the model's C q̇ + G at the first measurement.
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
        ConfigurationError: ``plant`` is not an :class:`absmc.plants.Plant`.
    """

    def __init__(self, plant: Plant, q0: ArrayLike, v0: ArrayLike | None = None, *,
                 periods: int | None = None, realtime: bool = True) -> None:
        from absmc.plants.base import Plant

        if not isinstance(plant, Plant):
            raise ConfigurationError(
                f"plant = {type(plant).__name__} object: a SimulatedInterface runs an "
                "absmc.plants.Plant (a subclass providing dt, nq, nv, effort_limit, "
                "reset(q0, v0, periods=), advance(tau), q, v and tau_applied; "
                "absmc.plants.PinocchioPlant(robot, dt) for an absmc.Robot)")
        v0 = np.zeros(plant.nv) if v0 is None else v0
        plant.reset(q0, v0, periods=periods)
        plant.advance(np.zeros(plant.nv))
        plant.reset(q0, v0, periods=periods)
        plant.disturbance  # noqa: B018 -- evaluated once per sample; the first is done here
        self.plant = plant
        self.dt = plant.dt
        self.realtime = bool(realtime)
        self._written = False

    def read(self) -> tuple[np.ndarray, np.ndarray]:
        """Copies of the plant's q (nq,) and q̇ (nv,) now."""
        return self.plant.q.copy(), self.plant.v.copy()

    def write(self, tau: np.ndarray) -> None:
        """Hold τ (nv,) [N·m] over one period: the plant advances by ``dt``.

        Raises:
            DivergenceError: The plant's state became non-finite or left its bounds.
        """
        self._written = True
        self.plant.advance(tau)

    @property
    def tau_applied(self) -> np.ndarray:
        """The torque the plant applied over the last period (nv,) [N·m], after its limits."""
        return self.plant.tau_applied

    @property
    def tau_measured(self) -> np.ndarray | None:
        """The torque (nv,) [N·m] the drives exert now: the last applied, or the held one.

        Before the first write, the torque that holds the plant's start state
        (:meth:`~absmc.plants.Plant.holding_torque`).
        """
        return self.plant.tau_applied if self._written else self.plant.holding_torque()


class LoopFault(NamedTuple):
    """Why the loop stopped early: a :class:`absmc.safety.SafetyFault`'s fields, and a count.

    Attributes:
        time: Loop time t = k·h [s] of the period that tripped the fault (a controller's
            fault: its :attr:`SafetyFault.time`, the same).
        joint: The joint concerned: ``None``, a timing fault concerns none.
        cause: ``"late"``: ``count`` periods in a row ended after their deadline; else the
            cause of the controller's own fault (:data:`absmc.safety.FAULT_CAUSES`), after
            which the loop stops too.
        count: Consecutive late periods when the loop stopped (its ``late_limit`` for a
            ``"late"`` fault).
    """

    time: float
    joint: str | None
    cause: str
    count: int

    def __str__(self) -> str:
        if self.cause == "late":
            return f"{self.count} late periods in a row, the last at t = {self.time:.6g} s"
        joint = "" if self.joint is None else f", joint {self.joint!r}"
        return f"the controller's safety fault at t = {self.time:.6g} s{joint}: {self.cause}"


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
    falls behind catches up rather than drifts. An absmc controller that reports a fault
    (its :attr:`~absmc.controllers.Controller.fault` is not ``None``) ends the loop after
    that period's write, as ``late_limit`` late periods in a row do; the report's
    ``fault`` says which, when and why.

    Args:
        controller: A :class:`~absmc.controllers.Controller` (``reset(q0, v0)``,
            ``ctrl(q, v, q_d, v_d, a_d, tau_applied=None) -> τ``).
        reference: ``reference(t) -> (q_d, q̇_d, q̈_d)``, t in [s] from the first period.
        interface: The robot: ``read()``, ``write(tau)``, optionally ``close()``,
            ``tau_applied``, ``realtime`` and ``dt`` (:class:`RobotInterface`).
        duration: Run length [s], at most :data:`MAX_LOOP_PERIODS` periods.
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
        ConfigurationError: Period, duration, ``late_limit`` or ``spin`` not valid, the
            interface's ``dt`` differs from the period, or the controller or the interface
            lacks a method the loop calls.
        ShapeError, NonFiniteError: A controller that is not an absmc
            :class:`~absmc.controllers.Controller` returned a τ that is not a finite vector
            of the measured q̇'s size (it is not written).
        KeyboardInterrupt: Re-raised after the interface is closed.

    Any exception of the controller or the interface (an
    :class:`~absmc.errors.AbsmcError` such as a ``DivergenceError``) ends the loop and
    propagates; the interface's ``close()`` is called on every exit. When ``close()`` itself
    raises after such an exception, the first one propagates, noted with the second (its
    ``__context__``); after a normal end, the error of ``close()`` propagates.
    """
    h, n = _checked_options(controller, reference, interface, duration, late_limit, period,
                            on_period, spin)
    paced = bool(getattr(interface, "realtime", True))
    record = _Timings()
    try:
        periods, late, worst, fault = _periods(controller, reference, interface, h, n, paced,
                                               late_limit, on_period, spin, clock, sleep,
                                               record)
    except BaseException as first:
        _close(interface, first)
        raise
    _close_at_end(interface, fault)
    jitter, compute = record.percentiles(periods)
    return LoopReport(period=h, periods=periods, late=late, max_consecutive_late=worst,
                      jitter=jitter, compute=compute, fault=fault, paced=paced)


def _periods(controller, reference, interface, h: float, n: int, paced: bool,
             late_limit: int, on_period, spin: float, clock, sleep,
             record: _Timings) -> tuple[int, int, int, LoopFault | None]:
    """The loop of :func:`run_loop`: (periods run, late, most late in a row, the fault)."""
    from absmc.controllers.base import Controller

    reports_applied = hasattr(interface, "tau_applied")
    ours = isinstance(controller, Controller)  # it declares its fault (None by default)
    checked = _torque_check(controller)
    late = in_a_row = worst = 0
    q, v = interface.read()
    q_d, v_d, a_d = reference(0.0)
    start = {"tau0": interface.tau_measured} if (
        ours and hasattr(interface, "tau_measured")) else {}
    controller.reset(q, v, **start)
    controller(q, v, q_d, v_d, a_d)  # warm-up: a first call's one-off costs
    controller.reset(q, v, **start)
    t0 = clock()
    for k in range(n):
        i = k % _BLOCK
        if i == 0:
            jitter, compute = record.block()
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
        if checked is not None:
            tau = checked(tau, v)
        interface.write(tau)
        end = clock()
        if on_period is not None:
            on_period(k, t, q, v, tau)
            done = clock()
        else:
            done = end
        jitter[i], compute[i] = start - scheduled, end - start
        if done > scheduled + h:
            late += 1
            in_a_row += 1
            worst = max(worst, in_a_row)
            if in_a_row >= late_limit:
                return k + 1, late, worst, LoopFault(t, None, "late", in_a_row)
        else:
            in_a_row = 0
        if ours and controller.fault is not None:  # a SafetyFault
            fault = controller.fault
            return k + 1, late, worst, LoopFault(fault.time, fault.joint, fault.cause, in_a_row)
    return n, late, worst, None


#: The most periods one :func:`run_loop` runs: its timing record (start jitter and compute
#: time, 16 bytes a period) takes at most 1 GiB; 18.6 h at 1 kHz. Run a longer one in parts.
MAX_LOOP_PERIODS = 2**26
#: Periods per block of the timing record: a block is allocated when the loop reaches it.
_BLOCK = 2**16


class _Timings:
    """Each period's start jitter and compute time [s], in blocks allocated as it runs."""

    def __init__(self):
        self.jitter: list[np.ndarray] = []
        self.compute: list[np.ndarray] = []

    def block(self) -> tuple[np.ndarray, np.ndarray]:
        """Room for the next :data:`_BLOCK` periods: (jitter, compute) [s]."""
        self.jitter.append(np.empty(_BLOCK))
        self.compute.append(np.empty(_BLOCK))
        return self.jitter[-1], self.compute[-1]

    def percentiles(self, periods: int) -> tuple[Percentiles, Percentiles]:
        """The jitter and compute percentiles [µs] of the first ``periods`` periods."""
        out = []
        for blocks in (self.jitter, self.compute):
            out.append(Percentiles.of(np.concatenate(blocks)[:periods]))
            blocks.clear()
        return out[0], out[1]


def _checked_options(controller, reference, interface, duration, late_limit, period,
                     on_period, spin) -> tuple[float, int]:
    """The loop period h [s] and the number of periods, or a ConfigurationError."""
    _check_parts(controller, reference, interface, on_period)
    h = _period(controller, interface, period)
    if not (_is_real(duration) and math.isfinite(duration) and duration >= h):
        raise ConfigurationError(f"duration = {duration!r} must be finite and at least one "
                                 f"period ({h:g} s)")
    if isinstance(late_limit, bool) or not isinstance(late_limit, int) or late_limit < 1:
        raise ConfigurationError(f"late_limit = {late_limit!r} must be a whole number ≥ 1")
    if not (_is_real(spin) and math.isfinite(spin) and spin >= 0):
        raise ConfigurationError(f"spin = {spin!r} must be a finite number ≥ 0 [s]")
    n = round(duration / h)
    if n > MAX_LOOP_PERIODS:
        raise ConfigurationError(
            f"duration = {duration:g} s is {n:.3g} periods of {h:g} s: one run_loop runs at "
            f"most {MAX_LOOP_PERIODS:.3g} ({MAX_LOOP_PERIODS * h / 3600:.3g} h at this rate; "
            "its timing record takes 16 bytes a period); run it in parts")
    return h, n


def _check_parts(controller, reference, interface, on_period) -> None:
    """A ConfigurationError when an argument lacks what the loop calls on it."""
    lacks = [f"interface.{name}()" for name in ("read", "write")
             if not callable(getattr(interface, name, None))]
    close = getattr(interface, "close", None)
    if close is not None and not callable(close):
        lacks.append("a callable interface.close (or none)")
    if not (callable(controller) and callable(getattr(controller, "reset", None))):
        lacks.append("controller.reset(q0, v0) and controller(q, v, q_d, v_d, a_d, "
                     "tau_applied=None) -> τ")
    if not callable(reference):
        lacks.append("reference(t) -> (q_d, q̇_d, q̈_d)")
    if on_period is not None and not callable(on_period):
        lacks.append("on_period(k, t, q, q̇, τ) (or None)")
    if lacks:
        raise ConfigurationError(
            f"run_loop needs {'; '.join(lacks)} (absmc.loop.RobotInterface, absmc.Controller); "
            f"got controller {type(controller).__name__}, interface {type(interface).__name__}")


def _is_real(value) -> bool:
    """Whether ``value`` is a real number (not a bool, not a string)."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
        value, (bool, np.bool_))


def same_period(a: float, b: float) -> bool:
    """Whether two periods [s] are one: equal to round-off (relative 1e-9; 0.1 · 0.003)."""
    return math.isclose(a, b, rel_tol=1e-9, abs_tol=0.0)


def _period(controller, interface, period: float | None) -> float:
    """The loop period h [s]: ``period`` or the controller's dt, checked against both."""
    dt = getattr(controller, "dt", None)
    h = dt if period is None else period
    if h is None or not (_is_real(h) and math.isfinite(h) and h > 0):
        raise ConfigurationError(f"loop period = {h!r} must be a finite number > 0 [s] "
                                 "(give period= for a controller without dt)")
    for owner, value in (("controller", dt), ("interface", getattr(interface, "dt", None))):
        if value is not None and not (_is_real(value) and same_period(value, h)):
            raise ConfigurationError(f"the {owner}'s dt = {value!r} s differs from the loop "
                                     f"period {h!r} s")
    return float(h)


def _close_at_end(interface, fault: LoopFault | None) -> None:
    """Call ``interface.close()`` after a normal end or a fault; its error propagates.

    The error then gets a note naming ``fault``, when the loop had stopped on one.
    """
    try:
        _close(interface, None)
    except BaseException as error:
        if fault is not None:
            error.add_note(f"the loop had stopped on a fault: {fault}")
        raise


def _torque_check(controller) -> Callable | None:
    """``check(tau, v) -> τ`` for a controller absmc does not vouch for, else ``None``.

    An absmc :class:`~absmc.controllers.Controller` returns a finite (nv,) float vector or
    raises; another object's τ is checked before it is written: a real vector of q̇'s
    size (ShapeError), finite (NonFiniteError).
    """
    from absmc.controllers.base import CompiledController, Controller, checked_torque

    if type(controller).__call__ in (Controller.__call__, CompiledController.__call__):
        return None

    def check(tau, v) -> np.ndarray:
        tau = checked_torque(tau, np.size(v), controller, "()")
        if not np.all(np.isfinite(tau)):
            i = int(np.flatnonzero(~np.isfinite(tau))[0])
            raise NonFiniteError(f"{type(controller).__name__}() returned τ[{i}] = {tau[i]}: "
                                 "not written; a torque must be finite")
        return tau
    return check


def _close(interface, first: BaseException | None) -> None:
    """Call ``interface.close()`` (when it has one) as the loop ends.

    Args:
        interface: The robot.
        first: The exception that ended the loop, or ``None``. An error of ``close()`` then
            does not replace it: ``first`` gets a note naming it and, unless it has one
            already, it as its ``__context__``; the caller re-raises ``first``. Without
            ``first``, the error of ``close()`` propagates.
    """
    close = getattr(interface, "close", None)
    if close is None:
        return
    try:
        close()
    except BaseException as second:
        if first is None:
            raise
        first.add_note(f"then interface.close() raised {type(second).__name__}: {second}")
        if first.__context__ is None:
            first.__context__ = second


def _wait(deadline: float, clock: Callable[[], float], sleep: Callable[[float], None],
          spin: float) -> None:
    """Return at ``clock() ≥ deadline``: sleep until ``spin`` before it, then spin."""
    while True:
        left = deadline - clock()
        if left <= 0:
            return
        if left > spin:
            sleep(left - spin)
