"""The study: candidates asked in fixed batches, their trials on Dask, told in order (§13.3).

Which candidate comes next is a function of the seed and of the scores before it only,
however the study is run: the sampler (Optuna's seeded TPE, or CMA-ES) works on an
in-memory study that is replayed from the record at every start. Candidates come in
batches of ``config.batch``: batch b asks candidates bB … bB + B − 1 (always all B, also
past the budget), then tells their scores in order. Candidate 0 is the default rule
(every factor 1). A candidate the record holds is not run again: its score is told from
the record, after checking that the replay asked the same factors. So a study resumed
after an interruption, or continued to a larger budget, asks exactly the candidates of a
study run straight, and on a cluster of any size the same ones as locally.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass

from absmc.errors import ConfigurationError, GainsError
from absmc.tune.config import TuneConfig
from absmc.tune.objective import TrialCost, score
from absmc.tune.record import Record, completed
from absmc.tune.space import SearchSpace
from absmc.tune.trial import run_candidate_trial


@dataclass
class StudyTimes:
    """Where a study's time went [s] (the overhead measurement of scripts/benchmark.py).

    Attributes:
        sampler: In the sampler and the record (Optuna): asking, telling, the database.
        cluster: Waiting for the batches' trials on the cluster (Dask), wall time.
        trials: The trials' own run time, summed over the workers.
        evaluated: Candidates run in this call (not read from the record).
        retried: Trials Dask ran again after losing a worker.
    """

    sampler: float = 0.0
    cluster: float = 0.0
    trials: float = 0.0
    evaluated: int = 0
    retried: int = 0


def make_sampler(config: TuneConfig, space: SearchSpace):
    """The seeded sampler of ``config.sampler``: TPE (default) or CMA-ES from factor 1."""
    import optuna

    if config.sampler == "cmaes":
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return optuna.samplers.CmaEsSampler(seed=config.seed, x0=space.default_factors())
    return optuna.samplers.TPESampler(seed=config.seed, constant_liar=True)


def shadow_study(config: TuneConfig, space: SearchSpace):
    """The sampler's in-memory study, its first candidate the default rule."""
    import optuna

    study = optuna.create_study(direction="minimize", sampler=make_sampler(config, space))
    study.enqueue_trial(space.default_factors())
    return study


def run_study(config: TuneConfig, space: SearchSpace, record: Record, run_tasks: Callable,
              progress: Callable[[int, dict[int, dict]], None] | None = None
              ) -> tuple[dict[int, dict], StudyTimes]:
    """The study to ``config.budget`` candidates: each candidate's entry, and the times.

    Args:
        config: The tune.
        space: The controller's search space.
        record: The study's record (read, then written candidate by candidate).
        run_tasks: ``run_tasks(function, tasks)`` → (results, retried) on the cluster.
        progress: Called after each batch with the candidates done and all entries.

    Returns:
        Candidate number → its entry (:func:`absmc.tune.record.completed`), and where the
        time went.

    Raises:
        ConfigurationError: The record's candidates are not the replay's (another sampler
            version made it), or a trial is refused for every candidate.
    """
    times, done = StudyTimes(), completed(record.study)
    tic = time.perf_counter()
    shadow, distributions = shadow_study(config, space), space.distributions()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Optuna's experimental and fallback warnings
        for start in range(0, config.budget, config.batch):
            asked = [shadow.ask(distributions) for _ in range(config.batch)]
            numbers = range(start, min(start + config.batch, config.budget))
            _check_replay(asked, numbers, done)
            todo = [k for k in numbers if k not in done]
            times.sampler += time.perf_counter() - tic
            if todo:
                done.update(_evaluate(config, space, record, run_tasks,
                                      {k: asked[k - start].params for k in todo}, times))
            tic = time.perf_counter()
            for k in numbers:
                shadow.tell(asked[k - start], done[k]["score"])
            if progress is not None:
                progress(numbers[-1] + 1, done)
    record.flush()
    times.sampler += time.perf_counter() - tic
    return {k: done[k] for k in range(config.budget)}, times


def _check_replay(asked, numbers, done: dict[int, dict]) -> None:
    """Refuse a record whose candidates the replayed sampler does not ask again."""
    for k in numbers:
        if k in done and done[k]["factors"] != asked[k - numbers[0]].params:
            raise ConfigurationError(
                f"the study's candidate {k} is not the one its sampler asks now (the record "
                "was made by another version of Optuna or absmc): choose another folder")


def _evaluate(config: TuneConfig, space: SearchSpace, record: Record, run_tasks: Callable,
              factors: dict[int, dict], times: StudyTimes) -> dict[int, dict]:
    """Run the candidates ``factors`` (number → factors) on every trial; their entries."""
    tic = time.perf_counter()
    gains, refused = {}, {}
    for k, f in factors.items():
        try:
            gains[k] = space.gains(f)
        except GainsError as exc:  # a condition of the law: infeasible, not an error
            refused[k] = str(exc)
    tasks = [(config, gains[k], config.seed + i) for k in gains for i in range(config.trials)]
    times.sampler += time.perf_counter() - tic
    tic = time.perf_counter()
    results, retried = run_tasks(run_candidate_trial, tasks) if tasks else ([], 0)
    times.cluster += time.perf_counter() - tic
    tic = time.perf_counter()
    times.retried += retried
    times.evaluated += len(factors)
    out, it = {}, iter(results)
    for k, f in factors.items():
        costs = ([next(it) for _ in range(config.trials)] if k in gains else
                 [TrialCost.infeasible(config.seed + i, f"gains refused: {refused[k]}")
                  for i in range(config.trials)])
        times.trials += sum(c.elapsed_s for c in costs)
        out[k] = entry(f, costs)
        record.add(k, space.distributions(), out[k])
    times.sampler += time.perf_counter() - tic
    return out


def entry(factors: dict[str, float], costs: list[TrialCost]) -> dict:
    """A candidate's entry: its factors, score, feasibility, first reason and trial costs."""
    reasons = [c.reason for c in costs if not c.feasible]
    return {"factors": dict(factors), "score": score(costs),
            "costs": [c.to_dict() for c in costs], "feasible": not reasons,
            "reason": reasons[0] if reasons else ""}
