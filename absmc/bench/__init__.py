"""``absmc bench``: every controller on every arm, plant, scenario and seed (docs/design.md §14).

The grid (:mod:`~absmc.bench.grid`) of controllers × robots × plants
(:mod:`~absmc.bench.plants`) × scenarios (:mod:`~absmc.bench.scenarios`) × seeds; one
trial per cell (:mod:`~absmc.bench.trial`) gives one row (:mod:`~absmc.bench.rows`,
:data:`ROW_FIELDS`) of per-trial scalars (:mod:`~absmc.bench.measures`); each cell is
cached by a hash of what determines it (:mod:`~absmc.bench.cache`), the others run on
Dask (:mod:`~absmc.bench.run`); the statistics and the report (leaderboard.md, figures)
are :mod:`absmc.bench.stats`'s and :mod:`absmc.bench.report`'s, from the rows.
"""

from absmc.bench.grid import BenchGrid, make_grid
from absmc.bench.rows import ROW_FIELDS, read_rows
from absmc.bench.run import BenchResult, bench, run_bench

__all__ = ["ROW_FIELDS", "BenchGrid", "BenchResult", "bench", "make_grid", "read_rows",
           "run_bench"]
