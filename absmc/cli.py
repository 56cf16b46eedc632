"""The ``absmc`` command line.

``absmc paper`` reproduces the paper's comparison. Any absmc error ends the command with
a one-line message on stderr and exit status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

from absmc.errors import AbsmcError, ConfigurationError

DEFAULT_OUT = Path("absmc-out")


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors."""

    def error(self, message):
        """Print one line and exit 2."""
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


class Progress:
    """A one-line progress bar per run, on stderr."""

    def __init__(self, stream=sys.stderr, width: int = 30):
        self.stream = stream
        self.width = width
        self.tty = stream.isatty()
        self._name = None
        self._start = 0.0
        self._shown = -1

    def __call__(self, name: str, fraction: float) -> None:
        """Report ``fraction`` done of run ``name``."""
        if name != self._name:
            self._name, self._start, self._shown = name, time.perf_counter(), -1
        pct = int(100 * fraction)
        if pct == self._shown or (not self.tty and pct not in (0, 100)):
            return
        self._shown = pct
        filled = int(self.width * fraction)
        bar = "#" * filled + "." * (self.width - filled)
        elapsed = time.perf_counter() - self._start
        end = "\n" if pct == 100 else ""
        prefix = "\r" if self.tty else ""
        if not self.tty and pct == 0:
            self.stream.write(f"  {name:<10s} running ...\n")
            self.stream.flush()
            return
        self.stream.write(f"{prefix}  {name:<10s} [{bar}] {pct:3d}%  {elapsed:5.1f} s{end}")
        self.stream.flush()


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not value > 0 or value != value or value == float("inf"):
        raise argparse.ArgumentTypeError(f"{text!r} must be a finite number > 0")
    return value


def _cmd_paper(args) -> int:
    from absmc.output import prepare_out_dir
    from absmc.paper import PaperScenario, comparison_table, run_paper, write_paper_outputs

    out = args.out or DEFAULT_OUT / "paper"
    if args.dt > args.duration:
        raise ConfigurationError(f"--dt {args.dt} s is longer than --duration {args.duration} s")
    scenario = PaperScenario(duration=args.duration, dt=args.dt, seed=args.seed)
    prepare_out_dir(out)  # fail before the runs, not after
    print(f"absmc paper: 3 controllers on the paper's 2-link arm, {scenario.duration:g} s at "
          f"{1 / scenario.dt:g} Hz, seed {scenario.seed}", file=sys.stderr)
    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        results = run_paper(scenario, progress=Progress())
    for w in caught:
        print(f"absmc: warning: {w.message}", file=sys.stderr)
    paths = write_paper_outputs(out, scenario, results)
    from absmc.metrics import compute_metrics

    metrics = {name: compute_metrics(res) for name, res in results.items()}
    sys.stderr.flush()
    print()
    print(comparison_table(metrics))
    print()
    print(f"wrote {len(paths)} files to {Path(out)}/ ({', '.join(paths)}) "
          f"in {time.perf_counter() - t0:.1f} s; see {Path(out) / 'comparison.md'}", flush=True)
    return 0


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
    p.add_argument("--seed", type=int, default=0, help="seed of the random disturbance")
    p.add_argument("--duration", type=_positive_float, default=10.0, help="run length [s]")
    p.add_argument("--dt", type=_positive_float, default=1e-3, help="control period [s]")
    p.set_defaults(func=_cmd_paper)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``absmc`` command; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except AbsmcError as exc:
        print(f"absmc: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("absmc: interrupted", file=sys.stderr)
        return 130


def run() -> None:
    """Console-script entry point: exit with :func:`main`'s status."""
    sys.exit(main())


if __name__ == "__main__":
    run()
