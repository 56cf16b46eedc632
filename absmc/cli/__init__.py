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

The package: :mod:`~absmc.cli.parser` builds the parser, one function per subcommand; one
module runs each command (``paper``, ``track``, ``check``, ``montecarlo``, ``info``), on
what they share: ``options`` (output folder, robot, plant), ``safety``, ``trajectory``,
``console`` (progress, warnings, faults), ``viewer`` and ``signals``.
"""

from __future__ import annotations

import os
import signal
import sys

from absmc.cli.check import INFEASIBLE_STATUS
from absmc.cli.console import FAULT_STATUS, Progress
from absmc.cli.options import DEFAULT_OUT
from absmc.cli.parser import DEFAULT_MAX_ACCELERATION, DEFAULT_MAX_JERK, build_parser
from absmc.cli.safety import SAFETY_FLAGS
from absmc.cli.safety import _paper_safety as _paper_safety
from absmc.cli.safety import _track_safety as _track_safety
from absmc.cli.signals import STOP_SIGNALS, _stop
from absmc.cli.trajectory import _move as _move
from absmc.cli.trajectory import _target as _target
from absmc.errors import AbsmcError

# Also here, imported ``x as x``: the private helpers the tests call (_move, _target,
# _paper_safety, _track_safety).
__all__ = ["DEFAULT_MAX_ACCELERATION", "DEFAULT_MAX_JERK", "DEFAULT_OUT", "FAULT_STATUS",
           "INFEASIBLE_STATUS", "SAFETY_FLAGS", "STOP_SIGNALS", "Progress", "build_parser",
           "main", "run"]


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``absmc`` command; returns the exit status.

    0 on success; 1 from ``absmc check`` for an infeasible trajectory; 2 after an absmc
    error or a bad argument (one line on stderr); 3 when
    a run (or the ``--realtime`` rehearsal) stopped on a fault, the outputs written and the
    last line on stdout naming the fault; 128 + n
    after stop signal n (130 for Ctrl-C, 143 for SIGTERM, 129 for SIGHUP), with the
    clean-up done and the line ``absmc: interrupted``; 141 (SIGPIPE's) when the reader of
    stdout went away (``absmc check … | head``), quietly, a run's folder cleaned up as on
    any error.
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
    except BrokenPipeError:  # stdout's reader is gone: nothing more can be said there
        _silence_stdout()
        return 128 + signal.SIGPIPE
    if _stop.received:
        number = _stop.received[0]
        how = "" if number == signal.SIGINT else f" ({signal.Signals(number).name})"
        print(f"absmc: interrupted{how}", file=sys.stderr)
        return 128 + number
    return status


def _silence_stdout() -> None:
    """Point stdout at /dev/null, so that flushing it at exit raises nothing more."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())
    os.close(devnull)


def run() -> None:
    """Console-script entry point: exit with :func:`main`'s status."""
    sys.exit(main())
