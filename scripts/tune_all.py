"""Tune every controller on every bench robot by one rule, and write one gains file per robot.

The tuned half of docs/benchmark/ (docs/design.md §14): each registered controller is tuned
by ``absmc tune`` (docs/design.md §13) on each robot with the same budget, the same seeded
trials and the same objective, each study in its own folder under ``OUT/ROBOT/CONTROLLER``
(a rerun resumes or reuses it); then the best gains of every controller on a robot go into
``OUT/ROBOT.toml``, the file ``absmc bench --gains-file ROBOT=OUT/ROBOT.toml`` reads.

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
from absmc.gains_file import write_gains_file


def tune_robot(robot: str, controllers: list[str], out: Path, budget: int, trials: int,
               workers: int) -> dict:
    """Tune each controller on ``robot``; its gains file; a summary line per controller."""
    gains, summary = {}, {}
    for name in controllers:
        t0 = time.perf_counter()
        result = absmc.tune(robot, name, budget=budget, trials=trials,
                            out=out / robot / name, workers=workers)
        gains[name] = result.best_gains
        summary[name] = {"default_score": result.default_score,
                         "best_score": result.best_score,
                         "best_candidate": result.best_candidate,
                         "held_out": result.held_out,
                         "seconds": round(time.perf_counter() - t0, 1)}
        print(f"  {robot:<6s} {name:<20s} J90 {result.default_score:10.4g} -> "
              f"{result.best_score:10.4g}  ({summary[name]['seconds']:.0f} s)", flush=True)
    command = (f"python scripts/tune_all.py --budget {budget} --trials {trials} "
               f"--out {out}")
    write_gains_file(out / f"{robot}.toml", worker_robot(robot), gains,
                     header=f"absmc tune of every controller on {robot}\n{command}")
    return summary


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="folder of the studies and files")
    parser.add_argument("--robots", default=",".join(DEFAULT_ROBOTS))
    parser.add_argument("--controllers", default=",".join(CONTROLLERS))
    parser.add_argument("--budget", type=int, default=40, help="candidates per controller")
    parser.add_argument("--trials", type=int, default=8, help="trials per candidate")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args(argv)
    controllers = args.controllers.split(",")
    summary = {}
    try:
        for robot in args.robots.split(","):
            summary[robot] = tune_robot(robot, controllers, args.out, args.budget, args.trials,
                                        args.workers)
    except absmc.AbsmcError as exc:
        print(f"tune_all: {exc}", file=sys.stderr)
        return 1
    (args.out / "summary.json").write_text(json.dumps(summary, indent=1, default=str) + "\n")
    print(f"wrote {args.out}/{{{','.join(summary)}}}.toml and summary.json")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
