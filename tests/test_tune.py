"""absmc tune (docs/design.md §13): the space, the objective, a deterministic resumable study.

The study's logic runs in-process (its trials one after the other, ``_here``) where the
cluster is not what is tested; the tests of the cluster path share one LocalCluster of two
workers (``scheduler``), given to the tuner as a scheduler's address.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import absmc
from absmc.cli import main
from absmc.controllers import CONTROLLERS
from absmc.errors import ConfigurationError, GainsError, OutputError
from absmc.gains import SEARCH_SPAN, Gains
from absmc.gains_file import read_gains_file
from absmc.tune.config import TuneConfig
from absmc.tune.objective import PENALTY, TrialCost, score
from absmc.tune.record import Record, completed
from absmc.tune.space import search_space
from absmc.tune.study import run_study
from absmc.tune.trial import payload

#: The tests' tune: tiny and fast (0.3 s trials on the paper's arm).
SMALL = dict(trials=2, seed=0, duration=0.3)
CONFIG = TuneConfig(robot="paper", controller="ndo_absmc", budget=4, batch=2, **SMALL)


def _here(function, tasks):
    """The cluster's ``run_tasks`` run in this process, one task after the other."""
    return [function(*task) for task in tasks], 0


def _study(tmp_path: Path, config: TuneConfig, paper, tasks=_here):
    """run_study of ``config`` on the record in ``tmp_path``, in-process; its entries."""
    tmp_path.mkdir(parents=True, exist_ok=True)
    record = Record(tmp_path / "study.db", config)
    try:
        return run_study(config, search_space(config.controller, paper), record, tasks)[0]
    finally:
        record.close()


# ------------------------------------------------------------------ the search space
def test_the_default_space_is_every_gain_times_a_quarter_to_four(paper):
    space = search_space("ndo_absmc", paper)
    assert space.names == ("c1", "k1", "gamma", "delta", "eta", "rho", "eps")
    assert set(space.bounds.values()) == {(1 / SEARCH_SPAN, SEARCH_SPAN)}
    assert space.gains(space.default_factors()) == Gains.for_robot(paper)
    doubled = space.gains({**space.default_factors(), "eta": 2.0})
    assert doubled.eta == tuple(2 * x for x in Gains.for_robot(paper).eta)  # one factor, all joints


def test_each_law_declares_its_own_space(paper):
    assert search_space("smc", paper).names == ("c1", "k1", "gamma", "delta")
    assert search_space("absmc", paper).names == ("c1", "k1", "gamma", "delta", "eta")
    assert "p1" not in search_space("nftsmc", paper).names
    assert search_space("slotine_li", paper).bounds["gamma_theta"] == (1e-3, 1e3)
    for name in CONTROLLERS:  # every registered controller is tunable, about its rule
        space = search_space(name, paper)
        assert space.names and space.gains(space.default_factors()) == space.base


def test_a_search_naming_an_unknown_gain_is_refused(monkeypatch):
    monkeypatch.setattr(Gains, "SEARCH", {"zeta": 2.0})
    with pytest.raises(GainsError, match="zeta"):
        Gains.search_space()


# ------------------------------------------------------------------ the objective
def test_the_score_is_the_90th_percentile_or_a_penalty_by_infeasible_fraction():
    costs = [TrialCost(i, True, float(i), float(i), 0.0) for i in range(11)]
    assert score(costs) == pytest.approx(9.0)
    bad = costs[:3] + [TrialCost.infeasible(3, "diverged")]
    assert score(bad) == PENALTY * 1.25
    assert score([TrialCost(0, True, 5e3, 5e3, 0.0)]) == PENALTY  # clipped below infeasible


def test_each_trials_payload_is_drawn_from_its_seed():
    values = [payload(CONFIG, seed) for seed in range(5)]
    assert all(0 <= v <= CONFIG.payload_kg for v in values) and len(set(values)) == 5
    assert values == [payload(CONFIG, seed) for seed in range(5)]
    assert payload(replace(CONFIG, payload_kg=0.0), 3) == 0.0


# ------------------------------------------------------------------ the study
def test_a_study_is_its_seed_s_and_resumes_where_it_stopped(tmp_path, paper):
    straight = _study(tmp_path / "a", CONFIG, paper)
    assert straight[0]["factors"] == dict.fromkeys(straight[0]["factors"], 1.0)  # the rule
    assert len({json.dumps(e["factors"]) for e in straight.values()}) == 4
    # budget 3 (a batch cut short), then 4 in the same record: the same candidates
    _study(tmp_path / "b", replace(CONFIG, budget=3), paper)
    assert _study(tmp_path / "b", CONFIG, paper) == straight
    # interrupted in its second batch, after one of its trials: resumed, the same again
    with pytest.raises(KeyboardInterrupt):
        _study(tmp_path / "c", CONFIG, paper, tasks=_interrupted_after(2 * 2 + 1))
    assert _study(tmp_path / "c", CONFIG, paper) == straight


def _interrupted_after(n: int):
    """``_here``, interrupted (KeyboardInterrupt) once ``n`` tasks in all have run."""
    count = []

    def run(function, tasks):
        results = []
        for task in tasks:
            results.append(function(*task))
            count.append(1)
            if len(count) == n:
                raise KeyboardInterrupt
        return results, 0

    return run


def test_a_candidate_left_running_is_failed_and_run_again(tmp_path, paper):
    record = Record(tmp_path / "study.db", CONFIG)
    space = search_space("ndo_absmc", paper)
    record.study.enqueue_trial(space.default_factors(), user_attrs={"candidate": 0})
    record.study.ask(fixed_distributions=space.distributions())  # then "killed"
    record.close()
    entries = _study(tmp_path, replace(CONFIG, budget=1), paper)
    record = Record(tmp_path / "study.db", CONFIG)
    states = [t.state.name for t in record.study.get_trials()]
    record.close()
    assert states == ["FAIL", "COMPLETE"] and list(entries) == [0]


def test_a_candidate_its_gains_refuse_is_infeasible_not_an_error(tmp_path, paper, monkeypatch):
    from absmc.controllers.adrc import ADRCGains

    # ω_o over [ω_o/1000, ω_o]: two thirds of it below ω_c = ω_o/10, which check() refuses
    monkeypatch.setattr(ADRCGains, "search_space",
                        classmethod(lambda cls, robot=None: {"omega_o": (1e-3, 1.0)}))
    config = replace(CONFIG, controller="adrc", budget=8, trials=1, batch=8)
    entries = _study(tmp_path, config, paper)
    refused = [e for e in entries.values() if e["reason"].startswith("gains refused")]
    assert refused and all(e["score"] == 2 * PENALTY and not e["feasible"] for e in refused)
    assert entries[0]["feasible"] and entries[0]["score"] < PENALTY


def test_another_configuration_s_study_is_refused(tmp_path, paper):
    _study(tmp_path, replace(CONFIG, budget=1), paper)
    with pytest.raises(ConfigurationError, match="trials: 2 there, 3 now"):
        Record(tmp_path / "study.db", replace(CONFIG, trials=3))
    assert len(completed(Record(tmp_path / "study.db", CONFIG).study)) == 1


def test_a_failed_record_write_is_an_output_error_not_a_lost_candidate(tmp_path, monkeypatch):
    """The writer thread's error comes back at the next flush (or add, or close)."""
    import importlib

    record_module = importlib.import_module("absmc.tune.record")  # absmc.tune: the function

    def full(*_):
        raise OSError("disk full")

    record = Record(tmp_path / "study.db", CONFIG)
    monkeypatch.setattr(record_module, "add", full)
    record.add(0, {}, {"factors": {}})
    with pytest.raises(OutputError, match="disk full"):
        record.flush()
    record.add(1, {}, {"factors": {}})
    with pytest.raises(OutputError, match="disk full"):
        record.close()


def test_a_rate_limited_tune_runs_its_trials_behind_the_drive_s_safety_layer(tmp_path, paper):
    from absmc.safety import Safety
    from absmc.tune.trial import run_candidate_trial, scenario

    limited = replace(CONFIG, budget=1, rate_limit_per_s=5.0)
    law = Gains.for_robot(paper)
    drive = scenario(limited, law, 0, paper).safety
    assert drive == Safety.rate_limited_drive(paper, 5.0)
    assert drive.torque_rate_limit == tuple(5.0 * paper.effort_limit)
    assert scenario(CONFIG, law, 0, paper).safety is None
    free, slow = (run_candidate_trial(c, law, 0) for c in (
        CONFIG, replace(CONFIG, rate_limit_per_s=0.05)))  # 20 s from zero to full torque
    assert free.feasible and slow.cost != free.cost
    # a study's identity: unchanged without the limit (earlier studies resume), and the
    # limit is part of it with one
    assert "rate_limit_per_s" not in CONFIG.identity()
    _study(tmp_path, limited, paper)
    with pytest.raises(ConfigurationError, match="rate_limit_per_s"):
        Record(tmp_path / "study.db", replace(limited, rate_limit_per_s=0.0))


def test_a_rate_limited_drive_needs_a_rate_and_effort_limits(paper):
    from absmc.safety import Safety

    for bad in (0.0, -1.0, float("inf"), float("nan"), True):
        with pytest.raises(ConfigurationError, match="finite number > 0"):
            Safety.rate_limited_drive(paper, bad)
    unlimited = paper.copy()
    unlimited.model.effortLimit = np.zeros(paper.nv)  # a URDF without limits
    with pytest.raises(ConfigurationError, match="some joints have none"):
        Safety.rate_limited_drive(unlimited, 5.0)
    with pytest.raises(ConfigurationError, match="rate limit = -1"):
        replace(CONFIG, rate_limit_per_s=-1.0)


# ------------------------------------------------------------------ on a cluster, the files
@pytest.fixture(scope="module")
def scheduler():
    from absmc.cluster import local_cluster

    cluster = local_cluster()
    try:
        cluster.scale(2)
        yield cluster.scheduler_address
    finally:
        cluster.close()


@pytest.mark.xdist_group("dask")
def test_a_tune_writes_a_gains_file_that_reads_back(tmp_path, paper, scheduler):
    result = absmc.tune("paper", "ndo_absmc", budget=3, out=tmp_path / "out",
                        scheduler=scheduler, **SMALL)
    out = tmp_path / "out"
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == [
        "gains.toml", "study.db", "study.png", "summary.md", "tune.json"]
    assert read_gains_file(out / "gains.toml", paper) == {"ndo_absmc": result.best_gains}
    assert result.best_score <= result.default_score == result.candidates[0]["score"]
    doc = json.loads((out / "tune.json").read_text())
    assert [c["candidate"] for c in doc["candidates"]] == [0, 1, 2]
    assert doc["held_out"]["default"]["trials"] == SMALL["trials"]
    assert "Held-out trials" in (out / "summary.md").read_text()
    # the command line, to a larger budget in the same folder: resumes the study
    assert main(["tune", "paper", "--controller", "ndo_absmc", "--budget", "5",
                 "--trials", "2", "--duration", "0.3", "--scheduler", scheduler,
                 "--out", str(out)]) == 0
    doc = json.loads((out / "tune.json").read_text())
    assert [c["candidate"] for c in doc["candidates"]] == [0, 1, 2, 3, 4]
    assert doc["candidates"][:3] == [{**c} for c in json.loads(json.dumps(
        result.to_dict()))["candidates"]]


@pytest.mark.xdist_group("dask")
def test_the_same_seed_writes_the_same_gains_file(tmp_path, scheduler):
    files = []
    for name in ("a", "b"):
        absmc.tune("paper", "pd_gravity", budget=3, out=tmp_path / name, scheduler=scheduler,
                   **SMALL)
        files.append((tmp_path / name / "gains.toml").read_bytes())
    assert files[0] == files[1]
    absmc.tune("paper", "pd_gravity", budget=3, out=tmp_path / "c", scheduler=scheduler,
               **{**SMALL, "seed": 1})
    assert (tmp_path / "c" / "gains.toml").read_bytes() != files[0]


# ------------------------------------------------------------------ bad input
def _fails(capsys, argv: list[str], needle: str) -> str:
    """``absmc ARGV`` fails with one line on stderr holding ``needle``, exit status 2."""
    try:
        status = main(argv)
    except SystemExit as exc:  # argparse's refusal of a flag
        status = exc.code
    assert status == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err, err
    return err


@pytest.mark.parametrize("flags,needle", [
    (["--controller", "nope"], "unknown controller 'nope'"),
    (["--controller", "smc", "--budget", "0"], "--budget: '0' must be a whole number ≥ 1"),
    (["--controller", "smc", "--trials", "0"], "--trials: '0' must be a whole number ≥ 1"),
    (["--controller", "smc", "--sampler", "grid"], "invalid choice: 'grid'"),
    (["--controller", "smc", "--scheduler", "http://x"], "not a Dask scheduler address"),
    (["--controller", "smc", "--rate-limit", "-1"], "--rate-limit: '-1'"),
])
def test_bad_flags_are_one_line_and_write_nothing(tmp_path, capsys, flags, needle):
    out = tmp_path / "out"
    _fails(capsys, ["tune", "paper", *flags, "--out", str(out)], needle)
    assert not out.exists()


def test_a_foreign_or_another_command_s_folder_is_refused_untouched(tmp_path, capsys):
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    _fails(capsys, ["tune", "paper", "--controller", "smc", "--out", str(foreign)],
           "holds no absmc run")
    assert [p.name for p in foreign.iterdir()] == ["notes.txt"]
    other = tmp_path / "other"
    other.mkdir()
    (other / ".absmc-manifest.json").write_text(json.dumps(
        {"format": 1, "command": "montecarlo", "files": []}))
    _fails(capsys, ["tune", "paper", "--controller", "smc", "--out", str(other)],
           "holds an absmc montecarlo run")
    not_a_folder = tmp_path / "file"
    not_a_folder.write_text("x")
    _fails(capsys, ["tune", "paper", "--controller", "smc", "--out", str(not_a_folder / "o")],
           "cannot write to output folder")
    assert not_a_folder.read_text() == "x"


def test_another_configuration_s_folder_is_refused_before_anything_runs(tmp_path, capsys,
                                                                       paper):
    out = tmp_path / "out"
    out.mkdir()
    _study(out, replace(CONFIG, budget=1, batch=4), paper)
    (out / ".absmc-manifest.json").write_text(json.dumps(
        {"format": 1, "command": "tune", "files": ["study.db"]}))
    before = (out / "study.db").read_bytes()
    _fails(capsys, ["tune", "paper", "--controller", "ndo_absmc", "--trials", "3",
                    "--duration", "0.3", "--out", str(out)], "another configuration")
    assert (out / "study.db").read_bytes() == before


def test_the_api_refuses_bad_input_before_writing(tmp_path):
    for kwargs, error in [({"budget": 0}, ConfigurationError), ({"trials": 0}, ConfigurationError),
                          ({"controller": "nope"}, ConfigurationError),
                          ({"sampler": "grid"}, ConfigurationError)]:
        args = {"controller": "smc", **kwargs}
        with pytest.raises(error):
            absmc.tune("paper", args.pop("controller"), out=tmp_path / "out", **args)
    with pytest.raises(OutputError):
        absmc.tune("paper", "smc", out=Path("/proc/absmc-out"), budget=1, trials=1)
    assert not (tmp_path / "out").exists()


@pytest.mark.xdist_group("dask")
def test_tune_all_writes_one_gains_file_per_robot(tmp_path, paper, scheduler, capsys):
    """scripts/tune_all.py: each controller tuned alike, their gains in one file per robot."""
    import importlib.util

    path = Path(__file__).resolve().parent.parent / "scripts" / "tune_all.py"
    spec = importlib.util.spec_from_file_location("tune_all", path)
    tune_all = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tune_all)
    out = tmp_path / "gains"
    argv = ["--out", str(out), "--studies", str(tmp_path / "studies"), "--robots", "paper",
            "--controllers", "pd_gravity,smc", "--budget", "2", "--trials", "1",
            "--duration", "0.3", "--scheduler", scheduler]
    assert tune_all.main(argv) == 0
    gains = read_gains_file(out / "paper.toml", paper)
    assert sorted(gains) == ["pd_gravity", "smc"]
    for name in gains:
        study = read_gains_file(tmp_path / "studies" / "paper" / name / "gains.toml", paper)
        assert gains[name] == study[name]
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["paper"]) == {"pd_gravity", "smc"}
    table = (out / "summary.md").read_text()
    held_out = summary["paper"]["smc"]["held_out"]["tuned"]
    assert tune_all._held_out(held_out) in table.split("| `smc` |")[1].splitlines()[0]
    assert tune_all.main(argv) == 0  # the studies reused, its own summaries replaced
    for name in ("summary.json", "summary.md"):  # not the script's: refused, one line
        before = (out / name).read_text()
        (out / name).write_text("{}")
        assert tune_all.main(argv) == 1
        assert "not written by scripts/tune_all.py" in capsys.readouterr().err
        (out / name).write_text(before)
