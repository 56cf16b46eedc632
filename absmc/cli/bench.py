"""``absmc bench``: every controller × robot × plant × scenario × seed, cached, on Dask (§14)."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from absmc.cli.argtypes import _positive_float, cluster_arguments
from absmc.cli.options import DEFAULT_OUT, _default_out
from absmc.cli.signals import _stop


class BenchProgress:
    """The bench's progress on stderr: cells cached, cells done, time left.

    ``headline`` first, with the cells found in the cache; then a line at most every
    ``interval_s`` seconds and at the end. Every report is also where a stop signal is
    taken (:data:`absmc.cli.signals._stop`).
    """

    def __init__(self, headline: str, stream=sys.stderr, interval_s: float = 10.0):
        self.stream, self.headline, self.interval_s = stream, headline, interval_s
        self._start = self._last = time.perf_counter()
        self._first = None  # (time, done) at the first cell done

    def __call__(self, stage: str, done: int, total: int) -> None:
        """Report ``done`` of ``total`` at ``stage`` (:data:`absmc.bench.run.Progress`)."""
        _stop.check()
        now = time.perf_counter()
        if stage == "cells" and self._first is None:
            self._first = (now, done)  # after the workers' warm-up: the pace is from here
        if stage == "cached":
            self._start = self._last = now
            self.stream.write(f"{self.headline}\n  {done} of {total} cells cached; "
                              f"{total - done} to run\n")
        elif stage == "cells" and (done == total or now - self._last >= self.interval_s):
            self._last = now
            self.stream.write(f"  cells {done}/{total}{self._left(now, done, total)}\n")
        else:
            return
        self.stream.flush()

    def _left(self, now: float, done: int, total: int) -> str:
        """``  1 min 20 s left`` from the pace since the first cell; empty before one."""
        if self._first is None or done <= self._first[1] or done >= total:
            return ""
        left = (now - self._first[0]) / (done - self._first[1]) * (total - done)
        minutes, seconds = divmod(int(round(left)), 60)
        return f"  {minutes} min {seconds} s left" if minutes else f"  {seconds} s left"


def _names(text: str | None) -> list[str] | None:
    """A comma-separated list of names, ``None`` when not given (the default)."""
    return None if text is None else [n.strip() for n in text.split(",")]


def _gains_files(values, robots) -> tuple:
    """``--gains-file [ROBOT=]FILE`` values as (robot or None, path) pairs."""
    pairs = []
    for text in values or ():
        robot, sep, path = text.partition("=")
        if sep and robot in robots:
            pairs.append((robot, Path(path)))
        else:
            pairs.append((None, Path(text)))
    return tuple(pairs)


def add_parser(sub) -> None:
    """Add ``absmc bench`` to the subparsers ``sub``."""
    from absmc.bench.grid import DEFAULT_DURATION, DEFAULT_ROBOTS, DEFAULT_SEEDS

    p = sub.add_parser("bench", help="every controller on every arm, plant and scenario",
                       description="Run every controller × robot × plant × scenario × seed "
                       "(docs/design.md §14) on a Dask cluster, each trial cached by what "
                       "determines it; write rows.csv (one row per trial), bench.json and "
                       "the report (leaderboard.md, figures).")
    p.add_argument("--controllers", default=None, metavar="A,B",
                   help="controllers, comma-separated (default: every registered one)")
    p.add_argument("--robots", default=None, metavar="A,B",
                   help=f"robots (default: {','.join(DEFAULT_ROBOTS)})")
    p.add_argument("--plants", default=None, metavar="A,B",
                   help="pinocchio and/or mujoco (default: both; mujoco left out, with a "
                        "note, where it is not installed)")
    p.add_argument("--scenarios", default=None, metavar="A,B",
                   help="nominal, payload, mass_error, friction, noise_delay, rate_limited "
                        "(default: all)")
    p.add_argument("--seeds", type=int, default=DEFAULT_SEEDS, metavar="N",
                   help=f"seeds 0 … N-1 per cell (default {DEFAULT_SEEDS})")
    p.add_argument("--duration", type=_positive_float, default=DEFAULT_DURATION,
                   help=f"run length of each trial [s] (default {DEFAULT_DURATION:g})")
    p.add_argument("--gains-file", action="append", default=None, metavar="[ROBOT=]FILE",
                   help="controllers' gains from a gains file (absmc tune writes one), read "
                        "for every robot, or for ROBOT only; may be given again (a robot "
                        "without a file of its own takes the one without ROBOT=); a "
                        "controller without a table keeps its default rule")
    p.add_argument("--out", type=Path, default=None,
                   help=f"output folder (default: {DEFAULT_OUT}/bench); an earlier bench's "
                        "is reused: only cells not in its cache run")
    cluster_arguments(p)
    p.set_defaults(func=_cmd_bench)


def _cmd_bench(args) -> int:
    from absmc.bench import make_grid, run_bench

    grid = make_grid(_names(args.controllers), _names(args.robots), _names(args.plants),
                     _names(args.scenarios), seeds=args.seeds, duration=args.duration)
    out = args.out or _default_out("bench")
    where = args.scheduler or f"a local Dask cluster of {args.workers} processes"
    headline = (f"absmc bench: {len(grid.controllers)} controllers × {len(grid.robots)} "
                f"robots × {len(grid.plants)} plants × {len(grid.scenarios)} scenarios × "
                f"{grid.seeds} seeds = {grid.size()} trials of {grid.duration:g} s, on {where}")
    t0 = time.perf_counter()
    result = run_bench(grid, out, gains_files=_gains_files(args.gains_file, grid.robots),
                       scheduler=args.scheduler, workers=args.workers,
                       progress=BenchProgress(headline))
    sys.stderr.flush()
    for note in result.notes:
        print(f"note: {note}")
    rows = result.rows
    print(f"{len(rows)} trials: {result.computed} run, {result.cached} from the cache, "
          f"{result.retried} retried after a lost worker; "
          f"{sum(r['diverged'] for r in rows)} diverged, {sum(r['faulted'] for r in rows)} "
          "faulted")
    print(f"wrote {len(result.paths)} files to {Path(out)}/ ({', '.join(result.paths)}) "
          f"in {time.perf_counter() - t0:.1f} s", flush=True)
    return 0
