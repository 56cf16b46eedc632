"""``absmc.tune``: a study in its output folder, the held-out comparison, the files (§13).

The output folder is an absmc run folder (:mod:`absmc.output`) of the command ``tune``:
checked and locked before anything runs, its earlier run replaced all at once at the end.
The study's database alone lives in the folder itself while the study runs
(:func:`absmc.output.keep_in_place`), so an interrupted tune leaves its completed
candidates there for the next one.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

from absmc.gains import LawGains
from absmc.tune.config import HELD_OUT_OFFSET, TuneConfig
from absmc.tune.record import DATABASE, Record, check_record, completed, copy_database
from absmc.tune.report import held_out_summary, write_files
from absmc.tune.space import SearchSpace, search_space
from absmc.tune.study import StudyTimes, run_study
from absmc.tune.trial import run_candidate_trial

#: What a progress callback is given: (stage, done, total, best score so far or None);
#: stages "candidates" (after each batch), "trials" (after each trial of a batch) and
#: "held-out" (after each held-out trial).
Progress = Callable[[str, int, int, "float | None"], None]


@dataclass(frozen=True)
class TuneResult:
    """What a tune found (:func:`absmc.tune`).

    Attributes:
        config: The tune.
        best_gains: The best candidate's gains (those of the gains file).
        best_factors: Its factors on the default rule, per tuned gain.
        best_score: Its score on the tuning trials (docs/design.md §13.2).
        best_candidate: Its number (0: the default rule itself).
        default_gains: The default rule's gains on the robot.
        default_score: The default rule's score on the tuning trials (candidate 0).
        held_out: ``{"default": ..., "tuned": ...}``: each gain set on the held-out trials
            (:func:`absmc.tune.report.held_out_summary`).
        candidates: Every candidate's entry: factors, score, feasibility, trial costs.
        paths: The files written, by name.
        times: Where the study's time went.
    """

    config: TuneConfig
    best_gains: LawGains
    best_factors: dict[str, float]
    best_score: float
    best_candidate: int
    default_gains: LawGains
    default_score: float
    held_out: dict
    candidates: dict[int, dict]
    paths: dict[str, Path]
    times: StudyTimes

    def to_dict(self) -> dict:
        """tune.json: the numbers (not the paths, not the times)."""
        return {"config": self.config.identity() | {"budget": self.config.budget,
                                                    "held_out": self.config.held_out_trials},
                "best_candidate": self.best_candidate, "best_score": self.best_score,
                "best_factors": self.best_factors, "best_gains": self.best_gains.to_dict(),
                "default_score": self.default_score,
                "default_gains": self.default_gains.to_dict(), "held_out": self.held_out,
                "candidates": [{"candidate": k, **self.candidates[k]}
                               for k in sorted(self.candidates)]}


def tune(robot: str | Path, controller: str = "ndo_absmc", *, budget: int = 40, trials: int = 8,
         seed: int = 0, out: str | Path, scheduler: str | None = None, workers: int = 2,
         progress: Progress | None = None, **options) -> TuneResult:
    """Tune ``controller``'s gains on ``robot`` and write the results into ``out`` (§13).

    Args:
        robot: ``"paper"``, an example-robot-data name or a URDF path.
        controller: A registered controller's name.
        budget: Candidates of the study in all (an earlier run's in ``out`` count).
        trials: Monte Carlo trials per candidate (seeds ``seed + i``).
        seed: Seed of the trials and the sampler.
        out: The output folder: new, empty, or an earlier ``absmc tune``'s of the same
            configuration, whose study it resumes or continues.
        scheduler: ``tcp://HOST:PORT`` of a Dask scheduler; a LocalCluster when ``None``.
        workers: The LocalCluster's worker processes.
        progress: Called as the study goes (:data:`Progress`).
        **options: More of :class:`TuneConfig` (``duration``, ``sampler``, ``payload_kg``…).

    Returns:
        The result; its files are in ``out``: gains.toml, study.png, summary.md,
        tune.json and study.db.

    Raises:
        ConfigurationError: Bad input (unknown controller, budget or trials < 1, …).
        OutputError: ``out`` is not writable, holds files absmc did not write, another
            command's run, or another configuration's study.
        ClusterError: The Dask cluster failed.
    """
    config = TuneConfig(robot=str(robot), controller=controller, budget=budget,
                        trials=trials, seed=seed, **options).absolute()
    return run_tune(config, out, scheduler=scheduler, workers=workers, progress=progress)


def run_tune(config: TuneConfig, out: str | Path, *, scheduler: str | None = None,
             workers: int = 2, progress: Progress | None = None) -> TuneResult:
    """:func:`tune` of a made :class:`TuneConfig` (the command line's entry)."""
    from absmc.cluster import check_workers, connected, scheduler_address, worker_robot
    from absmc.output import keep_in_place, run_folder

    check_workers(workers)
    if scheduler is not None:
        scheduler_address(scheduler)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        robot = worker_robot(config.robot, config.joints, config.mount_fixed)
    space = search_space(config.controller, robot)
    with run_folder(out, "tune") as run:  # checked and locked before anything runs
        check_record(run.target / DATABASE, config)
        db = keep_in_place(run, (DATABASE, f"{DATABASE}-journal"))[DATABASE]
        record = Record(db, config)
        try:
            _resumed(config, record, progress)
            with connected(scheduler, workers) as client:
                tasks = _tasks_on(client, scheduler, progress)
                candidates, times = run_study(config, space, record, tasks,
                                              _on_batch(config, progress))
                result = _result(config, space, candidates, times, tasks)
        finally:
            record.close()
        copy_database(db, run.path / DATABASE)
        paths = write_files(run.path, robot, result)
        paths[DATABASE] = run.path / DATABASE
        final = run.final(paths)
    return replace(result, paths=final)


def _resumed(config: TuneConfig, record: Record, progress: Progress | None) -> None:
    """Report the candidates the record holds already, as stage "resumed"."""
    if progress is not None:
        known = [e["score"] for k, e in completed(record.study).items() if k < config.budget]
        progress("resumed", len(known), config.budget, min(known) if known else None)


def _tasks_on(client, scheduler: str | None, progress: Progress | None) -> Callable:
    """``run_tasks(function, tasks)`` on ``client`` (:func:`absmc.cluster.run_tasks`)."""
    from absmc.cluster import NO_WORKER_TIMEOUT_S, run_tasks

    def run(function, tasks, stage: str = "trials"):
        report = None if progress is None else (
            lambda done: progress(stage, done, len(tasks), None))
        return run_tasks(client, function, tasks, progress=report,
                         no_worker_timeout=NO_WORKER_TIMEOUT_S,
                         scheduler=scheduler or "of the local cluster")

    return run


def _on_batch(config: TuneConfig, progress: Progress | None):
    """run_study's batch callback, as a "candidates" progress report."""
    if progress is None:
        return None
    return lambda done, entries: progress("candidates", done, config.budget,
                                          min(entries[k]["score"] for k in range(done)))


def _result(config: TuneConfig, space: SearchSpace, candidates: dict[int, dict],
            times: StudyTimes, tasks: Callable) -> TuneResult:
    """The best candidate (the lowest score, the earliest of equals) and the held-out runs."""
    best = min(candidates, key=lambda k: (candidates[k]["score"], k))
    factors = candidates[best]["factors"]
    gains = space.gains(factors)
    seeds = [config.seed + HELD_OUT_OFFSET + i for i in range(config.held_out_trials)]
    sets = [space.base] if best == 0 else [space.base, gains]
    results, retried = tasks(run_candidate_trial, [(config, g, s) for g in sets for s in seeds],
                             "held-out")
    times.retried += retried
    n = len(seeds)
    default = held_out_summary(results[:n])
    tuned = default if best == 0 else held_out_summary(results[n:])
    return TuneResult(config, gains, dict(factors), candidates[best]["score"], best,
                      space.base, candidates[0]["score"], {"default": default, "tuned": tuned},
                      candidates, {}, times)
