"""Every script in examples/ runs, with a short duration, and says what it should.

Each runs as a user runs it (``python examples/NAME.py ARGS``), in a child process whose
working directory is a temporary folder, from a copy of the script there: what it writes
(its outputs, numba's cache of a law it defines) lands in the temporary folder, never in
the repository. A new example without an entry in EXAMPLES fails
``test_every_example_is_run``.
"""

from __future__ import annotations

import importlib.util
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES_DIR = ROOT / "examples"
DOCS_EXAMPLES = ROOT / "docs" / "examples"

#: name -> (arguments, lines its output must contain, optional module it needs, files it
#: writes under its working directory).
EXAMPLES = {
    "paper_two_link": (["--duration", "0.5"],
                       ["NDO + adaptive backstepping SMC", "hand-written loop"], None, ()),
    "ur5_safety_loop": (["--duration", "0.3", "--unpaced"],
                        ["1 kHz loop, 300 periods", "fault: None"], None, ()),
    "csv_on_mujoco": (["--duration", "0.3",
                       "--trajectory", str(DOCS_EXAMPLES / "ur5_moving_ends.csv")],
                      ["ur5_moving_ends.csv: feasible", "on MuJoCo, the same URDF",
                       "0 torque-limit violations"], "mujoco", ()),
    "custom_controller": (["--duration", "0.5"],
                          ["PD + gravity + feedforward", "(native path)",
                           "behind the layer"], None, ()),
    "monte_carlo": (["--trials", "2", "--duration", "0.3", "--workers", "1", "--out", "mc"],
                    ["| ndo_absmc | rms_error_rad |", "wrote boxplot.png"], None,
                    ("mc/trials.csv", "mc/summary.md", "mc/boxplot.png")),
}
#: Examples that take more than a few seconds of CPU (a Dask cluster): the slow suite.
SLOW = {"monte_carlo"}


def test_every_example_is_run():
    scripts = {p.stem for p in EXAMPLES_DIR.glob("*.py")}
    assert scripts == set(EXAMPLES), "examples/ and tests/test_examples.py disagree"


def run_example(name: str, tmp_path: Path) -> subprocess.CompletedProcess:
    args, _, needs, _ = EXAMPLES[name]
    if needs and importlib.util.find_spec(needs) is None:
        pytest.skip(f"examples/{name}.py needs the optional {needs!r} package "
                    f"(pip install 'absmc[{needs}]')")
    script = tmp_path / f"{name}.py"
    shutil.copy(EXAMPLES_DIR / script.name, script)
    env = {**os.environ, "MPLBACKEND": "Agg", "PYTHONDONTWRITEBYTECODE": "1"}
    return subprocess.run([sys.executable, str(script), *args], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if n in SLOW
                                  else n for n in EXAMPLES])
def test_example_runs(name, tmp_path):
    before = sorted(p.name for p in EXAMPLES_DIR.iterdir())
    done = run_example(name, tmp_path)
    assert done.returncode == 0, f"examples/{name}.py failed:\n{done.stdout}\n{done.stderr}"
    for line in EXAMPLES[name][1]:
        assert line in done.stdout, f"examples/{name}.py did not print {line!r}:\n{done.stdout}"
    for path in EXAMPLES[name][3]:
        assert (tmp_path / path).is_file(), f"examples/{name}.py did not write {path}"
    assert sorted(p.name for p in EXAMPLES_DIR.iterdir()) == before  # wrote nothing there
