"""absmc.bench.report: leaderboard.md, the figures and summary.json from rows (§14.3)."""

import json
from types import SimpleNamespace

import pytest
from bench_rows import make_rows

from absmc.bench.report import (
    REPORT_FILES,
    leaderboard,
    pareto_front,
    write_report,
)
from absmc.bench.stats import bench_stats
from absmc.controllers import controller_label

PNG = b"\x89PNG\r\n\x1a\n"


def test_the_report_is_written_and_byte_identical_for_the_same_rows(tmp_path):
    rows = make_rows({"ndo_absmc": 1.0, "absmc": 1.6, "smc": 1.0}, seeds=6,
                     own_noise={"smc": 0.05, "ndo_absmc": 0.05},
                     fail={("absmc", "ur5", "pinocchio", "nominal", 3)})
    first, second = tmp_path / "a", tmp_path / "b"
    first.mkdir()
    second.mkdir()
    paths = write_report(first, rows)
    write_report(second, [dict(r) for r in rows])
    assert list(paths) == list(REPORT_FILES)
    assert sorted(p.name for p in first.iterdir()) == sorted(REPORT_FILES)  # no temporaries
    for name in REPORT_FILES:
        assert (first / name).read_bytes() == (second / name).read_bytes(), name
        if name.endswith(".png"):
            assert (first / name).read_bytes().startswith(PNG)
    text = (first / "leaderboard.md").read_text(encoding="utf-8")
    table = [line for line in text.splitlines() if line.startswith("| 1 |")]
    assert len(table) == 2  # ndo_absmc and smc: no difference shown between them
    paper = next(line for line in table if "(`ndo_absmc`)" in line)
    assert paper.startswith(f"| 1 | {controller_label('ndo_absmc')} (`ndo_absmc`)")
    assert paper.split("|")[-2].strip() == "`absmc`"  # it beats absmc, and only absmc
    assert "- `nominal` (wins): it beats `absmc`; shows no difference from `smc`." in text
    summary = json.loads((first / "summary.json").read_text(encoding="utf-8"))
    assert summary["trials"] == len(rows)
    last = summary["scenarios"]["nominal"]["entries"][-1]
    assert (last["controller"], last["diverged"], last["rank"]) == ("absmc", 1, 3)
    pair = next(p for p in summary["scenarios"]["nominal"]["pairs"]
                if {p["a"], p["b"]} == {"absmc", "ndo_absmc"})
    assert pair["winner"] == "ndo_absmc" and pair["p_holm"] <= 0.05


def test_a_cell_whose_trials_all_diverged_does_not_crash(tmp_path):
    fail = {(c, "paper", "pinocchio", "nominal", s) for c in ("ndo_absmc", "smc")
            for s in range(5)}  # every controller's every trial of the cell
    fail |= {("smc", "ur5", "pinocchio", "nominal", s) for s in range(5)}  # smc: all of it
    rows = make_rows({"ndo_absmc": 1.0, "smc": 1.5}, seeds=5, fail=fail)
    write_report(tmp_path, rows)
    text = (tmp_path / "leaderboard.md").read_text(encoding="utf-8")
    assert "| 10/10 | 0/10 |" in text  # smc diverged in all its 10 trials
    summary = json.loads((tmp_path / "summary.json").read_text(encoding="utf-8"))
    paper = summary["scores"][0]
    assert paper["robot"] == "paper" and paper["scores"] == {"ndo_absmc": None, "smc": None}
    assert summary["scores"][1]["scores"] == {"ndo_absmc": 1.0, "smc": "inf"}
    cell = summary["cells"][0]
    assert cell["failed"] == 5 and cell["metrics"]["cost_J"]["note"] == "no values"


def test_the_leaderboard_says_where_the_papers_method_loses():
    rows = make_rows({"ndo_absmc": 2.0, "pd_gravity": 1.0, "smc": 2.0}, seeds=8,
                     noise=0.0, own_noise={"smc": 0.05, "ndo_absmc": 0.05})
    text = leaderboard(bench_stats(rows))
    sentence = next(line for line in text.splitlines() if line.startswith("- `nominal`"))
    assert sentence.startswith("- `nominal` (loses)")
    assert "**is beaten by** `pd_gravity`" in sentence
    assert "shows no difference from `smc`" in sentence


def test_the_leaderboard_says_when_too_few_units_can_show_anything():
    rows = make_rows({"ndo_absmc": 1.0, "smc": 3.0}, robots=("paper",), seeds=4)
    text = leaderboard(bench_stats(rows))
    assert "no difference can be shown here" in text
    assert "(no difference shown)" in text and "too few paired units, 4" in text


def test_without_the_papers_method_the_leaderboard_says_so():
    rows = make_rows({"smc": 1.0, "absmc": 2.0}, seeds=3)
    assert "`nominal`: `ndo_absmc` did not run." in leaderboard(bench_stats(rows))


def test_the_grids_order_orders_the_report():
    from absmc.bench.report import grid_order

    rows = make_rows({"smc": 1.0, "absmc": 2.0}, seeds=3, scenarios=("nominal", "payload"))
    grid = SimpleNamespace(controllers=("absmc", "smc"), robots=("ur5", "paper"),
                           plants=("pinocchio",), scenarios=("payload", "nominal"))
    orders = bench_stats(rows, grid_order(grid))["orders"]
    assert orders == {"controllers": ["absmc", "smc"], "robots": ["ur5", "paper"],
                      "plants": ["pinocchio"], "scenarios": ["payload", "nominal"]}
    text = leaderboard(bench_stats(rows, grid_order(grid)))
    assert text.index("## Scenario `payload`") < text.index("## Scenario `nominal`")


def test_the_pareto_front_keeps_the_undominated():
    points = [(1.0, 5.0, "a"), (2.0, 2.0, "b"), (3.0, 3.0, "c"), (4.0, 1.0, "d"),
              (2.0, 2.0, "e")]
    assert [p[2] for p in pareto_front(points)] == ["a", "b", "e", "d"]


def test_no_rows_is_refused(tmp_path):
    with pytest.raises(ValueError, match="no rows"):
        write_report(tmp_path, [])
    assert not list(tmp_path.iterdir())
