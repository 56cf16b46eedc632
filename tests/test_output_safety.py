"""Output folders under hostile use: absmc writes only inside the folder it was given,
never over a file it did not write, and a folder holds one complete run, never a mix.

Each run builds its files in a staging folder beside the output folder, swaps it in at
the end and records what it wrote in a manifest; a lock keeps a second run out.
"""

from __future__ import annotations

import fcntl
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import absmc.output
from absmc.cli import main
from absmc.errors import OutputError
from absmc.output import MANIFEST, RUN_FILES, run_folder, safe_component
from absmc.robot import ROBOTS_DIR

PAPER_URDF = ROBOTS_DIR / "two_link_paper.urdf"
ROOT = Path(__file__).resolve().parent.parent


def files_under(folder: Path) -> dict[str, bytes]:
    """Every file below ``folder`` (hidden ones too) by relative path, with its bytes."""
    return {str(p.relative_to(folder)): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file() or p.is_symlink()}


def beside(folder: Path) -> list[str]:
    """What absmc keeps beside ``folder`` (its lock, staging and old-run folders)."""
    return sorted(p.name for p in folder.parent.iterdir() if p.name.startswith(f".{folder.name}."))


def refused(capsys, argv: list[str], needle: str) -> str:
    """``absmc ARGV`` exits 2 with one stderr line holding ``needle``; returns that line."""
    capsys.readouterr()  # what earlier commands printed
    code = main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2, err
    assert len(err) == 1 and err[0].startswith("absmc: error: ") and needle in err[0], err
    return err[0]


def complete_run(folder: Path) -> dict[str, bytes]:
    """The folder holds exactly the files its manifest lists; returns them."""
    manifest = json.loads((folder / MANIFEST).read_text())
    names = {p.name for p in folder.iterdir()}
    assert names == set(manifest["files"]) | {MANIFEST}, names
    assert "metrics.json" in names or "summary.json" in names
    return files_under(folder)


def paper(out: Path, *extra: str) -> None:
    assert main(["paper", "--duration", "0.05", "--out", str(out), *extra]) == 0


# ------------------------------------------------------------------ names from input files
@pytest.mark.parametrize("name", ["../../elsewhere/x", "../../../../elsewhere/x"])
def test_a_urdf_robot_name_never_leaves_absmc_out(tmp_path, monkeypatch, name):
    work = tmp_path / "work"
    work.mkdir()
    text = PAPER_URDF.read_text()
    start = text.index("<robot name=")
    end = text.index(">", start)
    (work / "that.urdf").write_text(f'{text[:start]}<robot name="{name}"{text[end:]}')
    monkeypatch.chdir(work)
    before = files_under(tmp_path)
    assert main(["track", "that.urdf", "--duration", "0.05"]) == 0
    new = set(files_under(tmp_path)) - set(before)
    folders = {Path(p).parent for p in new}
    assert len(folders) == 1, new  # one run folder, directly in absmc-out
    (folder,) = folders
    assert folder.parent == Path("work/absmc-out") and folder.name.startswith("track-")
    assert not (tmp_path / "elsewhere").exists()
    complete_run(tmp_path / folder)


@pytest.mark.parametrize("text", ["..", ".", "", "/etc/passwd", "a/../../b", ".hidden",
                                  "x" * 500, "nul\x00byte", "ロボット", "C:\\arm"])
def test_safe_component_is_one_harmless_name(tmp_path, text):
    name = safe_component(text)
    assert name and name not in (".", "..") and not name.startswith(".")
    assert len(name) <= 100 and "/" not in name and "\\" not in name and "\x00" not in name
    assert (tmp_path / name).resolve().parent == tmp_path.resolve()


def test_a_default_folder_linked_outside_absmc_out_is_refused(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "elsewhere").mkdir()
    (tmp_path / "absmc-out").mkdir()
    (tmp_path / "absmc-out" / "paper").symlink_to(tmp_path / "elsewhere")
    refused(capsys, ["paper", "--duration", "0.05"], "outside absmc-out/")
    assert list((tmp_path / "elsewhere").iterdir()) == []


# -------------------------------------------------------- folders holding other files
def test_out_dot_with_a_users_summary_md_is_refused(tmp_path, monkeypatch, capsys):
    project = tmp_path / "project"
    project.mkdir()
    (project / "summary.md").write_text("my own notes")
    monkeypatch.chdir(project)
    refused(capsys, ["track", str(PAPER_URDF), "--duration", "0.05", "--out", "."],
            "holds no absmc run (summary.md)")
    assert files_under(tmp_path) == {"project/summary.md": b"my own notes"}  # nor beside it


def test_a_file_added_to_a_run_folder_makes_it_refused(tmp_path, capsys):
    out = tmp_path / "run"
    paper(out)
    (out / "notes.txt").write_text("mine")
    before = files_under(out)
    refused(capsys, ["paper", "--duration", "0.05", "--out", str(out)],
            "holds files absmc did not write (notes.txt)")
    assert files_under(out) == before


def test_montecarlo_refuses_a_track_runs_folder(tmp_path, capsys):
    """A run is replaced only by a run of its own command, even though all files are absmc's."""
    out = tmp_path / "track"
    assert main(["track", str(PAPER_URDF), "--duration", "0.05", "--out", str(out)]) == 0
    before = complete_run(out)
    refused(capsys, ["montecarlo", "paper", "-n", "1", "--duration", "0.05", "--out", str(out)],
            "holds an absmc track run")
    assert files_under(out) == before


@pytest.mark.parametrize("files", [["../victim.txt"], ["victim.txt"], "metrics.json"])
def test_a_forged_manifest_deletes_nothing(tmp_path, capsys, files):
    """A manifest may list absmc's output names only; anything else is not absmc's."""
    (tmp_path / "victim.txt").write_text("precious")
    out = tmp_path / "run"
    out.mkdir()
    (out / "victim.txt").write_text("precious")
    (out / MANIFEST).write_text(json.dumps({"format": 1, "command": "paper", "files": files}))
    before = files_under(tmp_path)
    refused(capsys, ["paper", "--duration", "0.05", "--out", str(out)],
            "absmc cannot read")
    assert files_under(tmp_path) == before


def test_a_file_dropped_in_during_the_run_keeps_the_earlier_run(tmp_path):
    out = tmp_path / "run"
    paper(out)
    (out / "metrics.json").write_text("EARLIER")  # the earlier run, as the manifest says
    with pytest.raises(OutputError, match=r"holds files absmc did not write \(notes.txt\)"):
        with run_folder(out, "paper") as run:
            (run.path / "metrics.json").write_text("NEW")
            (out / "notes.txt").write_text("mine")
    assert (out / "metrics.json").read_text() == "EARLIER"
    assert (out / "notes.txt").read_text() == "mine"
    assert beside(out) == []


# ----------------------------------------------------------------------------- symlinks
def test_out_a_symlink_is_judged_like_its_target(tmp_path, capsys):
    real = tmp_path / "real"
    real.mkdir()
    (real / "thesis.tex").write_text("precious")
    link = tmp_path / "link"
    link.symlink_to(real)
    line = refused(capsys, ["paper", "--duration", "0.05", "--out", str(link)],
                   "holds no absmc run (thesis.tex)")
    assert f"link to {real.resolve()}" in line
    assert files_under(real) == {"thesis.tex": b"precious"}
    (real / "thesis.tex").unlink()
    paper(link)  # an empty target: the run goes into it
    paper(link)  # and replaces itself there
    assert link.is_symlink() and os.readlink(link) == str(real)  # still the same link
    complete_run(real)
    assert beside(real) == [] and beside(link) == []


def test_a_symlink_loop_is_one_line(tmp_path, capsys):
    (tmp_path / "loop").symlink_to(tmp_path / "loop")
    refused(capsys, ["paper", "--duration", "0.05", "--out", str(tmp_path / "loop")],
            "output folder")
    assert [p.name for p in tmp_path.iterdir()] == ["loop"]


def test_a_symlink_at_the_lock_is_not_followed(tmp_path, capsys):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    (tmp_path / ".run.absmc-lock").symlink_to(victim)
    refused(capsys, ["paper", "--duration", "0.05", "--out", str(tmp_path / "run")],
            "cannot create its lock file")
    assert victim.read_text() == "precious"


# ------------------------------------------------------------------------ two runs at once
def test_a_second_run_on_a_locked_folder_refuses_at_once(tmp_path, capsys):
    out = tmp_path / "run"
    paper(out)
    before = files_under(out)
    with run_folder(out, "paper"):  # another run holds the folder
        t0 = time.monotonic()
        line = refused(capsys, ["paper", "--duration", "0.05", "--out", str(out)],
                       f"is in use by another absmc run (pid {os.getpid()})")
        assert time.monotonic() - t0 < 2.0  # it does not wait
        assert files_under(out) == before
    assert str(out) in line


def test_a_stale_lock_of_a_dead_run_is_taken_over(tmp_path):
    out = tmp_path / "run"
    (tmp_path / ".run.absmc-lock").write_text("999999999\n")  # a killed run's, not held
    paper(out)
    complete_run(out)
    assert beside(out) == []


def test_a_lock_held_by_another_process_names_its_pid(tmp_path, capsys):
    lock = tmp_path / ".run.absmc-lock"
    holder = subprocess.Popen(
        [sys.executable, "-c", "import fcntl, os, sys, time; fd = os.open(sys.argv[1], "
         "os.O_RDWR | os.O_CREAT); fcntl.flock(fd, fcntl.LOCK_EX); "
         "os.write(fd, str(os.getpid()).encode()); print('held', flush=True); time.sleep(60)",
         str(lock)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        refused(capsys, ["paper", "--duration", "0.05", "--out", str(tmp_path / "run")],
                f"in use by another absmc run (pid {holder.pid})")
    finally:
        holder.kill()
        holder.wait()
    fd = os.open(lock, os.O_RDWR)  # the kernel freed the dead holder's lock
    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    os.close(fd)


def _absmc(*args: str, cwd: Path) -> subprocess.Popen:
    """``python -m absmc.cli ARGS`` with Ctrl-C raising KeyboardInterrupt, as in a shell."""
    code = ("import signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
            "from absmc.cli import main; sys.exit(main(sys.argv[1:]))")
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.Popen([sys.executable, "-c", code, *args], cwd=cwd, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.mark.slow  # two runs of ~4 s each, side by side
def test_two_runs_started_together_one_refuses(tmp_path):
    runs = [_absmc("paper", "--duration", "0.2", "--out", "same", cwd=tmp_path)
            for _ in range(2)]
    ends = [(*p.communicate(timeout=300), p.returncode) for p in runs]
    ends = [(code, out, err) for out, err, code in ends]
    codes = sorted(code for code, _, _ in ends)
    assert codes == [0, 2], ends
    (err,) = [e for code, _, e in ends if code == 2]
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "in use by another absmc run (pid " in lines[0], err
    complete_run(tmp_path / "same")
    assert beside(tmp_path / "same") == []


# --------------------------------------------------------------------------- interruption
def _first_file_in_staging(out: Path, run: subprocess.Popen) -> None:
    """Wait until the run has written its first file into its staging folder."""
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        for staging in out.parent.glob(f".{out.name}.absmc-staging-*"):
            if any(not f.name.startswith(".") for f in staging.iterdir()):
                return
        assert run.poll() is None, run.communicate()
        time.sleep(0.005)
    raise AssertionError("the run wrote no file")


@pytest.mark.parametrize("how", [
    pytest.param(signal.SIGINT, id="SIGINT"),
    pytest.param(signal.SIGKILL, id="SIGKILL", marks=pytest.mark.slow),  # and a run after
])
def test_an_interrupted_run_leaves_the_earlier_run_whole(tmp_path, how):
    out = tmp_path / "run"
    paper(out, "--momentum-observer")  # the earlier run has a file the new one has not
    before = complete_run(out)
    run = _absmc("paper", "--duration", "0.5", "--out", str(out), cwd=tmp_path)
    _first_file_in_staging(out, run)
    run.send_signal(how)
    code = run.wait(timeout=60)
    _, err = run.communicate()
    assert files_under(out) == before  # the whole earlier run, nothing of the new one
    if how == signal.SIGINT:
        assert code == 130 and err.strip().splitlines()[-1] == "absmc: interrupted", err
        assert beside(out) == []  # it removed its staging folder and lock
    else:
        assert code == -signal.SIGKILL
        assert beside(out), "a killed run cannot clean up"  # its staging folder, its lock
        paper(out)  # the next run removes them
        assert beside(out) == []
        assert "fig4_observer_gmo.png" not in complete_run(out)


def test_without_an_atomic_exchange_a_cut_short_swap_is_undone(tmp_path, monkeypatch):
    """Where two folders cannot be exchanged at once, the swap is two renames; a run killed
    between them leaves the folder missing, and the next run on it moves the earlier run
    back before anything else."""
    monkeypatch.setattr(absmc.output, "_exchange", lambda a, b: False)
    out = tmp_path / "run"
    paper(out)
    paper(out)  # the two-rename swap itself
    before = complete_run(out)
    assert beside(out) == []
    out.rename(tmp_path / ".run.absmc-old-killed")  # killed between the two renames
    (tmp_path / ".run.absmc-staging-killed").mkdir()
    (tmp_path / ".run.absmc-staging-killed" / "metrics.json").write_text("NEW")
    with pytest.raises(KeyboardInterrupt):
        with run_folder(out, "paper"):
            assert files_under(out) == before  # restored before the run starts
            raise KeyboardInterrupt
    assert files_under(out) == before
    assert beside(out) == []


def test_every_file_a_run_writes_is_a_known_run_file(tmp_path):
    out = tmp_path / "run"
    paper(out, "--momentum-observer")
    assert set(complete_run(out)) - {MANIFEST} <= RUN_FILES
    with pytest.raises(OutputError, match="RUN_FILES does not list"):
        with run_folder(out, "paper") as run:
            (run.path / "surprise.txt").write_text("x")
    assert "surprise.txt" not in complete_run(out)
