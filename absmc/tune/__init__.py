"""``absmc tune``: a controller's gains found by Optuna over seeded Monte Carlo trials (§13).

The same way for every controller (docs/design.md §13): the search space is declared
beside the controller's gains (:mod:`~absmc.tune.space`), the objective is written once
(:mod:`~absmc.tune.objective`), the trials are absmc montecarlo's draws
(:mod:`~absmc.tune.trial`), the study asks fixed batches and replays its sampler from its
record so that it is deterministic and resumable (:mod:`~absmc.tune.study`,
:mod:`~absmc.tune.record`), the trials run on the Dask cluster of :mod:`absmc.cluster`,
and :mod:`~absmc.tune.report` writes the gains file, study.png, summary.md and tune.json.
"""

from absmc.tune.config import TuneConfig
from absmc.tune.run import TuneResult, run_tune, tune

__all__ = ["TuneConfig", "TuneResult", "run_tune", "tune"]
