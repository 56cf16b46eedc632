"""``absmc.bench``: the grid's trials, cached, on Dask; rows.csv and the report (§14).

Everything the bench needs is checked before its output folder is touched: the names
(:func:`absmc.bench.grid.make_grid`), each robot (loaded here), each gains file (read for
each robot, :func:`absmc.read_gains_file`), each controller's gains on each robot, and
each (robot, plant, scenario) set up once. The output folder is an absmc run folder
(:mod:`absmc.output`) of the command ``bench``; its cache (:mod:`absmc.bench.cache`)
lives in the folder itself while the bench runs. The cells the cache lacks run on a Dask
cluster (:func:`absmc.cluster.run_tasks`: a LocalCluster by default, or a scheduler's),
each row cached as it arrives; rows.csv then holds every cell's row in the grid's order,
so its bytes do not depend on which worker ran what, or on a worker lost mid-run.
"""

from __future__ import annotations

import importlib
import importlib.util
import json
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from absmc.bench.cache import CACHE_FILE, Cache, absmc_version, cell_key, robot_identity
from absmc.bench.grid import BenchGrid, Cell, make_grid
from absmc.bench.plants import plant_key
from absmc.bench.rows import rows_csv
from absmc.bench.trial import prepared, run_cell
from absmc.errors import GainsError

#: What a progress callback is given: (stage, done, total); stages "cached" (once, before
#: the runs: the cells found in the cache of all of them) and "cells" (after each computed
#: cell, of those to compute).
Progress = Callable[[str, int, int], None]


@dataclass(frozen=True)
class BenchResult:
    """A finished bench.

    Attributes:
        grid: What it ran.
        rows: Every cell's row, in the grid's order (:data:`absmc.bench.rows.ROW_FIELDS`).
        paths: The files written, by name.
        computed: Cells run this time.
        cached: Cells found in the cache.
        retried: Cells Dask ran more than once, after losing a worker.
        notes: One line each: what the defaults left out, what the report did.
    """

    grid: BenchGrid
    rows: list[dict]
    paths: dict[str, Path]
    computed: int
    cached: int
    retried: int
    notes: tuple[str, ...]


def bench(controllers: Iterable[str] | None = None, robots: Iterable[str] | None = None,
          plants: Iterable[str] | None = None, scenarios: Iterable[str] | None = None, *,
          out: str | Path, seeds: int | None = None, duration: float | None = None,
          gains_files: Iterable[tuple[str | None, str | Path]] = (),
          scheduler: str | None = None, workers: int = 2,
          progress: Progress | None = None) -> BenchResult:
    """Run the bench of these names (``None``: the defaults, :mod:`absmc.bench.grid`) into ``out``.

    Args:
        controllers: Controller names, or ``None`` (every registered controller).
        robots: Robot specs, or ``None`` (:data:`~absmc.bench.grid.DEFAULT_ROBOTS`).
        plants: ``pinocchio`` and/or ``mujoco``, or ``None`` (both, where mujoco is there).
        scenarios: Scenario names, or ``None`` (all of them).
        out: The output folder: new, empty, or an earlier ``absmc bench``'s, whose cache
            it reuses.
        seeds: Seeds per cell (default :data:`~absmc.bench.grid.DEFAULT_SEEDS`).
        duration: Run length of each trial [s] (default
            :data:`~absmc.bench.grid.DEFAULT_DURATION`).
        gains_files: Gains files, ``(robot, path)`` pairs: ``robot`` ``None`` for a file
            read for every robot that has no file of its own.
        scheduler: ``tcp://HOST:PORT`` of a Dask scheduler; a LocalCluster when ``None``.
        workers: The LocalCluster's worker processes.
        progress: Called as the bench goes (:data:`Progress`).

    Raises:
        ConfigurationError: Bad input (an unknown name, seeds < 1, ...).
        RobotModelError: A robot cannot be loaded.
        GainsError: A gains file cannot be read, or holds unknown or invalid gains.
        OutputError: ``out`` is not writable, or holds files absmc did not write or
            another command's run.
        ClusterError: The Dask cluster failed.
    """
    from absmc.bench import grid as defaults

    grid = make_grid(controllers, robots, plants, scenarios,
                     seeds=defaults.DEFAULT_SEEDS if seeds is None else seeds,
                     duration=defaults.DEFAULT_DURATION if duration is None else duration)
    return run_bench(grid, out, gains_files=gains_files, scheduler=scheduler,
                     workers=workers, progress=progress)


def run_bench(grid: BenchGrid, out: str | Path, *,
              gains_files: Iterable[tuple[str | None, str | Path]] = (),
              scheduler: str | None = None, workers: int = 2,
              progress: Progress | None = None) -> BenchResult:
    """:func:`bench` of a made grid (the command line's entry)."""
    from absmc.cluster import check_workers, scheduler_address
    from absmc.output import keep_in_place, run_folder

    check_workers(workers)
    if scheduler is not None:
        scheduler_address(scheduler)
    cells = checked_cells(grid, gains_files)
    with run_folder(out, "bench") as run:  # checked and locked before anything runs
        cache = Cache(keep_in_place(run, (CACHE_FILE,))[CACHE_FILE])
        missing = [(c, k) for c, k in cells if k not in cache]
        if progress is not None:
            progress("cached", len(cells) - len(missing), len(cells))
        retried = _compute(missing, cache, scheduler, workers, progress) if missing else 0
        rows = [cache[k] for _, k in cells]
        paths, notes = _write(run.path, grid, rows, cache)
        final = run.final(paths)
    return BenchResult(grid, rows, final, len(missing), len(cells) - len(missing), retried,
                       grid.notes + notes)


def checked_cells(grid: BenchGrid, gains_files=()) -> list[tuple[Cell, str]]:
    """Every cell of ``grid`` with its cache key, in the grid's order, all checked.

    Raises:
        RobotModelError, GainsError, ConfigurationError, ReferenceLimitError: A robot,
            gains file, controller's gains or scenario that cannot run.
    """
    import warnings

    from absmc.cluster import worker_robot

    cells = []
    for spec in grid.robots:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            robot = worker_robot(spec)
            gains = robot_gains(grid, spec, robot, gains_files)
        identity = robot_identity(spec, robot)
        for plant in grid.plants:
            for name in grid.scenarios:
                scenario_key = grid.scenario(name).key()
                for controller in grid.controllers:
                    law, source = gains[controller]
                    for seed in range(grid.seeds):
                        cell = Cell(controller, spec, plant, name, seed, grid.duration,
                                    grid.dt, law, source)
                        cells.append((cell, cell_key(cell, identity, plant_key(plant),
                                                     scenario_key, absmc_version())))
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    prepared(cells[-1][0], robot)  # the scenario and plant set up once
    return cells


def robot_gains(grid: BenchGrid, spec: str, robot, gains_files=()) -> dict:
    """Each controller's (gains, source) on ``robot``: its file's, else its default rule.

    Raises:
        GainsError: The file cannot be read, or a controller refuses its gains on ``robot``.
    """
    from absmc.controllers import make_controller
    from absmc.gains_file import read_gains_file
    from absmc.track import TrackScenario

    files = dict(gains_files)
    path = files.get(spec, files.get(None))
    from_file = {} if path is None else read_gains_file(path, robot)
    out = {}
    for name in grid.controllers:
        law = TrackScenario(controllers=(name,),
                            controller_gains=tuple(from_file.items())).law_gains(name, robot)
        try:
            make_controller(name, robot, law, grid.dt)
        except GainsError as exc:
            raise GainsError(f"{name} on {spec}: {exc}") from None
        out[name] = (law, "file" if name in from_file else "rule")
    return out


def _compute(missing: list[tuple[Cell, str]], cache: Cache, scheduler, workers: int,
             progress: Progress | None) -> int:
    """Run the ``missing`` cells on the cluster, caching each row as it arrives: the retried.

    The cells go to the cluster in a fixed shuffle of the grid's order (whose first cells,
    the 2-joint arm's, are its fastest), so that the pace of those done so far, which the
    progress line's time left comes from, is the whole run's; rows are kept by key.
    """
    from absmc.cluster import NO_WORKER_TIMEOUT_S, connected, run_tasks

    shuffled = [missing[i] for i in np.random.default_rng(0).permutation(len(missing))]

    def arrived(index: int, row: dict) -> None:
        cache.add(shuffled[index][1], row)

    report = None if progress is None else (
        lambda done: progress("cells", done, len(missing)))
    with connected(scheduler, workers) as client:
        _, retried = run_tasks(client, run_cell, [(c,) for c, _ in shuffled], progress=report,
                               no_worker_timeout=NO_WORKER_TIMEOUT_S,
                               scheduler=scheduler or "of the local cluster",
                               on_result=arrived)
    return retried


def _write(out: Path, grid: BenchGrid, rows: list[dict], cache: Cache
           ) -> tuple[dict[str, Path], tuple[str, ...]]:
    """rows.csv, bench.json, the cache, and the report's files if it is there, into ``out``."""
    from absmc.output import write_json, write_text

    paths = {"rows.csv": write_text(out / "rows.csv", rows_csv(rows)),
             CACHE_FILE: write_text(out / CACHE_FILE, cache.text())}
    paths["bench.json"] = write_json(out / "bench.json", {
        "absmc": absmc_version(), "grid": grid.to_dict(), "trials": len(rows),
        "diverged": sum(r["diverged"] for r in rows),
        "faulted": sum(r["faulted"] for r in rows)})
    if importlib.util.find_spec("absmc.bench.report") is None:
        return paths, ("no report: absmc.bench.report is not there yet",)
    report = importlib.import_module("absmc.bench.report")
    written = report.write_report(out, rows, grid)
    if isinstance(written, dict):
        paths.update(written)
    return paths, ()


def bench_json(path: str | Path) -> dict:
    """A bench.json's document."""
    return json.loads(Path(path).read_text(encoding="utf-8"))
