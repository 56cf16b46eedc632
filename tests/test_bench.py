"""absmc bench (docs/design.md §14): the rows, the cache, the bytes of rows.csv, bad input.

Tiny grids (2 controllers × paper × pinocchio × 2 scenarios × 2 seeds of 0.3 s). The trials
run in this process through ``inline`` (absmc.cluster's run_tasks, and connected, replaced
by a loop that calls the trial and counts it); tests/test_bench_distributed.py runs them on
Dask clusters.
"""

from __future__ import annotations

import contextlib
import math
import warnings

import pytest

import absmc
import absmc.cluster
from absmc.bench import ROW_FIELDS, make_grid, read_rows
from absmc.bench.cache import CACHE_FILE, Cache
from absmc.bench.grid import Cell
from absmc.bench.rows import FLOAT_FIELDS, rows_csv
from absmc.bench.run import bench, run_bench
from absmc.bench.scenarios import SCENARIOS
from absmc.bench.trial import run_cell
from absmc.cli import main
from absmc.errors import AbsmcError, ConfigurationError, GainsError, OutputError
from absmc.gains_file import gains_text

TINY = dict(controllers=["ndo_absmc", "smc"], robots=["paper"], plants=["pinocchio"],
            scenarios=["nominal", "noise_delay"], seeds=2, duration=0.3)
ARGS = ["bench", "--controllers", "ndo_absmc,smc", "--robots", "paper", "--plants",
        "pinocchio", "--scenarios", "nominal,noise_delay", "--seeds", "2", "--duration", "0.3"]


@pytest.fixture
def inline(monkeypatch):
    """Trials in this process, in order; ``inline.cells`` lists the cells run."""
    cells = []

    @contextlib.contextmanager
    def connected(scheduler, workers):
        yield None

    def run_tasks(client, function, tasks, *, progress=None, on_result=None, **_):
        results = []
        for i, task in enumerate(tasks):
            cells.append(task[0])
            results.append(function(*task))
            if on_result is not None:
                on_result(i, results[-1])
            if progress is not None:
                progress(i + 1)
        return results, 0

    monkeypatch.setattr(absmc.cluster, "connected", connected)
    monkeypatch.setattr(absmc.cluster, "run_tasks", run_tasks)
    inline.cells = cells
    return inline


def test_rows_have_the_schema_and_sane_values(inline, tmp_path):
    result = bench(out=tmp_path / "out", **TINY)
    rows = result.rows
    assert len(rows) == 8 and result.computed == 8 and result.cached == 0
    assert [list(r) for r in rows] == [list(ROW_FIELDS)] * 8
    assert [(r["scenario"], r["controller"], r["seed"]) for r in rows] == [
        (s, c, k) for s in TINY["scenarios"] for c in TINY["controllers"] for k in (0, 1)]
    for r in rows:
        assert not r["diverged"] and not r["faulted"] and r["error"] == ""
        assert r["gains_source"] == "rule" and r["torque_limit_violations"] == 0
        assert 0 < r["rms_error_rad"] <= r["max_abs_error_rad"] <= 0.5
        assert r["max_abs_error_rad"] == pytest.approx(0.1)  # absmc track's initial offset
        assert 0 < r["ise_rad2_s"] < r["iae_rad_s"] * r["max_abs_error_rad"] * 1.0001
        assert r["iae_rad_s"] <= r["max_abs_error_rad"] * 0.3 + 1e-12
        assert 0 < r["peak_abs_torque_Nm"] <= 200.0  # the paper arm's effort limits
        assert r["peak_abs_torque_rate_Nm_per_s"] >= r["torque_variation_Nm_per_s"] / 2
        assert r["tau_sq_integral_N2m2s"] <= 2 * r["peak_abs_torque_Nm"] ** 2 * 0.3 + 1e-9
        assert math.isnan(r["settling_time_s"])  # 0.3 s: still in the blend
        assert math.isfinite(r["cost_J"]) and r["cost_J"] > 0
        assert math.isfinite(r["observer_error_rms_Nm"]) == (r["controller"] == "ndo_absmc")
    # the noise changes the seeds' runs, and the seeds' disturbances differ
    by = {(r["scenario"], r["controller"], r["seed"]): r for r in rows}
    assert by["noise_delay", "smc", 0]["iae_rad_s"] != by["nominal", "smc", 0]["iae_rad_s"]
    assert by["nominal", "smc", 0]["tau_sq_integral_N2m2s"] != by[
        "nominal", "smc", 1]["tau_sq_integral_N2m2s"]
    text = (tmp_path / "out" / "rows.csv").read_text()
    assert text == rows_csv(rows) == rows_csv(read_rows(tmp_path / "out" / "rows.csv"))


def test_a_diverging_run_is_a_row_with_nan_metrics():
    law = absmc.CONTROLLERS["nftsmc"].gains_class.for_robot(absmc.load_robot("ur5"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        row = run_cell(Cell("nftsmc", "ur5", "pinocchio", "rate_limited", 0, 6.0, 1e-3, law,
                            "rule"))
    assert list(row) == list(ROW_FIELDS)
    assert row["diverged"] and not row["faulted"] and "diverged" in row["error"]
    assert row["torque_limit_violations"] == -1
    assert all(math.isnan(row[k]) for k in FLOAT_FIELDS)


def test_a_rerun_computes_nothing_and_writes_the_same_bytes(inline, tmp_path):
    out = tmp_path / "out"
    first = bench(out=out, **TINY)
    csv = (out / "rows.csv").read_bytes()
    assert len(inline.cells) == 8
    again = bench(out=out, **TINY)
    assert len(inline.cells) == 8 and again.computed == 0 and again.cached == 8
    assert (out / "rows.csv").read_bytes() == csv
    assert rows_csv(again.rows) == rows_csv(first.rows)
    # another folder, computed afresh: the same bytes
    bench(out=tmp_path / "other", **TINY)
    assert (tmp_path / "other" / "rows.csv").read_bytes() == csv


def test_a_changed_gain_recomputes_only_its_cells(inline, tmp_path):
    out = tmp_path / "out"
    bench(out=out, **TINY)
    robot = absmc.load_robot("paper")
    law = absmc.Gains.for_robot(robot)
    path = tmp_path / "gains.toml"
    path.write_text(gains_text(robot, {"ndo_absmc": law.__class__(
        **{**law.__dict__, "c1": 5.0})}, header="# absmc gains file"))
    done = len(inline.cells)
    result = bench(out=out, gains_files=((None, path),), **TINY)
    rerun = inline.cells[done:]
    assert len(rerun) == 4 and {c.controller for c in rerun} == {"ndo_absmc"}
    assert result.computed == 4 and result.cached == 4
    assert [r["gains_source"] for r in result.rows if r["controller"] == "ndo_absmc"] == [
        "file"] * 4


def test_an_interrupted_bench_keeps_its_finished_cells(inline, tmp_path, monkeypatch):
    from absmc.bench import run  # the module (absmc.bench is the function)

    calls = []

    def stop_at_third(cell):
        calls.append(cell)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return run_cell(cell)

    monkeypatch.setattr(run, "run_cell", stop_at_third)
    with pytest.raises(KeyboardInterrupt):
        bench(out=tmp_path / "out", **TINY)
    assert not (tmp_path / "out" / "rows.csv").exists()
    assert len(Cache(tmp_path / "out" / CACHE_FILE).rows) == 2
    monkeypatch.setattr(run, "run_cell", run_cell)
    assert bench(out=tmp_path / "out", **TINY).computed == 6


def test_a_torn_last_cache_line_is_ignored(tmp_path):
    path = tmp_path / CACHE_FILE
    cache = Cache(path)
    row = dict.fromkeys(ROW_FIELDS, "x") | {k: math.nan for k in FLOAT_FIELDS}
    cache.add("a", row)
    path.write_text(path.read_text() + '{"key": "b", "ro')
    again = Cache(path)
    assert list(again.rows) == ["a"] and math.isnan(again["a"]["cost_J"])
    again.add("c", row)
    assert list(Cache(path).rows) == ["a", "c"]


def test_the_scenarios_turn_into_track_scenarios():
    robot = absmc.load_robot("paper")
    law = absmc.Gains.for_robot(robot)
    made = {name: s.track_scenario(robot, seed=3, duration=1.0, dt=1e-3,
                                   controller="ndo_absmc", gains=law)
            for name, s in SCENARIOS.items()}
    assert made["payload"].payload_kg == 0.5  # a quarter of the 2 kg arm, under 1 kg
    assert made["mass_error"].mass_error == 0.2
    assert made["noise_delay"].sensor.delay_steps == 2 and made["noise_delay"].sensor.seed == 3
    assert made["rate_limited"].safety.torque_rate_limit == (1000.0, 1000.0)
    assert made["nominal"].safety is None and made["nominal"].payload_kg == 0
    assert SCENARIOS["friction"].extra_disturbance(robot.effort_limit * 0 + 1) is not None


@pytest.mark.parametrize("args, message", [
    (["--controllers", "nope"], "unknown controller 'nope'"),
    (["--scenarios", "storm"], "unknown scenario 'storm'"),
    (["--plants", "bullet"], "unknown plant 'bullet'"),
    (["--robots", "no_such_robot"], "unknown robot 'no_such_robot'"),
    (["--seeds", "0"], "seeds = 0 must be a whole number ≥ 1"),
])
def test_bad_input_is_one_line_and_writes_nothing(args, message, tmp_path, capsys):
    out = tmp_path / "out"
    assert main([*ARGS, *args, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert list(tmp_path.iterdir()) == []


def test_bad_gains_files_are_refused_before_anything_is_written(tmp_path, capsys):
    unknown = tmp_path / "unknown.toml"
    unknown.write_text("# absmc gains file\n[ndo_absmc]\nc1 = 4.0\nzeta = 2.0\n")
    invalid = tmp_path / "invalid.toml"
    invalid.write_text("# absmc gains file\n[ndo_absmc]\nc1 = -4.0\n")
    for path, what in ((unknown, "zeta"), (invalid, "c1")):
        out = tmp_path / "out"
        assert main([*ARGS, "--gains-file", str(path), "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert f"{path}:" in err and what in err and err.count("\n") == 1
        assert not out.exists()
    with pytest.raises(GainsError):
        run_bench(make_grid(**TINY), tmp_path / "out", gains_files=((None, invalid),))


def test_a_foreign_or_unwritable_folder_is_refused(tmp_path, capsys):
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    assert main([*ARGS, "--out", str(foreign)]) == 2
    err = capsys.readouterr().err
    assert "holds no absmc run" in err and err.count("\n") == 1
    assert [p.name for p in foreign.iterdir()] == ["notes.txt"]
    blocked = tmp_path / "file"
    blocked.write_text("")
    with pytest.raises(OutputError, match="not a folder"):
        run_bench(make_grid(**TINY), blocked)
    assert blocked.read_text() == ""


def test_the_grid_defaults_and_refusals():
    grid = make_grid()
    assert grid.controllers == tuple(absmc.CONTROLLERS) and len(grid.controllers) == 13
    assert grid.robots == ("paper", "ur5", "panda") and grid.seeds >= 10
    assert grid.scenarios == tuple(SCENARIOS) and len(grid.scenarios) == 6
    assert grid.size() == 13 * 3 * len(grid.plants) * 6 * grid.seeds
    for bad in (dict(seeds=0), dict(seeds=2.5), dict(duration=0), dict(controllers=[]),
                dict(scenarios=["nominal", "nominal"])):
        with pytest.raises(ConfigurationError):
            make_grid(**bad)
    assert issubclass(ConfigurationError, AbsmcError)
