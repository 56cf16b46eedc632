"""``--controller all`` and ``absmc paper --controllers``: the baselines from the command line."""

import json

import pytest

import absmc
from absmc.cli import main


@pytest.mark.slow
def test_track_all_runs_every_registered_controller_with_its_own_gains(tmp_path, capsys):
    out = tmp_path / "all"
    assert main(["track", "ur5", "--controller", "all", "--duration", "0.3",
                 "--out", str(out)]) == 0
    doc = json.loads((out / "metrics.json").read_text())
    assert list(doc["controllers"]) == list(absmc.CONTROLLERS)
    assert set(doc["controllers"]["pd_gravity"]["gains"]) == {"kp", "kd"}
    assert set(doc["controllers"]["ndo_absmc"]["gains"]) >= {"c1", "eps"}


def test_paper_controllers_adds_rows_below_the_papers_table(tmp_path, capsys):
    out = tmp_path / "paper"
    assert main(["paper", "--duration", "0.5", "--controllers", "pd_gravity,tde",
                 "--out", str(out)]) == 0
    rows = [line for line in (out / "comparison.md").read_text().splitlines()
            if line.startswith("| ") and "method" not in line]
    labels = [row.split("|")[1].strip() for row in rows]
    assert labels[:5] == ["conventional SMC", "adaptive backstepping SMC",
                          "NDO + adaptive backstepping SMC", "PD + gravity",
                          absmc.controllers.controller_label("tde")]
    assert "| — |" in rows[3]  # the paper reports nothing for a baseline
    notes = [line for line in (out / "comparison.md").read_text().splitlines()
             if line.startswith("- **PD + gravity**")]
    assert len(notes) == 1 and "baseline of absmc's" in notes[0]
    assert "momentum observer" not in notes[0]  # that note is the momentum-observer run's
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["controllers"]["tde"]["paper_reported"] is None


def test_an_unknown_controller_is_one_line_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "none"
    assert main(["paper", "--controllers", "pd_gravity,nope", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown controller 'nope'" in err[0]
    assert not out.exists()
