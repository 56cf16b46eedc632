"""The ``absmc`` command line.

``absmc paper`` reproduces the paper's comparison; ``absmc track ROBOT`` runs any URDF
arm; ``absmc info ROBOT`` describes one. Any absmc error ends the command with
a one-line message on stderr and exit status 2, never a traceback. SIGINT, SIGTERM and
SIGHUP stop it as Ctrl-C does: the viewer server and the Dask cluster are stopped, the
outputs written so far stay, and the exit status is 128 + the signal's number.

The safety layer (docs/design.md §8.5, :class:`absmc.Safety`): ``absmc track`` runs every
controller behind effort saturation at the URDF limits and a 1000 N·m/s torque-rate limit
unless ``--no-safety``; ``absmc paper`` keeps the paper's case, no layer, unless a safety
flag asks for a part (its layer then has no effort saturation: the paper's arm has no
meaningful effort limits). ``--torque-rate-limit NMPS|none``, ``--position-margin RAD``,
``--velocity-guard`` or ``--velocity-limit RADPS`` and ``--hold-periods K`` set the parts.
The last lines on stdout give each controller's interventions (per kind, with the joint
that had the most) and its fault. A run the layer faults ends at the fault; the command
still writes its outputs (the summary says so), its last line names the fault, and its
exit status is 3. ``absmc track --realtime`` then runs the first controller once more
through :func:`absmc.loop.run_loop` at wall-clock rate and prints the loop's report
(jitter and compute percentiles, late periods); that rehearsal writes nothing, and a fault
in it (late periods in a row, or the safety layer's) is exit status 3 as well.

Plants: ``--plant mujoco`` runs ``absmc track`` or ``absmc paper`` on the same URDF in
MuJoCo; ``absmc track ROBOT --plant FILE.xml`` on a user's MJCF (``--joint-map
ctrl=mjcf,...`` for renamed joints, ``--replace-actuators`` to drop its servos,
``--mount-fixed`` for a free root). metrics.json and the summary name the plant.

Trajectories: ``absmc track`` follows ``--to Q1,...,Qn`` (a time-optimal jerk-limited move
from home), ``--waypoints FILE`` (one through the file's positions, from home) or
``--trajectory FILE`` (a timed CSV/NPZ file; ``--bc`` its spline's end conditions, ``--end``
whether it stops smoothly after its last point, docs/design.md §11) instead of its
sinusoids, joined from rest at home; it refuses an infeasible one (exit status 2, the
report's first line) unless ``--allow-infeasible``. ``absmc check ROBOT FILE`` prints the
feasibility report of what ``absmc track`` would run (with ``--torque-rate-limit``) and
writes feasibility.png: exit status 0 when feasible, 1 when not, 2 on bad input.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import signal
import sys
import threading
import time
import warnings
from pathlib import Path

from absmc.errors import AbsmcError, ConfigurationError

DEFAULT_OUT = Path("absmc-out")
#: Exit status of a command whose run (or ``--realtime`` rehearsal) stopped on a fault.
FAULT_STATUS = 3
#: The safety flags, by the :class:`absmc.Safety` field each one sets.
SAFETY_FLAGS = {"torque_rate_limit": "--torque-rate-limit",
                "position_margin": "--position-margin",
                "velocity_limit": "--velocity-guard/--velocity-limit",
                "hold_periods": "--hold-periods"}
#: Default limits of ``--to`` and ``--waypoints`` moves (velocity: the URDF's limits).
DEFAULT_MAX_ACCELERATION = 2.0  # rad/s² or m/s²
DEFAULT_MAX_JERK = 20.0  # rad/s³ or m/s³
#: Exit status of ``absmc check`` for an infeasible trajectory.
INFEASIBLE_STATUS = 1
#: Signals that stop a command as Ctrl-C does (:class:`_StopSignals`); exit status 128 + n.
STOP_SIGNALS = ("SIGINT", "SIGTERM", "SIGHUP")


class _StopSignals:
    """SIGINT, SIGTERM and SIGHUP as :class:`KeyboardInterrupt` while a command runs.

    The handler raises KeyboardInterrupt in the main thread, so the command's ``finally``
    blocks run: the viewer server and the Dask cluster are stopped, and outputs already
    written stay as they are. A signal that comes while a KeyboardInterrupt is being
    handled is only recorded, so it cannot cut that clean-up short. Some libraries swallow
    a KeyboardInterrupt (trimesh's imports catch BaseException): :meth:`check` raises it
    again at absmc's own checkpoints, and :func:`main` reports any recorded signal.
    """

    def __init__(self):
        self.received: list[int] = []
        self._active = False
        self._previous: dict[int, object] = {}

    def __enter__(self) -> _StopSignals:
        self.received.clear()
        self._active = True
        if threading.current_thread() is threading.main_thread():
            for name in STOP_SIGNALS:
                number = getattr(signal, name, None)  # no SIGHUP on Windows
                if number is not None:
                    self._previous[number] = signal.signal(number, self._handle)
        return self

    def __exit__(self, *exc) -> None:
        self._active = False
        for number, handler in self._previous.items():
            if handler is not None:  # None: a handler not set from Python
                signal.signal(number, handler)
        self._previous.clear()

    def _handle(self, signum, frame) -> None:
        self.received.append(signum)
        if not isinstance(sys.exc_info()[1], KeyboardInterrupt):
            raise KeyboardInterrupt

    def check(self) -> None:
        """Raise KeyboardInterrupt if a stop signal came (and was swallowed) in this command."""
        if self._active and self.received:
            raise KeyboardInterrupt


_stop = _StopSignals()


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors."""

    def error(self, message):
        """Print one line and exit 2."""
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


class Progress:
    """A one-line progress bar per run, on stderr.

    On a terminal the bar is redrawn in place at each percent. Into a file or a pipe (a CI
    log) it writes a line when a run starts, one at most every ``interval_s`` seconds while
    it runs, and one when it ends.
    """

    def __init__(self, stream=sys.stderr, width: int = 30, interval_s: float = 10.0):
        self.stream = stream
        self.width = width
        self.interval_s = interval_s
        self.tty = stream.isatty()
        self._name = None
        self._start = self._last_line = 0.0
        self._shown = -1

    def __call__(self, name: str, fraction: float) -> None:
        """Report ``fraction`` done of run ``name``."""
        _stop.check()
        now = time.perf_counter()
        if name != self._name:
            self._name, self._start, self._shown = name, now, -1
        pct = int(100 * fraction)
        if pct == self._shown:
            return
        if not self.tty:
            if pct == 0:
                self.stream.write(f"  {name:<13s} running ...\n")
                self._shown, self._last_line = pct, now
                self.stream.flush()
                return
            if pct < 100 and now - self._last_line < self.interval_s:
                return
            self._last_line = now
        self._shown = pct
        filled = int(self.width * fraction)
        bar = "#" * filled + "." * (self.width - filled)
        end = "\n" if pct == 100 or not self.tty else ""
        prefix = "\r" if self.tty else ""
        elapsed = now - self._start
        self.stream.write(f"{prefix}  {name:<13s} [{bar}] {pct:3d}%  {elapsed:5.1f} s{end}")
        self.stream.flush()


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not value > 0 or value != value or value == float("inf"):
        raise argparse.ArgumentTypeError(f"{text!r} must be a finite number > 0")
    return value


def _non_negative_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not value >= 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"{text!r} must be a finite number ≥ 0")
    return value


def _whole_number(text: str, least: int) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < least:
        raise argparse.ArgumentTypeError(f"{text!r} must be a whole number ≥ {least}")
    return value


def _seed(text: str) -> int:
    """A seed NumPy's ``default_rng`` takes: a whole number ≥ 0."""
    return _whole_number(text, 0)


def _non_negative_int(text: str) -> int:
    return _whole_number(text, 0)


def _positive_int(text: str) -> int:
    return _whole_number(text, 1)


def _rate_limit(text: str) -> float:
    """A torque-rate limit [N·m/s]: a finite number > 0, or ``none`` (returned as inf)."""
    if text.strip().lower() == "none":
        return math.inf
    try:
        return _positive_float(text)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"{text!r} must be a finite number > 0 or none"
                                         ) from None


def _scheduler(text: str) -> str:
    """A Dask scheduler address, ``tcp://HOST:PORT``."""
    from absmc.montecarlo import scheduler_address

    try:
        return scheduler_address(text)
    except ConfigurationError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _cmd_paper(args) -> int:
    from absmc.compiled import bridge, kernels

    if bridge.enabled():  # smc's kernel is compiled here, absmc's alongside (cold cache)
        kernels.compile_in_background(kernels.absmc_step)
    from absmc import figures

    figures.import_in_background()  # while the runs go on (and wait for that compile)
    from absmc.output import run_folder
    from absmc.paper import (
        GMO_CONTROLLER,
        PAPER_CONTROLLERS,
        PaperScenario,
        comparison_table,
        paper_metrics,
        run_paper,
        write_paper_outputs,
    )

    out = args.out or _default_out("paper")
    if args.dt > args.duration:
        raise ConfigurationError(f"--dt {args.dt} s is longer than --duration {args.duration} s")
    scenario = PaperScenario(duration=args.duration, dt=args.dt, seed=args.seed,
                             safety=_paper_safety(args), plant=_plant_spec(args))
    controllers = PAPER_CONTROLLERS + ((GMO_CONTROLLER,) if args.momentum_observer else ())
    with run_folder(out, "paper") as run:  # checked and locked before the runs, to the end
        print(f"absmc paper: {len(controllers)} controllers on the paper's 2-link arm, "
              f"{scenario.duration:g} s at {1 / scenario.dt:g} Hz, seed {scenario.seed}"
              + ("" if scenario.plant is None else f", plant {scenario.plant.describe()}"),
              file=sys.stderr)
        t0 = time.perf_counter()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            results = run_paper(scenario, controllers, progress=Progress())
        _print_warnings(caught)
        from absmc.robot import Robot

        metrics = paper_metrics(results)
        paths = write_paper_outputs(run, scenario, results, metrics)
        shown = _replay(args, Robot.paper(), results, run)
        paths["replay.html"] = shown.html_path
    sys.stderr.flush()
    print()
    print(comparison_table(metrics))
    print()
    print(f"wrote {len(paths)} files to {Path(out)}/ ({', '.join(paths)}) "
          f"in {time.perf_counter() - t0:.1f} s; see {Path(out) / 'comparison.md'}", flush=True)
    status = _end(_safety_lines(results))
    _serve(args, shown)
    return status


def _safety_parts(args) -> dict:
    """The :class:`absmc.Safety` fields the safety flags give (a rate ``none``: ``None``)."""
    parts = {}
    if args.torque_rate_limit is not None:
        rate = args.torque_rate_limit
        parts["torque_rate_limit"] = None if math.isinf(rate) else rate
    if args.position_margin is not None:
        parts["position_margin"] = args.position_margin
    if args.velocity_guard or args.velocity_limit is not None:
        parts["velocity_limit"] = True if args.velocity_guard else args.velocity_limit
    if args.hold_periods is not None:
        parts["hold_periods"] = args.hold_periods
    return parts


def _paper_safety(args):
    """``absmc paper``'s layer: ``None`` unless a flag asks for a part; no effort saturation.

    ``--torque-rate-limit none`` alone asks for nothing (it is the default).
    """
    from absmc.safety import Safety

    parts = {k: v for k, v in _safety_parts(args).items() if v is not None}
    return Safety(effort_limit=False, **parts) if parts else None


def _track_safety(args):
    """``absmc track``'s layer: :data:`absmc.track.DEFAULT_SAFETY` with the flags' parts.

    ``--no-torque-limit`` drops its effort saturation too; ``--no-safety`` drops the layer.

    Raises:
        ConfigurationError: ``--no-safety`` with another safety flag.
    """
    from absmc.track import DEFAULT_SAFETY

    parts = _safety_parts(args)
    if args.no_safety:
        if parts:
            raise ConfigurationError(f"--no-safety turns the safety layer off; drop "
                                     f"{', '.join(SAFETY_FLAGS[k] for k in parts)}")
        return None
    return dataclasses.replace(DEFAULT_SAFETY, effort_limit=not args.no_torque_limit, **parts)


def _safety_lines(results) -> list[str]:
    """Print each run's safety line (stdout); return the faults, one phrase per run."""
    from absmc.track import safety_line

    faults = []
    for name, res in results.items():
        report = res.info.get("safety")
        if report is not None:
            print(safety_line(name, report))
        if "safety_fault" in res.info:
            faults.append(f"{name}: {res.info['safety_fault']}; the run ended there")
    sys.stdout.flush()
    return faults


def _end(faults: list[str]) -> int:
    """The exit status: 0, or :data:`FAULT_STATUS` after a last line naming the faults."""
    if not faults:
        return 0
    print(f"absmc: exit status {FAULT_STATUS}: {'; '.join(faults)}; outputs written",
          flush=True)
    return FAULT_STATUS


def _print_warnings(caught) -> None:
    seen = set()
    for w in caught:
        text = str(w.message)
        if text not in seen:
            seen.add(text)
            print(f"absmc: warning: {text}", file=sys.stderr)


def _default_out(name: str) -> Path:
    """The default output folder ``DEFAULT_OUT/name``, ``name`` made one safe component.

    Raises:
        OutputError: A symlink takes that folder outside ``DEFAULT_OUT``.
    """
    from absmc.errors import OutputError
    from absmc.output import safe_component

    out = DEFAULT_OUT / safe_component(name)
    if not out.resolve().is_relative_to(DEFAULT_OUT.resolve()):
        raise OutputError(f"default output folder {out} is a link to {out.resolve()}, outside "
                          f"{DEFAULT_OUT}/: pass --out to write there")
    return out


def _replay(args, robot, results, run):
    """Write replay.html into the open run folder ``run``; return the scene.

    The live viewer and the browser wait for the run folder to be in place (:func:`_serve`).
    """
    from absmc import viz

    shown = viz.replay(robot, list(results.values()),
                       title=f"absmc {args.command} {robot.name}")
    shown.write_html(run.path / "replay.html")
    shown.html_path = run.target / "replay.html"  # where it is once the run is in place
    return shown


def _serve(args, shown) -> None:
    """With --viz or --open: show the replay; with a live viewer, serve until Ctrl-C."""
    from absmc.viz.output import publish

    try:
        publish(shown, live=args.viz, open_browser=args.open)
        if shown.url:
            print(f"live Meshcat viewer at {shown.url} (Ctrl-C to stop)", flush=True)
            _stop.check()
            shown.wait()
    finally:
        shown.close()


def _viz_arguments(p) -> None:
    p.add_argument("--viz", action="store_true",
                   help="also replay the run live in Meshcat (server on 127.0.0.1)")
    p.add_argument("--open", action="store_true", help="open the replay in a browser")


def _joints(args) -> str | list[str]:
    """``--joints``: ``"default"``, ``"all"`` or the list of names."""
    if not args.joints:
        return "default"
    return "all" if args.joints == "all" else [j.strip() for j in args.joints.split(",")]


def _load(args):
    from absmc.robot import load_robot

    robot = load_robot(args.robot, joints=_joints(args), mount_fixed=args.mount_fixed)
    _stop.check()  # a Ctrl-C that trimesh's import swallowed
    return robot


def _plant_spec(args):
    """The :class:`absmc.track.MujocoSpec` of ``--plant`` (and its MJCF flags), or ``None``.

    Raises:
        ConfigurationError: ``--plant`` is neither ``mujoco`` nor an ``.xml`` file, or an MJCF
            flag comes without an MJCF.
    """
    from absmc.track import MujocoSpec

    mjcf_flags = [flag for flag, given in (("--joint-map", getattr(args, "joint_map", None)),
                                           ("--replace-actuators",
                                            getattr(args, "replace_actuators", False)))
                  if given]
    if args.plant is None or args.plant == "mujoco":
        if mjcf_flags:
            raise ConfigurationError(f"{' and '.join(mjcf_flags)} apply to an MJCF plant: "
                                     "--plant FILE.xml")
        return None if args.plant is None else MujocoSpec()
    if Path(args.plant).suffix.lower() != ".xml":
        raise ConfigurationError(f"--plant {args.plant!r}: give 'mujoco' (the same URDF in "
                                 "MuJoCo) or an MJCF file (.xml)")
    from absmc.plants.mujoco import parse_joint_map

    joint_map = parse_joint_map(args.joint_map) if args.joint_map else {}
    return MujocoSpec(Path(args.plant), tuple(joint_map.items()),
                      replace_actuators=args.replace_actuators, mount_fixed=args.mount_fixed)


def _target(text: str, robot):
    """The configuration (nq,) of ``--to``: one joint position per controlled joint.

    Warns (TrajectoryWarning) for a continuous joint asked to turn by π or more from home:
    it goes the short way.

    Raises:
        ConfigurationError: Not one finite number per controlled joint; the message names
            the joint.
    """
    import numpy as np

    from absmc.trajectories import JointChart

    chart = JointChart.of(robot)
    fields = [x.strip() for x in text.split(",")]
    if len(fields) != chart.nv:
        raise ConfigurationError(f"--to has {len(fields)} number(s); {robot.name} has "
                                 f"{chart.nv} controlled joints ({', '.join(chart.names)})")
    theta = np.empty(chart.nv)
    for j, (name, field) in enumerate(zip(chart.names, fields, strict=True)):
        try:
            theta[j] = float(field)
        except ValueError:
            raise ConfigurationError(f"--to: {field!r} for joint {name!r} is not a number"
                                     ) from None
        if not math.isfinite(theta[j]):
            raise ConfigurationError(f"--to: {field!r} for joint {name!r} is not a finite "
                                     "number")
    _warn_short_way(chart, chart.angles(robot.q_home), theta)
    return chart.configs(theta[None])[0]


def _warn_short_way(chart, home, theta) -> None:
    """Warn for each continuous joint ``--to`` asks to turn by π or more from home."""
    import numpy as np

    from absmc.trajectories import TrajectoryWarning
    from absmc.trajectories.base import short_way_steps

    for _, j, taken, _ in short_way_steps(chart, np.vstack([home, theta])):
        warnings.warn(TrajectoryWarning(
            f"--to: continuous joint {chart.names[j]!r} is asked to turn "
            f"{theta[j] - home[j]:+.4g} rad from home ({home[j]:.4g} rad) to {theta[j]:.4g} "
            f"rad; it goes the short way, {taken:+.4g} rad: for more than half a turn, give "
            "--waypoints less than π apart"), stacklevel=2)


def _move(robot, targets, args):
    """A :class:`absmc.trajectories.RuckigMove` from home through ``targets`` (K, nq)."""
    import numpy as np

    from absmc.trajectories import RuckigMove

    home = robot.q_home
    if len(targets) > 1 and np.allclose(targets[0], home, rtol=0.0, atol=1e-12):
        targets = targets[1:]  # a file that starts at home (a move to home alone: a hold)
    return RuckigMove(np.vstack([home[None], targets]), robot,
                      max_acceleration=args.max_acceleration, max_jerk=args.max_jerk,
                      dt=args.dt)


def _trajectory(args, robot):
    """The trajectory ``--to``, ``--waypoints`` or ``--trajectory`` gives, or ``None``."""
    from absmc.trajectories import load_trajectory, load_waypoints

    if args.trajectory is not None:
        return load_trajectory(args.trajectory, robot, **_file_options(args))
    if args.waypoints is not None:
        return _move(robot, load_waypoints(args.waypoints, robot), args)
    if args.to is not None:
        return _move(robot, _target(args.to, robot)[None], args)
    return None


def _file_options(args) -> dict:
    """``load_trajectory``'s options from ``--bc``, ``--end`` and the move limits."""
    return {"bc_type": args.bc, "end": args.end, "max_acceleration": args.max_acceleration,
            "max_jerk": args.max_jerk}


def _check_feasible(robot, scenario, allow: bool) -> None:
    """Refuse the scenario's trajectory if infeasible; with ``allow``, warn and go on.

    The check covers the run as it is tracked (blend-in, trajectory, stop) and the torque
    rate against the scenario's safety layer's limit, if it has one.

    Raises:
        ConfigurationError: The report's first line, when infeasible and not ``allow``.
    """
    from absmc.feasibility import check
    from absmc.track import trajectory_setup

    setup = trajectory_setup(robot, scenario.trajectory, scenario.seed, scenario.duration)
    rate = None if scenario.safety is None else scenario.safety.torque_rate_limit
    report = check(robot, setup.reference, payload=scenario.payload_kg, dt=scenario.dt,
                   torque_rate_limit=rate)
    if report.ok:
        return
    if not allow:
        raise ConfigurationError(f"{report.headline()} (absmc check prints the report; "
                                 "--allow-infeasible runs it anyway)")
    print(f"absmc: warning: {report.headline()}; running it (--allow-infeasible)",
          file=sys.stderr)


def _cmd_track(args) -> int:
    from absmc.gains import Gains
    from absmc.output import run_folder
    from absmc.sensors import Sensor
    from absmc.track import (
        TrackScenario,
        observer_gain_summary,
        run_track,
        summary_table,
        track_metrics,
        write_track_outputs,
    )

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        robot = _load(args)
        controllers = (("ndo_absmc", "absmc") if args.controller is None
                       else tuple(c.strip() for c in args.controller.split(",")))
        gains = Gains.for_robot(robot)
        if args.gains:
            gains = Gains.parse(args.gains, gains)
        sensor = Sensor(q_noise_std=args.q_noise, v_noise_std=args.v_noise,
                        encoder_counts=args.encoder_counts, delay_steps=args.delay,
                        seed=args.seed + 1)
        trajectory = _trajectory(args, robot)
        duration = args.duration or (10.0 if trajectory is None else trajectory.duration + 1.0)
        scenario = TrackScenario(duration=duration, dt=args.dt, payload_kg=args.payload,
                                 seed=args.seed, controllers=controllers, gains=gains,
                                 torque_limit=not args.no_torque_limit,
                                 mass_error=args.mass_error / 100.0, sensor=sensor,
                                 safety=_track_safety(args), trajectory=trajectory,
                                 plant=_plant_spec(args))
        sensor.check_run(scenario.duration, scenario.dt)
        if trajectory is not None:
            _check_feasible(robot, scenario, args.allow_infeasible)
        if scenario.plant is not None:  # a model that does not match fails here, in one line
            scenario.plant.build(robot, scenario.dt, disturbance=None,
                                 substeps=scenario.substeps, torque_limit=scenario.torque_limit,
                                 payload=scenario.payload_kg)
    out = args.out or _default_out(f"track-{robot.name}")  # the URDF's name: made safe
    with run_folder(out, "track") as run:  # checked and locked before the runs, to the end
        print(f"absmc track {robot.name}: {robot.nv} controlled joints "
              f"({len(robot.locked_joints)} locked), {', '.join(controllers)}, "
              f"{scenario.duration:g} s at {1 / scenario.dt:g} Hz, plant "
              f"{scenario.plant_name()}"
              + (f", payload {scenario.payload_kg:g} kg in the plant" if scenario.payload_kg
                 else "")
              + ("" if trajectory is None else f", {type(trajectory).__name__} from home"),
              file=sys.stderr)
        t0 = time.perf_counter()
        with warnings.catch_warnings(record=True) as running:
            warnings.simplefilter("always")
            setup, gains, results = run_track(
                robot, scenario, progress=Progress(),
                notes=lambda line: print(f"  {'plant':<13s} {line}", file=sys.stderr))
        _print_warnings(caught + running)
        metrics = track_metrics(setup, results)
        paths = write_track_outputs(run, robot, scenario, setup, gains, results, metrics)
        shown = _replay(args, robot, results, run)
        paths["replay.html"] = shown.html_path
    sys.stderr.flush()
    print()
    print(summary_table(robot, metrics, results))
    note = observer_gain_summary(metrics)
    if note:
        print(note)
    print(f"wrote {len(paths)} files to {Path(out)}/ ({', '.join(paths)}) "
          f"in {time.perf_counter() - t0:.1f} s", flush=True)
    faults = _safety_lines(results)
    if args.realtime:
        faults += _rehearse(robot, scenario, setup, gains)
    status = _end(faults)
    _serve(args, shown)
    return status


def _rehearse(robot, scenario, setup, gains) -> list[str]:
    """Run the scenario's first controller once more through :func:`absmc.loop.run_loop`.

    On a :class:`~absmc.loop.SimulatedInterface` paced at wall-clock rate, with the plant,
    reference, q0 and disturbance of :func:`absmc.track.run_track` (the exact state is
    measured: no sensor model), for the scenario's duration. Prints the loop's report and
    the layer's line (stdout); writes nothing.

    Returns:
        The faults, one phrase each: late periods in a row, the safety layer's.
    """
    from absmc.controllers import make_controller
    from absmc.loop import SimulatedInterface, run_loop
    from absmc.plants import PinocchioPlant, Plant
    from absmc.track import safety_line, scenario_plant

    name = scenario.controllers[0]
    print(f"  {'realtime':<13s} {name} through absmc.loop at wall-clock rate, "
          f"{scenario.duration:g} s ...", file=sys.stderr, flush=True)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ctrl = make_controller(name, robot, gains, scenario.dt, safety=scenario.safety)
        plant = scenario_plant(robot, scenario, setup)
        if not isinstance(plant, Plant):
            plant = PinocchioPlant(plant or robot.copy(), scenario.dt,
                                   disturbance=setup.disturbance, substeps=scenario.substeps,
                                   torque_limit=scenario.torque_limit)
        arm = SimulatedInterface(plant, setup.q0,
                                 periods=round(scenario.duration / scenario.dt))
        report = run_loop(ctrl, setup.reference, arm, duration=scenario.duration)
    _print_warnings(caught)
    sys.stderr.flush()
    print(f"realtime rehearsal of {name} through absmc.loop (not written):")
    print(report.text())
    faults = []
    if ctrl.safety is not None:
        print(safety_line(f"{name} (realtime)", ctrl.safety_report()))
        if ctrl.fault is not None:
            faults.append(f"realtime {name}: {ctrl.fault}")
    if report.fault is not None and report.fault.cause == "late":  # else ctrl.fault's
        faults.append(f"realtime {name}: {report.fault}; the loop stopped")
    sys.stdout.flush()
    return faults


def _cmd_montecarlo(args) -> int:
    from absmc.montecarlo import (
        MonteCarloConfig,
        percentiles,
        retried_line,
        run_sweep,
        summary_table,
        write_outputs,
    )
    from absmc.output import run_folder

    controllers = tuple(c.strip() for c in args.controller.split(","))
    joints = _joints(args)
    config = MonteCarloConfig(robot=str(args.robot), trials=args.n, seed=args.seed,
                              duration=args.duration, mass_error=args.mass_error / 100.0,
                              q_noise_std=args.q_noise, v_noise_std=args.v_noise,
                              controllers=controllers,
                              joints=joints if isinstance(joints, str) else tuple(joints),
                              mount_fixed=args.mount_fixed)
    from absmc.track import TrackScenario

    TrackScenario(duration=config.duration, controllers=controllers,
                  mass_error=config.mass_error)  # validate before starting a cluster
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        _load(args)  # a bad robot fails here, in one line, not in every worker
    _print_warnings(caught)
    out = args.out or _default_out(f"montecarlo-{Path(str(args.robot)).stem}")
    with run_folder(out, "montecarlo") as run:  # checked and locked before the runs
        where = args.scheduler or f"a local Dask cluster of {args.workers} processes"
        print(f"absmc montecarlo {args.robot}: {config.trials} trials × {len(controllers)} "
              f"controllers, {config.duration:g} s each, on {where}", file=sys.stderr)
        t0 = time.perf_counter()
        rows = run_sweep(config, scheduler=args.scheduler, workers=args.workers,
                         progress=Progress())
        paths = write_outputs(run, config, rows, retried=rows.retried)
    sys.stderr.flush()
    print()
    print(summary_table(percentiles(rows, controllers)))
    print(retried_line(rows.retried))
    print(f"wrote {len(paths)} files to {Path(out)}/ ({', '.join(paths)}) "
          f"in {time.perf_counter() - t0:.1f} s", flush=True)
    return 0


def _cmd_check(args) -> int:
    from absmc.feasibility import check, feasibility_figure
    from absmc.output import run_folder, write_atomically
    from absmc.track import trajectory_setup
    from absmc.trajectories import load_trajectory, load_waypoints

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        robot = _load(args)
        trajectory = (_move(robot, load_waypoints(args.file, robot), args) if args.waypoints
                      else load_trajectory(args.file, robot, **_file_options(args)))
        reference = trajectory_setup(robot, trajectory).reference
        rate = None if math.isinf(args.torque_rate_limit) else args.torque_rate_limit
        report = check(robot, reference, payload=args.payload, dt=args.dt,
                       torque_rate_limit=rate)
    _print_warnings(caught)
    out = args.out or _default_out(f"check-{robot.name}")
    with run_folder(out, "check") as run:
        write_atomically(run.path / "feasibility.png",
                         lambda p: feasibility_figure(report, p))
    print(report.text())
    print(f"wrote feasibility.png to {Path(out)}/", flush=True)
    return 0 if report.ok else INFEASIBLE_STATUS


def _cmd_info(args) -> int:
    from absmc.info import robot_info

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        robot = _load(args)
        text = robot_info(robot)
    _print_warnings(caught)
    print(text)
    return 0


def _robot_arguments(p) -> None:
    p.add_argument("robot", help="example-robot-data name (ur5, panda, ...) or a .urdf path")
    p.add_argument("--joints", default=None,
                   help="joints to control: 'all', or names separated by commas "
                        "(default: all but gripper fingers, wheels and mimic joints)")
    p.add_argument("--mount-fixed", action="store_true",
                   help="fix a floating-base robot's base to the world")


def _realism_arguments(p, *, mass_error: float, q_noise: float, v_noise: float) -> None:
    p.add_argument("--mass-error", type=_non_negative_float, default=mass_error,
                   metavar="PCT", help="plant bodies' mass and inertia scaled by seeded "
                   f"factors within ±PCT %% of the model's (default {mass_error:g})")
    p.add_argument("--q-noise", type=_non_negative_float, default=q_noise, metavar="RAD",
                   help=f"std of the position measurement noise [rad] (default {q_noise:g})")
    p.add_argument("--v-noise", type=_non_negative_float, default=v_noise, metavar="RAD_S",
                   help=f"std of the velocity measurement noise [rad/s] (default {v_noise:g})")


def _safety_arguments(p, *, track: bool) -> None:
    """The safety-layer flags (docs/design.md §8.5) of ``absmc track`` or ``absmc paper``."""
    if track:
        rate = "default 1000; none: no rate limit"
        intro = ("the safety layer: effort saturation and a 1000 N·m/s rate limit by default; "
                 "a fault ends the run, exit status 3")
    else:
        rate = "default none"
        intro = ("the safety layer: none by default (the paper's case); any of these adds "
                 "one, without effort saturation (the paper's arm has no meaningful effort "
                 "limits); a fault ends the run, exit status 3")
    g = p.add_argument_group("safety layer", intro)
    g.add_argument("--torque-rate-limit", type=_rate_limit, default=None, metavar="NMPS",
                   help=f"largest |dτ/dt| per joint [N·m/s], a number > 0 or none ({rate})")
    g.add_argument("--position-margin", type=_non_negative_float, default=None, metavar="RAD",
                   help="brake a joint moving toward its URDF position limit within RAD of "
                        "it; past the limit: a fault")
    vel = g.add_mutually_exclusive_group()
    vel.add_argument("--velocity-guard", action="store_true",
                     help="a joint faster than its URDF velocity limit is a fault")
    vel.add_argument("--velocity-limit", type=_positive_float, default=None, metavar="RADPS",
                     help="a joint faster than RADPS [rad/s] is a fault")
    g.add_argument("--hold-periods", type=_non_negative_int, default=None, metavar="K",
                   help="a non-finite measurement holds the last torque for up to K periods, "
                        "then faults (default 5)")
    if track:
        g.add_argument("--no-safety", action="store_true",
                       help="no safety layer (the plant still saturates at the effort limits "
                            "unless --no-torque-limit)")


def _plant_arguments(p) -> None:
    """``absmc track``'s plant flags (``--mount-fixed`` also fixes an MJCF's free root)."""
    g = p.add_argument_group("plant", "the simulated arm: Pinocchio's by default")
    g.add_argument("--plant", default=None, metavar="mujoco|FILE.xml",
                   help="mujoco: the same URDF in MuJoCo; FILE.xml: a MuJoCo model (MJCF) "
                        "whose joints match the controller's by name")
    g.add_argument("--joint-map", default=None, metavar="CTRL=MJCF,...",
                   help="MJCF joints named differently, e.g. shoulder=j1,elbow=j2")
    g.add_argument("--replace-actuators", action="store_true",
                   help="remove the MJCF's servos on controlled joints (τ applied as joint "
                        "force, limited by their force range)")


def _move_limit_arguments(p) -> None:
    p.add_argument("--max-acceleration", type=_positive_float,
                   default=DEFAULT_MAX_ACCELERATION, metavar="RADPS2",
                   help="acceleration limit of --to/--waypoints moves [rad/s²] "
                        f"(default {DEFAULT_MAX_ACCELERATION:g})")
    p.add_argument("--max-jerk", type=_positive_float, default=DEFAULT_MAX_JERK,
                   metavar="RADPS3", help="jerk limit of --to/--waypoints moves [rad/s³] "
                   f"(default {DEFAULT_MAX_JERK:g})")


def _file_arguments(p) -> None:
    """How a trajectory file's spline ends and what follows it (docs/design.md §11)."""
    from absmc.trajectories.files import END_MODES
    from absmc.trajectories.spline import BOUNDARY_CONDITIONS

    p.add_argument("--bc", choices=BOUNDARY_CONDITIONS, default=BOUNDARY_CONDITIONS[0],
                   help="end conditions of a file's spline without velocity columns: "
                        "not-a-knot (default: derivatives from the data), natural (zero "
                        "acceleration at the ends) or clamped (at rest at the ends)")
    p.add_argument("--end", choices=END_MODES, default=END_MODES[0],
                   help="after a file's last point: stop (default: a smooth stop to rest "
                        "within --max-acceleration and --max-jerk) or exact (hold the last "
                        "point; a file that ends moving is then infeasible)")


def _trajectory_arguments(p) -> None:
    """``absmc track``'s trajectory flags, in place of its sinusoids."""
    g = p.add_argument_group("trajectory", "instead of the sinusoids, from rest at home; an "
                             "infeasible one is refused (exit status 2)")
    which = g.add_mutually_exclusive_group()
    which.add_argument("--to", default=None, metavar="Q1,...,QN",
                       help="time-optimal jerk-limited move from home to these joint "
                            "positions [rad or m], at the URDF velocity limits")
    which.add_argument("--waypoints", type=Path, default=None, metavar="FILE",
                       help="such a move from home through a waypoints file (.csv or .npz)")
    which.add_argument("--trajectory", type=Path, default=None, metavar="FILE",
                       help="a timed trajectory file (.csv or .npz), joined from home")
    _move_limit_arguments(g)
    _file_arguments(g)
    g.add_argument("--allow-infeasible", action="store_true",
                   help="run a trajectory over the limits anyway (a warning line)")


def build_parser() -> argparse.ArgumentParser:
    """The ``absmc`` argument parser."""
    parser = _Parser(prog="absmc", description="Adaptive backstepping sliding mode control "
                     "with a nonlinear disturbance observer, for URDF arms.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    p = sub.add_parser("paper", help="reproduce the paper's 2-link comparison",
                       description="Run conventional SMC, adaptive backstepping SMC and "
                       "NDO + ABSMC on the paper's scenario; write metrics.json, "
                       "comparison.md, figures and run.npz.")
    p.add_argument("--out", type=Path, default=None,
                   help=f"output folder (default: {DEFAULT_OUT / 'paper'})")
    p.add_argument("--seed", type=_seed, default=0,
                   help="seed of the random disturbance (a whole number ≥ 0)")
    p.add_argument("--duration", type=_positive_float, default=10.0, help="run length [s]")
    p.add_argument("--dt", type=_positive_float, default=1e-3, help="control period [s]")
    p.add_argument("--momentum-observer", action="store_true",
                   help="add a fourth run, ndo_absmc_gmo: NDO + ABSMC with the generalised "
                        "momentum observer instead of the NDO (K_O = rate of the NDO's "
                        "slowest mode; not in the paper)")
    p.add_argument("--plant", choices=("mujoco",), default=None,
                   help="run the arm in MuJoCo (the same URDF) instead of Pinocchio")
    _safety_arguments(p, track=False)
    _viz_arguments(p)
    p.set_defaults(func=_cmd_paper)

    p = sub.add_parser("track", help="track sinusoids on any URDF arm",
                       description="Track per-joint sinusoids about a home pose inside the "
                       "limits under the paper's disturbance pattern, with torque saturation; "
                       "compare ndo_absmc with absmc by default.")
    _robot_arguments(p)
    p.add_argument("--out", type=Path, default=None,
                   help=f"output folder (default: {DEFAULT_OUT}/track-ROBOT)")
    p.add_argument("--duration", type=_positive_float, default=None,
                   help="run length [s] (default 10; with a trajectory: its duration + 1)")
    p.add_argument("--dt", type=_positive_float, default=1e-3, help="control period [s]")
    p.add_argument("--payload", type=_non_negative_float, default=0.0,
                   help="point mass at the tool in the plant only [kg]")
    _plant_arguments(p)
    _trajectory_arguments(p)
    p.add_argument("--controller", default=None,
                   help="controller(s), comma-separated: smc, absmc, ndo_absmc "
                        "(default: ndo_absmc,absmc)")
    p.add_argument("--gains", default=None,
                   help="override default gains, e.g. 'eps=50,eta=1:1:1:0.1:0.1:0.1'")
    p.add_argument("--seed", type=_seed, default=0,
                   help="seed of the random disturbance (a whole number ≥ 0)")
    p.add_argument("--no-torque-limit", action="store_true",
                   help="do not saturate at the URDF effort limits (neither the plant nor "
                        "the safety layer)")
    _realism_arguments(p, mass_error=0.0, q_noise=0.0, v_noise=0.0)
    p.add_argument("--encoder-counts", type=int, default=0,
                   help="encoder counts per revolution (0: no quantisation)")
    p.add_argument("--delay", type=_non_negative_int, default=0, metavar="STEPS",
                   help="measurement delay in control periods (shorter than the run)")
    _safety_arguments(p, track=True)
    p.add_argument("--realtime", action="store_true",
                   help="then run the first controller once more through absmc.loop at "
                        "wall-clock rate and print its jitter percentiles (nothing written)")
    _viz_arguments(p)
    p.set_defaults(func=_cmd_track)

    p = sub.add_parser("montecarlo", help="seeded trials of model error, noise and disturbance",
                       description="N seeded trials (plant mass/inertia error, sensor noise, "
                       "random disturbance) per controller, on a Dask cluster (local by "
                       "default); percentiles table, trials.csv and a box plot.")
    _robot_arguments(p)
    p.add_argument("-n", type=int, default=20, help="number of trials")
    p.add_argument("--out", type=Path, default=None,
                   help=f"output folder (default: {DEFAULT_OUT}/montecarlo-ROBOT)")
    p.add_argument("--duration", type=_positive_float, default=5.0, help="trial length [s]")
    p.add_argument("--seed", type=_seed, default=0,
                   help="seed of trial 0 (trial i: seed + i), a whole number ≥ 0")
    _realism_arguments(p, mass_error=10.0, q_noise=1e-5, v_noise=1e-4)
    p.add_argument("--controller", default="ndo_absmc,absmc", help="controllers, comma-separated")
    p.add_argument("--scheduler", type=_scheduler, default=None, metavar="tcp://HOST:PORT",
                   help="a running Dask scheduler (default: a LocalCluster here)")
    p.add_argument("--workers", type=_positive_int, default=2,
                   help="LocalCluster worker processes (≥ 1)")
    p.set_defaults(func=_cmd_montecarlo)

    p = sub.add_parser("check", help="is a trajectory feasible on a robot? (no controller)",
                       description="Print the feasibility report (position and velocity "
                       "limits, the end at rest, the RNEA torque against the effort limits "
                       "and its rate against --torque-rate-limit) of what absmc track would "
                       "run: the trajectory joined from rest at home, stopped after its end, "
                       "and write feasibility.png. Exit status 0: feasible; 1: infeasible; "
                       "2: bad input.")
    _robot_arguments(p)
    p.add_argument("file", type=Path, help="a trajectory file (.csv or .npz)")
    p.add_argument("--waypoints", action="store_true",
                   help="FILE holds waypoints: check the move from home through them")
    p.add_argument("--payload", type=_non_negative_float, default=0.0,
                   help="point mass at the tool [kg] in the torque needed")
    p.add_argument("--dt", type=_positive_float, default=1e-3,
                   help="sampling period [s] (and the moves' period)")
    _move_limit_arguments(p)
    _file_arguments(p)
    p.add_argument("--torque-rate-limit", type=_rate_limit, default=1000.0, metavar="NMPS",
                   help="largest |dτ/dt| per joint [N·m/s], a number > 0 or none (default "
                        "1000, absmc track's safety layer)")
    p.add_argument("--out", type=Path, default=None,
                   help=f"output folder (default: {DEFAULT_OUT}/check-ROBOT)")
    p.set_defaults(func=_cmd_check)

    p = sub.add_parser("info", help="joints, limits, masses and default gains of a robot")
    _robot_arguments(p)
    p.set_defaults(func=_cmd_info)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``absmc`` command; returns the exit status.

    0 on success; 1 from ``absmc check`` for an infeasible trajectory; 2 after an absmc
    error or a bad argument (one line on stderr); 3 when
    a run (or the ``--realtime`` rehearsal) stopped on a fault, the outputs written and the
    last line on stdout naming the fault; 128 + n
    after stop signal n (130 for Ctrl-C, 143 for SIGTERM, 129 for SIGHUP), with the
    clean-up done and the line ``absmc: interrupted``.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        with _stop:
            status = args.func(args)
    except AbsmcError as exc:
        if not _stop.received:
            print(f"absmc: error: {exc}", file=sys.stderr)
            return 2
    except KeyboardInterrupt:
        if not _stop.received:  # raised by other means than a signal
            _stop.received.append(signal.SIGINT)
    if _stop.received:
        number = _stop.received[0]
        how = "" if number == signal.SIGINT else f" ({signal.Signals(number).name})"
        print(f"absmc: interrupted{how}", file=sys.stderr)
        return 128 + number
    return status


def run() -> None:
    """Console-script entry point: exit with :func:`main`'s status."""
    sys.exit(main())


if __name__ == "__main__":
    run()
