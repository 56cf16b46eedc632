"""Hostile trajectory files and ``--to`` values: each refused in one line, or taken right.

Memory and time faults (a compressed NPZ bomb, ``/dev/zero``, ``/dev/urandom``, a FIFO,
clock timestamps, a last time of 1e300, a step of 1e-300 s, a sampling period of 1e-12 s)
are run in a child process under ``resource.setrlimit`` (address space and CPU time), so
that a regression fails the test instead of the machine. The seeded fuzzer at the end
mutates a valid CSV and NPZ (cells, headers, times, sizes, arrays, bytes); each mutant,
in a child under the same limits, must load and give a finite feasibility report, or be
refused with an :class:`~absmc.errors.AbsmcError`.
"""

from __future__ import annotations

import io
import os
import re
import resource
import subprocess
import sys
import textwrap
import warnings
import zipfile
from collections import Counter
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from fuzzing import run_batch

UR5_JOINTS = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
              "wrist_2_joint", "wrist_3_joint")
HEADER = "time," + ",".join(UR5_JOINTS)
PAPER_URDF = Path(__file__).resolve().parent.parent / "robots" / "two_link_paper.urdf"
#: Limits of a child process: address space [bytes] (absmc and the UR5 take ~0.6 GB) and
#: CPU time [s]; the wall-clock timeout [s] covers a hang in a system call.
CHILD_MEMORY, CHILD_CPU, CHILD_TIMEOUT = 1536 * 2**20, 60, 180


def csv_rows(rows, header: str = HEADER) -> str:
    """CSV text of a header and rows of numbers."""
    return header + "\n" + "".join(",".join(repr(float(x)) for x in row) + "\n"
                                   for row in rows)


def ramp(n: int = 3, t0: float = 0.0, step: float = 1.0) -> list[list[float]]:
    """n rows of a slow move of every UR5 joint, times t0, t0 + step, ..."""
    return [[t0 + k * step, *([0.1 * k] * 6)] for k in range(n)]


def limit_child() -> None:
    """In the child, before exec: the address-space and CPU-time limits."""
    resource.setrlimit(resource.RLIMIT_AS, (CHILD_MEMORY, CHILD_MEMORY))
    resource.setrlimit(resource.RLIMIT_CPU, (CHILD_CPU, CHILD_CPU))


def run_limited(args: list[str], timeout: float = CHILD_TIMEOUT,
                cwd: Path | None = None) -> subprocess.CompletedProcess:
    """Run Python with ``args`` in a child under the limits; fail on a hang."""
    try:
        return subprocess.run([sys.executable, "-X", "faulthandler", *args], text=True,
                              capture_output=True, timeout=timeout, preexec_fn=limit_child,
                              cwd=cwd)
    except subprocess.TimeoutExpired as exc:
        out = exc.stdout.decode() if isinstance(exc.stdout, bytes) else exc.stdout or ""
        pytest.fail(f"the child hung for {timeout} s; its output ended: {out[-500:]}")


def write_bomb(path: Path, rows: int = 22_000_000) -> Path:
    """An NPZ whose ``q`` is ``rows`` × 6 zeros (1 GB for 22 M rows), a MB compressed."""
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(header, {"descr": "<f8", "fortran_order": False,
                                                  "shape": (rows, 6)})
    chunk = bytes(2**22)
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED, compresslevel=1) as archive:
        archive.writestr("t.npy", _npy(np.arange(2.0)))
        archive.writestr("joint_names.npy", _npy(np.array(UR5_JOINTS)))
        with archive.open("q.npy", "w", force_zip64=True) as member:
            member.write(header.getvalue())
            left = rows * 6 * 8
            while left > 0:
                member.write(chunk[:min(left, len(chunk))])
                left -= len(chunk)
    return path


def _npy(arr: np.ndarray) -> bytes:
    """The ``.npy`` bytes of an array."""
    out = io.BytesIO()
    np.lib.format.write_array(out, arr, allow_pickle=False)
    return out.getvalue()


# ---------------------------------------------------------------- memory and time, bounded
BOUNDED_CASES = textwrap.dedent('''
    import sys, warnings
    import numpy as np
    import absmc
    from absmc.feasibility import check
    from absmc.track import trajectory_setup
    from absmc.trajectories import load_trajectory
    warnings.simplefilter("ignore")
    ur5 = absmc.load_robot("ur5")
    for name in sys.argv[1:]:
        print(name, end=": ", flush=True)
        try:
            if name.startswith("dt="):
                reference = trajectory_setup(ur5, load_trajectory("good.csv", ur5)).reference
                check(ur5, reference, dt=float(name[3:]))
            else:
                reference = trajectory_setup(ur5, load_trajectory(name, ur5)).reference
                report = check(ur5, reference)
                print("OK", len(report.t), bool(np.isfinite(report.tau).all()), flush=True)
                continue
        except absmc.AbsmcError as exc:
            print("ERR", type(exc).__name__, exc, flush=True)
    ''')


def test_memory_and_time_faults_are_refused_within_bounds(tmp_path):
    write_bomb(tmp_path / "bomb.npz")
    (tmp_path / "good.csv").write_text(csv_rows(ramp()))
    (tmp_path / "epoch.csv").write_text(csv_rows(ramp(t0=1.7e9)))
    (tmp_path / "late.csv").write_text(csv_rows([*ramp(2), [1e300, *[0.2] * 6]]))
    (tmp_path / "tiny.csv").write_text(csv_rows([[0.0] * 7, [1e-300, *[0.1] * 6]]))
    (tmp_path / "day.csv").write_text(csv_rows([[0.0] * 7, [86_000.0, *[0.1] * 6]]))
    os.symlink("/dev/zero", tmp_path / "zero.csv")
    os.symlink("/dev/urandom", tmp_path / "random.npz")
    os.mkfifo(tmp_path / "fifo.csv")
    cases = ["bomb.npz", "zero.csv", "random.npz", "fifo.csv", "epoch.csv", "late.csv",
             "tiny.csv", "day.csv", "dt=1e-12"]
    done = run_limited(["-c", BOUNDED_CASES, *cases], cwd=tmp_path)
    lines = dict(line.split(": ", 1) for line in done.stdout.splitlines())
    assert done.returncode == 0 and list(lines) == cases, done.stderr[-3000:]
    expected = {
        "bomb.npz": "array 'q': 1056000128 bytes uncompressed: the arrays together are over "
                    "the limit",
        "zero.csv": "a character device (/dev/zero), not a regular file",
        "random.npz": "a character device (/dev/urandom), not a regular file",
        "fifo.csv": "a FIFO, not a regular file",
        "late.csv": "line 4: time 1e+300 s is 1e+300 s after the first point: a trajectory "
                    "lasts at most 86400 s",
        "tiny.csv": "line 3: time 1e-300 s is 1e-300 s after the previous point: points closer "
                    "than 1e-06 s are refused",
        "day.csv": "s every 0.001 s is 8.6e+07 samples, over the limit of 16777216",
        "dt=1e-12": "s every 1e-12 s is ",
    }
    for name, fragment in expected.items():
        kind = "ConfigurationError" if name in ("day.csv", "dt=1e-12") else "TrajectoryFileError"
        assert lines[name].startswith(f"ERR {kind}") and fragment in lines[name], lines[name]
    assert "samples, over the limit of 16777216" in lines["dt=1e-12"]
    status, samples, finite = lines["epoch.csv"].split()  # shifted to start at 0: 2 s long
    assert status == "OK" and int(samples) < 5000 and finite == "True", lines["epoch.csv"]


# ---------------------------------------------------------------- the command line: one line
def one_line_error(capsys, argv: list[str]) -> str:
    """The one stderr line of ``absmc argv``, which must exit 2 and write nothing."""
    from absmc.cli import main

    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("absmc: error: "), err
    return err[0]


@pytest.mark.parametrize(("name", "text", "fragment"), [
    ("late.csv", csv_rows([*ramp(2), [1e300, *[0.2] * 6]]),
     "late.csv: line 4: time 1e+300 s is 1e+300 s after the first point"),
    ("tiny.csv", csv_rows([[0.0] * 7, [1e-300, *[0.1] * 6]]),
     "tiny.csv: line 3: time 1e-300 s is 1e-300 s after the previous point"),
    ("spaces.csv", HEADER.replace(",", " ") + "\n0 0 0 0 0 0 0\n1 0 0 0 0 0 0\n",
     "spaces.csv: line 1 (header): one column, 'time shoulder_pan_joint shoulder_lif…': "
     "separate the columns with commas"),
    ("comma.csv", HEADER.replace(",", ";") + "\n0;0;0;0;0;0;0\n1;0,5;0;0;0;0;0\n",
     "line 3: column 'shoulder_pan_joint': '0,5' is not a number (a decimal comma? write a "
     "point)"),
    ("far.csv", csv_rows([[0.0] * 7, [1.0, 1e10, *[0.0] * 5]]),
     "far.csv: line 3: joint 'shoulder_pan_joint' at 1e+10 rad is outside its limits"),
])
def test_the_command_line_refuses_a_bad_file_in_one_line(tmp_path, capsys, name, text,
                                                         fragment):
    path = tmp_path / name
    path.write_text(text)
    for argv in (["check", "ur5", str(path)],
                 ["track", "ur5", "--trajectory", str(path), "--duration", "1"]):
        line = one_line_error(capsys, [*argv, "--out", str(tmp_path / "out")])
        assert fragment in line, line
    assert not (tmp_path / "out").exists()


def test_special_files_at_the_command_line(tmp_path, capsys):
    os.symlink("/dev/zero", tmp_path / "z.csv")
    os.mkfifo(tmp_path / "f.csv")
    (tmp_path / "folder.npz").mkdir()
    for name, kind in (("z.csv", "a character device (/dev/zero)"), ("f.csv", "a FIFO"),
                       ("folder.npz", "a directory")):
        line = one_line_error(capsys, ["check", "ur5", str(tmp_path / name), "--out",
                                       str(tmp_path / "out")])
        assert line.endswith(f"{name}: {kind}, not a regular file: absmc reads trajectories "
                             "from files only"), line


# ---------------------------------------------------------------- --to
@pytest.mark.parametrize(("value", "message"), [
    ("0.1,nan,0,0,0,0", "--to: 'nan' for joint 'shoulder_lift_joint' is not a finite number"),
    ("0.1,inf,0,0,0,0", "--to: 'inf' for joint 'shoulder_lift_joint' is not a finite number"),
    ("0.1,x,0,0,0,0", "--to: 'x' for joint 'shoulder_lift_joint' is not a number"),
    ("0.1,0,0", "--to has 3 number(s); ur5 has 6 controlled joints (shoulder_pan_joint, "),
])
def test_to_names_the_joint_at_fault(tmp_path, capsys, value, message):
    line = one_line_error(capsys, ["track", "ur5", "--to", value, "--out", str(tmp_path)])
    assert line.startswith(f"absmc: error: {message}"), line


def move_args(**changes) -> SimpleNamespace:
    """The arguments of ``absmc track``'s moves (cli._move reads these)."""
    return SimpleNamespace(**{"max_acceleration": 2.0, "max_jerk": 10.0, "dt": 1e-3, **changes})


def test_to_home_is_a_hold_at_home(ur5):
    from absmc import cli

    move = cli._move(ur5, cli._target("0,0,0,0,0,0", ur5)[None], move_args())
    assert move.duration == 0.0
    q, v, _ = move.sample(np.linspace(0.0, 1.0, 11), 6, 6)
    assert np.array_equal(q, np.zeros((11, 6))) and not v.any()


@pytest.fixture(scope="module")
def circle(tmp_path_factory):
    """The paper's arm with joint 1 continuous (its home, 0, is inside the limits)."""
    import absmc

    text = PAPER_URDF.read_text().replace('name="joint1" type="revolute"',
                                          'name="joint1" type="continuous"')
    path = tmp_path_factory.mktemp("circle") / "continuous_paper.urdf"
    path.write_text(text)
    return absmc.load_robot(path)


def test_a_continuous_joint_going_the_short_way_is_said(circle, tmp_path):
    from absmc import cli
    from absmc.trajectories import JointChart, TrajectoryWarning, load_trajectory

    with pytest.warns(TrajectoryWarning, match=r"--to: continuous joint 'joint1' is asked to "
                      r"turn \+10 rad from home \(0 rad\) to 10 rad; it goes the short way, "
                      r"-2.566 rad: for more than half a turn, give --waypoints"):
        cli._target("10,0", circle)
    path = tmp_path / "turns.csv"
    path.write_text("time,joint1,joint2\n0,0,0\n2,100,0\n3,100,0\n4,200,0\n")
    with pytest.warns(TrajectoryWarning, match=r"turns.csv: line 3: continuous joint 'joint1' "
                      r"is asked to turn \+100 rad from the previous point \(and at 1 more "
                      r"points\); it goes the short way, -0.531 rad"):
        load_trajectory(path, circle)
    # the multi-turn path: points less than π apart
    path.write_text("time,joint1,joint2\n" + "".join(f"{k},{3 * k},0\n" for k in range(5)))
    with warnings.catch_warnings():
        warnings.simplefilter("error", TrajectoryWarning)
        spline = load_trajectory(path, circle, end="exact")
    q = spline.sample(np.linspace(0.0, 4.0, 9), circle.nq, circle.nv)[0]
    assert JointChart.of(circle).path_angles(q)[-1, 0] == pytest.approx(12.0)


# ---------------------------------------------------------------- CSV
def test_tab_and_semicolon_separated_files_read_as_commas(ur5, tmp_path):
    from absmc.trajectories import load_trajectory

    text = csv_rows(ramp())
    times = np.linspace(0.0, 2.0, 21)
    want = load_trajectory(_write(tmp_path / "comma.csv", text), ur5).sample(times, 6, 6)
    for name, delimiter in (("tab.csv", "\t"), ("semicolon.csv", ";")):
        got = load_trajectory(_write(tmp_path / name, text.replace(",", delimiter)), ur5)
        for a, b in zip(got.sample(times, 6, 6), want, strict=True):
            np.testing.assert_array_equal(a, b)


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def test_clock_timestamps_are_shifted_to_zero_and_said(ur5, tmp_path):
    from absmc.trajectories import TrajectoryWarning, load_trajectory

    step = 2.0**-10  # [s]: a multiple of the spacing of doubles at 1.7e9 s, 2**-22 s
    path = _write(tmp_path / "epoch.csv", csv_rows(ramp(t0=1.7e9, step=step)))
    with pytest.warns(TrajectoryWarning, match="epoch.csv: times start at 1700000000 s: "
                                               "shifted to start at 0 s"):
        spline = load_trajectory(path, ur5, end="exact")
    assert list(spline.times) == [0.0, step, 2 * step]  # the subtraction is exact


@pytest.mark.parametrize(("limit", "value", "body", "fragment"), [
    ("MAX_POINTS", 3, csv_rows(ramp(4)), "line 5: row 4 of 7 numbers: over the limits of 3 rows"),
    ("MAX_VALUES", 20, csv_rows(ramp(3)), "line 4: row 3 of 7 numbers: over the limits"),
    ("MAX_LINE_BYTES", 40, csv_rows(ramp(3)), "line 1: longer than 40 bytes"),
])
def test_csv_limits_are_checked_while_reading(ur5, tmp_path, monkeypatch, limit, value, body,
                                              fragment):
    from absmc.trajectories import TrajectoryFileError, load_trajectory, reading

    monkeypatch.setattr(reading, limit, value)
    with pytest.raises(TrajectoryFileError, match=fragment):
        load_trajectory(_write(tmp_path / "big.csv", body), ur5)


@pytest.mark.parametrize(("raw", "fragment"), [
    (b"time,\xff\xfe\n", "line 1: not UTF-8 text (invalid start byte at byte 5)"),
    (HEADER.encode() + b"\n0,0,0,0,0,0,0\n1,0,0\x00,0,0,0,0\n",
     "line 3: column 'shoulder_lift_joint': '0\\x00' is not a number"),
    (b"", "empty: no header line"),
    (b"\xef\xbb\xbf# only a comment\n\n", "empty: no header line"),
])
def test_csv_bytes_that_are_not_a_table(ur5, tmp_path, raw, fragment):
    from absmc.trajectories import TrajectoryFileError, load_trajectory

    path = tmp_path / "bytes.csv"
    path.write_bytes(raw)
    with pytest.raises(TrajectoryFileError, match=re.escape(fragment)):
        load_trajectory(path, ur5)


def test_values_past_any_arm_are_refused(kinova, tmp_path):
    from absmc.trajectories import TrajectoryFileError, load_trajectory

    # Kinova's joint 1 is continuous: no position limit catches 1e300
    names = ",".join(kinova.dof_joint_names)
    path = _write(tmp_path / "far.csv", f"time,{names}\n0,0,3,3,0,3,0\n1,1e300,3,3,0,3,0\n")
    with pytest.raises(TrajectoryFileError, match="line 3: joint 'j2s6s200_joint_1' is 1e"
                                                  r"\+300, beyond ±1e\+09: not an arm's"):
        load_trajectory(path, kinova)


# ---------------------------------------------------------------- NPZ
def npz(path: Path, **arrays) -> Path:
    """``np.savez`` of the arrays, UR5 names and a two-point trajectory by default."""
    base = {"t": np.arange(2.0), "q": np.zeros((2, 6)), "joint_names": np.array(UR5_JOINTS)}
    base.update(arrays)
    np.savez(path, **{k: v for k, v in base.items() if v is not None})
    return path


@pytest.mark.parametrize(("arrays", "fragment"), [
    ({"q": np.float64(1.0)}, "array 'q': float64 of shape (): expected real numbers of shape "
                             "(N, 6), one column per entry of joint_names"),
    ({"q": np.zeros((2, 5))}, "array 'q': float64 of shape (2, 5): expected real numbers of "
                              "shape (2, 6)"),
    ({"t": np.arange(3.0)}, "array 't': float64 of shape (3,): expected real numbers of shape "
                            "(2,), one per row of q"),
    ({"q": np.zeros((2, 6), complex)}, "array 'q': complex128 of shape (2, 6)"),
    ({"joint_names": np.arange(6)}, "array 'joint_names': int64 of shape (6,): must be a "
                                    "vector of strings, one per column of q"),
    ({"joint_names": np.array([b"shoulder_pan_joint", *map(str.encode, UR5_JOINTS[1:5]),
                               b"wrist_3_jiont"])},
     "column 'wrist_3_jiont': unknown joint"),
    ({"x": np.zeros(2)}, "array 'x': unknown array (this file may hold t, q, v, a, joint_names)"),
    ({"t": None}, "no array 't' (it has joint_names, q)"),
])
def test_npz_messages_name_the_array_at_fault(ur5, tmp_path, arrays, fragment):
    from absmc.trajectories import TrajectoryFileError, load_trajectory

    with pytest.raises(TrajectoryFileError) as info:
        load_trajectory(npz(tmp_path / "bad.npz", **arrays), ur5)
    assert fragment in str(info.value)


def test_bytes_joint_names_are_decoded(ur5, tmp_path):
    from absmc.trajectories import load_trajectory

    path = npz(tmp_path / "bytes.npz", q=np.full((2, 6), 0.1),
               joint_names=np.array([n.encode() for n in UR5_JOINTS]))
    assert load_trajectory(path, ur5, end="exact")(1.0)[0] == pytest.approx([0.1] * 6)


def test_an_npz_is_refused_from_its_headers_before_it_is_read(ur5, tmp_path):
    from absmc.trajectories import TrajectoryFileError, load_trajectory

    def refused(path, fragment):
        with pytest.raises(TrajectoryFileError) as info:
            load_trajectory(path, ur5)
        assert fragment in str(info.value), str(info.value)

    refused(_write(tmp_path / "text.npz", "not a zip\n"),
            "not an NPZ file (np.savez writes a zip of .npy arrays): File is not a zip file")
    np.savez(tmp_path / "objects.npz", t=np.arange(2.0), q=np.zeros((2, 6)),
             joint_names=np.array(UR5_JOINTS, dtype=object))
    refused(tmp_path / "objects.npz", "array 'joint_names': dtype object: not an array of "
                                      "numbers or strings")
    header = io.BytesIO()  # a q that claims 10¹² rows and holds none
    np.lib.format.write_array_header_1_0(header, {"descr": "<f8", "fortran_order": False,
                                                  "shape": (10**12, 6)})
    with zipfile.ZipFile(tmp_path / "liar.npz", "w") as archive:
        archive.writestr("t.npy", _npy(np.arange(2.0)))
        archive.writestr("q.npy", header.getvalue())
        archive.writestr("joint_names.npy", _npy(np.array(UR5_JOINTS)))
    refused(tmp_path / "liar.npz", "array 'q': shape (1000000000000, 6): over the limits")
    with zipfile.ZipFile(tmp_path / "many.npz", "w") as archive:
        for k in range(100):
            archive.writestr(f"x{k}.npy", b"")
    refused(tmp_path / "many.npz", "more than 64 zip entries")


# ---------------------------------------------------------------- the fuzzer
#: Values a CSV cell or an array entry is set to: extremes, non-numbers, odd spellings.
CELLS = ("nan", "inf", "-inf", "1e308", "-1e308", "1e400", "1e-300", "1e10", "", "abc",
         "0x10", "1_0", " 1 ", "9" * 400, "1,5", "\x00", '"1"', "é", "-0", "+.5", "3.2",
         "-3.2", "7", "100", "1e9")
#: Values a time is set to.
TIMES = ("1.7e9", "1e300", "-1", "0", "86401", "1e-300", "1e-7", "nan", "5e-7", "0.5", "2")

KINDS = ("cell", "time", "header", "size", "array", "names", "key", "bytes")


def _pick(rng, items):
    return items[int(rng.integers(len(items)))]


def base_rows(rng) -> tuple[list[str], list[list[str]]]:
    """A valid trajectory's header and rows as text: 5 points, derivatives or not."""
    header = HEADER.split(",")
    t = np.linspace(0.0, 1.0, 5)
    q = np.outer(np.sin(t), rng.uniform(-0.5, 0.5, 6))
    rows = np.column_stack([t, q])
    if rng.random() < 0.3:
        header += [n + s for s in (".velocity", ".acceleration") for n in UR5_JOINTS]
        rows = np.column_stack([rows, np.zeros((5, 12))])
    return header, [[repr(float(x)) for x in row] for row in rows]


def mutate_csv(header, rows, rng) -> tuple[str, str]:
    """One mutation of a CSV's header and rows (in place); the text and a description."""
    kind = _pick(rng, ("cell", "time", "header", "size"))
    delimiter, prefix = ",", ""
    k = int(rng.integers(len(rows)))
    if kind == "cell":
        j = int(rng.integers(len(header)))
        rows[k][j] = _pick(rng, CELLS)
        done = f"cell {k},{header[j]} = {rows[k][j][:12]!r}"
    elif kind == "time":
        how = _pick(rng, ("value", "offset", "close"))
        if how == "value":
            rows[k][0] = _pick(rng, TIMES)
        elif how == "offset":
            for row in rows:
                row[0] = repr(float(row[0]) + float(_pick(rng, TIMES[:5])))
        elif k:
            rows[k][0] = repr(float(rows[k - 1][0]) + float(_pick(rng, ("1e-300", "1e-7", "1e-6"))))
        done = f"time {how} row {k}"
    elif kind == "header":
        how = _pick(rng, ("rename", "duplicate", "drop", "quote", "tab", "semicolon", "bom",
                          "comment", "space"))
        j = int(rng.integers(len(header)))
        if how == "rename":
            header[j] = _pick(rng, ("", "t", "TIME", header[j].upper(), header[j][:-1], "x" * 300,
                                    "elbow_joint.velocity", "wrist_1_joint"))
        elif how == "duplicate":
            header[j] = header[(j + 1) % len(header)]
        elif how == "drop":
            del header[j]
        elif how == "quote":
            header = [f'"{n}"' for n in header]
        elif how in ("tab", "semicolon", "space"):
            delimiter = {"tab": "\t", "semicolon": ";", "space": " "}[how]
        elif how == "bom":
            prefix = "\ufeff"
        else:
            prefix = "# a comment\n\n"
        done = f"header {how} {j}"
    else:
        how = _pick(rng, ("few", "repeat", "short", "long", "many", "wide"))
        if how == "few":
            del rows[int(rng.integers(2)):]
        elif how == "repeat":
            rows.insert(k, list(rows[k]))
        elif how == "short":
            rows[k].pop()
        elif how == "long":
            rows[k][-1] = "1" * 70_000
        elif how == "many":
            last = float(rows[-1][0]) if _is_float(rows[-1][0]) else 1.0
            rows += [[repr(last + 1e-3 * (i + 1)), *rows[-1][1:]] for i in range(2000)]
        else:
            for row in rows:
                row.append("0")
        done = f"size {how} row {k}"
    text = prefix + delimiter.join(header) + "\n" + "".join(delimiter.join(r) + "\n"
                                                           for r in rows)
    return text, f"csv {done}"


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def mutate_npz(rng) -> tuple[bytes, str]:
    """One mutation of a valid NPZ trajectory; its bytes and a description."""
    t = np.linspace(0.0, 1.0, 5)
    arrays = {"t": t, "q": np.outer(np.sin(t), rng.uniform(-0.5, 0.5, 6)),
              "joint_names": np.array(UR5_JOINTS)}
    if rng.random() < 0.3:
        arrays.update(v=np.zeros((5, 6)), a=np.zeros((5, 6)))
    kind = _pick(rng, ("array", "names", "key", "time", "value", "bytes"))
    key = _pick(rng, sorted(arrays))
    if kind == "array":
        arr = arrays[key]
        how = _pick(rng, ("scalar", "flat", "transpose", "empty", "3d", "complex", "bool",
                          "str", "float16", "big", "fortran", "int", "uint8", "datetime",
                          "record"))
        arrays[key] = {
            "scalar": lambda: np.float64(1.0), "flat": lambda: arr.ravel(),
            "transpose": lambda: arr.T, "empty": lambda: arr[:0], "3d": lambda: arr[..., None],
            "complex": lambda: arr.astype(complex) if arr.dtype.kind == "f" else arr,
            "bool": lambda: np.ones(arr.shape, bool), "str": lambda: arr.astype(str),
            "float16": lambda: arr.astype(np.float16) if arr.dtype.kind == "f" else arr,
            "big": lambda: arr.astype(">f8") if arr.dtype.kind == "f" else arr,
            "fortran": lambda: np.asfortranarray(arr), "int": lambda: np.ones(arr.shape, int),
            "uint8": lambda: np.ones(arr.shape, np.uint8),
            "datetime": lambda: np.zeros(arr.shape, "datetime64[s]"),
            "record": lambda: np.zeros(arr.shape[:1], [("x", "<f8")]),
        }[how]()
        done = f"array {key} {how}"
    elif kind == "names":
        how = _pick(rng, ("bytes", "rename", "duplicate", "long", "2d", "bad utf-8"))
        names = list(UR5_JOINTS)
        if how == "rename":
            names[int(rng.integers(6))] = "wrist_4_joint"
        elif how == "duplicate":
            names[0] = names[1]
        elif how == "long":
            names[0] = "x" * 5000
        arrays["joint_names"] = {"bytes": np.array([n.encode() for n in names]),
                                 "2d": np.array([names]),
                                 "bad utf-8": np.array([b"\xff\xfe", *map(str.encode, names[1:])])
                                 }.get(how, np.array(names))
        done = f"names {how}"
    elif kind == "key":
        how = _pick(rng, ("drop", "extra", "rename"))
        if how == "drop":
            del arrays[key]
        elif how == "extra":
            arrays["x"] = np.zeros(2)
        else:
            arrays[key.upper()] = arrays.pop(key)
        done = f"key {how} {key}"
    elif kind in ("time", "value"):
        target = "t" if kind == "time" else _pick(rng, [k for k in ("q", "v", "a") if k in arrays])
        arr = arrays[target].copy()
        flat = arr.reshape(-1)
        flat[int(rng.integers(flat.size))] = float(_pick(rng, TIMES if kind == "time" else
                                                         CELLS[:8] + ("3.2", "1e9")))
        arrays[target] = arr
        done = f"{kind} {target}"
    out = io.BytesIO()
    (np.savez_compressed if rng.random() < 0.5 else np.savez)(out, **arrays)
    data = bytearray(out.getvalue())
    if kind == "bytes":
        how = _pick(rng, ("flip", "truncate", "append", "random"))
        if how == "flip":
            for _ in range(int(rng.integers(1, 8))):
                data[int(rng.integers(len(data)))] ^= 1 << int(rng.integers(8))
        elif how == "truncate":
            del data[int(rng.integers(len(data))):]
        elif how == "append":
            data += bytes(rng.integers(0, 256, 100, dtype=np.uint8))
        else:
            data = bytearray(rng.integers(0, 256, 500, dtype=np.uint8).tobytes())
        done = f"bytes {how}"
    return bytes(data), f"npz {done}"


def outcome(path: Path, robot, timed: bool) -> str:
    """``OK <headline>`` when the file loads and its feasibility report is finite, ``ERR
    <type>`` when refused with an AbsmcError, ``OTHER`` for anything else."""
    import absmc
    from absmc.feasibility import check
    from absmc.track import trajectory_setup
    from absmc.trajectories import RuckigMove, load_trajectory, load_waypoints

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # a TrajectoryWarning is fine
            warnings.simplefilter("error", RuntimeWarning)  # an overflow is not
            if timed:
                trajectory = load_trajectory(path, robot)
            else:
                points = np.vstack([robot.q_home[None], load_waypoints(path, robot)])
                trajectory = RuckigMove(points, robot, max_acceleration=2.0, max_jerk=10.0)
            reference = trajectory_setup(robot, trajectory).reference
            report = check(robot, reference, np.linspace(0.0, reference.duration, 50))
        arrays = (report.q, report.v, report.a, report.tau)
        if not all(np.isfinite(x).all() for x in arrays):
            return "OTHER non-finite report: " + report.headline()[:100]
        return f"OK {report.headline()[:60]}"
    except absmc.AbsmcError as exc:
        return f"ERR {type(exc).__name__}: {str(exc)[:150]!r}"
    except Exception as exc:  # what the fuzzer looks for
        return f"OTHER {type(exc).__name__}: {str(exc)[:300]!r}"


def run(first: int, count: int, out_dir: Path) -> None:
    """Print ``seed mutation -> outcome`` for seeds first … first + count − 1.

    The line's head is flushed before the mutant is read, so the last line of a run that
    crashes or hangs names the mutant.
    """
    import absmc

    robot = absmc.load_robot("ur5")
    for seed in range(first, first + count):
        rng = np.random.default_rng(seed)
        timed = rng.random() < 0.8
        if rng.random() < 0.5:
            header, rows = base_rows(rng)
            if not timed:
                header = header[1:7]
                rows = [row[1:7] for row in rows]
            text, done = mutate_csv(header, rows, rng)
            path = out_dir / f"mutant_{seed}.csv"
            path.write_text(text, encoding="utf-8", errors="surrogatepass")
        else:
            data, done = mutate_npz(rng)
            path = out_dir / f"mutant_{seed}.npz"
            path.write_bytes(data)
        mode = "trajectory" if timed else "waypoints"
        print(f"{seed} {mode} [{done}] -> ", end="", flush=True)
        print(outcome(path, robot, timed), flush=True)
        path.unlink()


def fuzz(tmp_path: Path, first: int, count: int, timeout: float) -> list[str]:
    """Run seeds first … first + count − 1 in a limited child; its lines, checked."""
    return run_batch(__file__, first, count, tmp_path, timeout, preexec_fn=limit_child)


def _outcomes(lines: list[str]) -> Counter:
    return Counter(line.split("-> ", 1)[1].split(":")[0].split(" ")[0] for line in lines)


def test_mutated_files_load_or_are_refused_with_an_absmc_error(tmp_path):
    kinds = _outcomes(fuzz(tmp_path, 0, 300, timeout=CHILD_TIMEOUT))
    assert kinds["OK"] >= 30 and kinds["ERR"] >= 100, kinds  # both ends are reached


@pytest.mark.slow
def test_thousands_of_mutated_files(tmp_path):
    assert _outcomes(fuzz(tmp_path, 300, 3000, timeout=1800))["OK"] >= 300


if __name__ == "__main__":
    run(int(sys.argv[1]), int(sys.argv[2]), Path(sys.argv[3]))
