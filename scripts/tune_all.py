"""Tune every controller on every bench robot by one rule, and write one gains file per robot.

The tuned half of docs/benchmark/ (docs/design.md §14): each registered controller is tuned
by ``absmc tune`` (docs/design.md §13) on each robot with the same budget, the same seeded
trials and the same objective, each study in its own folder under
``STUDIES/ROBOT/CONTROLLER`` (a rerun resumes or reuses it); then the best gains of every
controller on a robot go into ``OUT/ROBOT.toml``, the file
``absmc bench --gains-file ROBOT=OUT/ROBOT.toml`` reads, and each one's scores (default
rule and tuned, on the tuning and the held-out trials) into ``OUT/summary.json``, with
the held-out comparison as a table in ``OUT/summary.md``.

    python scripts/tune_all.py --out docs/benchmark/tuned-gains
    absmc bench --gains-file paper=docs/benchmark/tuned-gains/paper.toml \\
        --gains-file ur5=docs/benchmark/tuned-gains/ur5.toml \\
        --gains-file panda=docs/benchmark/tuned-gains/panda.toml --out docs/benchmark/tuned
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import absmc
from absmc.bench.grid import DEFAULT_ROBOTS
from absmc.cluster import worker_robot
from absmc.controllers import CONTROLLERS
from absmc.errors import OutputError
from absmc.gains_file import write_gains_file
from absmc.output import write_atomically
from absmc.tune.objective import PENALTY

#: summary.json's first key, and summary.md's first line: files this script may replace.
WRITER = "scripts/tune_all.py"
MD_MARKER = f"<!-- written by {WRITER} -->"


def _check_summary(path: Path) -> None:
    """Refuse a summary.json or summary.md at ``path`` that this script did not write."""
    if not path.exists():
        return
    try:
        text = path.read_text(encoding="utf-8")
        ours = (json.loads(text).get("written_by") == WRITER if path.suffix == ".json"
                else text.startswith(MD_MARKER))
    except (OSError, ValueError, AttributeError):
        ours = False
    if not ours:
        raise OutputError(f"{path} exists and was not written by {WRITER}: not replacing it")


def _score(value: float) -> str:
    """A study's score as printed: the number, or "infeasible" (the objective's penalty)."""
    return "infeasible" if value >= PENALTY else f"{value:.4g}"


def tune_robot(robot: str, controllers: list[str], out: Path, studies: Path, budget: int,
               trials: int, **options) -> dict:
    """Tune each controller on ``robot``; its gains file; a summary line per controller.

    ``options``: more of :func:`absmc.tune`'s (``workers``, ``scheduler``, ``duration``).
    """
    gains, summary = {}, {}
    for name in controllers:
        t0 = time.perf_counter()
        result = absmc.tune(robot, name, budget=budget, trials=trials,
                            out=studies / robot / name, **options)
        gains[name] = result.best_gains
        summary[name] = {"default_score": result.default_score,
                         "best_score": result.best_score,
                         "best_candidate": result.best_candidate,
                         "held_out": result.held_out,
                         "seconds": round(time.perf_counter() - t0, 1)}
        print(f"  {robot:<6s} {name:<20s} 90th-percentile J {_score(result.default_score):>10s}"
              f" -> {_score(result.best_score):>10s}  ({summary[name]['seconds']:.0f} s)",
              flush=True)
    command = f"python scripts/tune_all.py --budget {budget} --trials {trials} --out {out}"
    write_gains_file(out / f"{robot}.toml", worker_robot(robot), gains,
                     header=f"absmc tune of every controller on {robot}\n{command}")
    return summary


def _held_out(entry: dict) -> str:
    """One gain set's held-out score as a table cell: its 90th-percentile J, or infeasible."""
    if entry["infeasible"]:
        return f"infeasible ({entry['infeasible']}/{entry['trials']})"
    return f"{entry['score']:.3g}"


def summary_table(summary: dict) -> str:
    """summary.md: per controller and robot, the held-out J of the default rule → tuned."""
    robots = list(summary)
    controllers = list(dict.fromkeys(c for r in robots for c in summary[r]))
    lines = [MD_MARKER, "",
             "Held-out trials' 90th-percentile J (docs/design.md §13.2), default rule → "
             "tuned; infeasible: (trials with a divergence, fault or torque over a limit) / "
             "trials.", "",
             "| controller | " + " | ".join(robots) + " |",
             "|---|" + "---|" * len(robots)]
    for name in controllers:
        cells = []
        for robot in robots:
            entry = summary[robot].get(name)
            cells.append("—" if entry is None else
                         f"{_held_out(entry['held_out']['default'])} → "
                         f"{_held_out(entry['held_out']['tuned'])}")
        lines.append(f"| `{name}` | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True,
                        help="folder of the gains files and summary.json")
    parser.add_argument("--studies", type=Path, default=Path("absmc-out/tune-all"),
                        help="folder of the studies, one per robot and controller")
    parser.add_argument("--robots", default=",".join(DEFAULT_ROBOTS))
    parser.add_argument("--controllers", default=",".join(CONTROLLERS))
    parser.add_argument("--budget", type=int, default=40, help="candidates per controller")
    parser.add_argument("--trials", type=int, default=8, help="trials per candidate")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--scheduler", default=None, help="a running Dask scheduler's address")
    parser.add_argument("--duration", type=float, default=None,
                        help="trial length [s] (default: absmc tune's)")
    args = parser.parse_args(argv)
    options = {"workers": args.workers, "scheduler": args.scheduler}
    if args.duration is not None:
        options["duration"] = args.duration
    controllers = args.controllers.split(",")
    summary = {}
    try:
        _check_summary(args.out / "summary.json")
        _check_summary(args.out / "summary.md")
        args.out.mkdir(parents=True, exist_ok=True)
        for robot in args.robots.split(","):
            summary[robot] = tune_robot(robot, controllers, args.out, args.studies,
                                        args.budget, args.trials, **options)
    except absmc.AbsmcError as exc:
        print(f"tune_all: {exc}", file=sys.stderr)
        return 1
    text = json.dumps({"written_by": WRITER, **summary}, indent=1, default=str) + "\n"
    write_atomically(args.out / "summary.json", lambda tmp: tmp.write_text(text))
    table = summary_table(summary)
    write_atomically(args.out / "summary.md", lambda tmp: tmp.write_text(table))
    print(f"wrote {', '.join(f'{r}.toml' for r in summary)}, summary.json and summary.md "
          f"to {args.out}/")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
