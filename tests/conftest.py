"""What the test files share, computed once per test process (each pytest-xdist worker).

Robots: ``ur5``, ``paper`` and ``kinova`` for tests that only read them, and ``robot_copy(name)``
for a fresh copy of any robot (own Pinocchio data, the compiled model decided under the
test's own ``ABSMC_NATIVE``) without parsing its URDF and meshes again. Command runs:
``track_ur5``, one ``absmc track ur5 --duration 0.3`` that several files check.

The suite runs on pytest-xdist workers (``-n auto --dist loadgroup``, pyproject.toml). A
session fixture is computed once per worker, so the tests sharing an expensive one carry one
``xdist_group`` mark, and ``loadgroup`` runs a group's tests on one worker, one at a time:

- ``track_ur5``: the tests that use the fixture of that name (marked here, below);
- ``every_fixed_base_arm``: the tests that load every fixed-base arm example-robot-data ships;
- ``dask``: tests that start Dask clusters (local or by hand) or kill their workers;
- ``viewer``: tests that start the live Meshcat viewer (the first free port from 7000), and
  the real-browser tests;
- ``figures``, ``ur5_runs``: the tests of one file's expensive module fixture.

On a worker the slow tests run first (below), so that no long test starts last.
"""

from __future__ import annotations

import contextlib
import io
import warnings
from dataclasses import dataclass
from pathlib import Path

import pytest

import absmc

#: Session fixtures computed once for the tests of one xdist group, named as the fixture.
GROUPED_FIXTURES = ("track_ur5",)


@pytest.hookimpl(trylast=True)  # after pytest's own ordering by fixtures
def pytest_collection_modifyitems(config, items):
    for item in items:
        for name in GROUPED_FIXTURES:
            if name in item.fixturenames:
                item.add_marker(pytest.mark.xdist_group(name))
    if hasattr(config, "workerinput"):  # an xdist worker: the slow tests first, so that
        # none starts last while the other workers have nothing left (stable: each file's
        # order kept); loadgroup hands out the groups before them
        items.sort(key=lambda item: item.get_closest_marker("slow") is None)


_LOADED: dict = {}


def _loaded(name, **options) -> absmc.Robot:
    """``absmc.load_robot(name, **options)``, parsed once per process; not to be changed."""
    key = (str(name), tuple(sorted(options.items())))
    if key not in _LOADED:  # a robot that does not load raises on every call
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # effort limits, meshes: not what tests are about
            _LOADED[key] = absmc.load_robot(name, **options)
    return _LOADED[key]


@pytest.fixture(scope="session")
def robot_copy():
    """``robot_copy(name, **options)``: a copy of ``absmc.load_robot(name, **options)``.

    The URDF is parsed once per process; each call returns ``Robot.copy()`` of it, which is
    a robot of its own (model, data; its compiled model built on first use, under the
    ``ABSMC_NATIVE`` of that moment). Load warnings are not repeated: a test about them
    calls ``absmc.load_robot``.
    """

    def robot_copy(name, **options):
        robot = _loaded(name, **options)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the copy's inertia check warns as the load did
            return robot.copy()

    return robot_copy


@pytest.fixture(scope="session")
def ur5(robot_copy):
    return robot_copy("ur5")


@pytest.fixture(scope="session")
def paper(robot_copy):
    return robot_copy("paper")


@pytest.fixture(scope="session")
def kinova(robot_copy):
    return robot_copy("kinova")


@dataclass(frozen=True)
class CliRun:
    """An in-process ``absmc`` command: its exit status, printed text and output folder."""

    code: int
    out: str
    err: str
    folder: Path

    @property
    def lines(self) -> list[str]:
        """Stdout's lines, as the tests read them from ``capsys``."""
        return self.out.strip().splitlines()


def run_cli(argv: list[str], folder: Path) -> CliRun:
    """``absmc ARGV --out FOLDER`` in this process, its stdout and stderr captured."""
    from absmc.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([*argv, "--out", str(folder)])
    return CliRun(code, out.getvalue(), err.getvalue(), folder)


@pytest.fixture(scope="session")
def track_ur5(tmp_path_factory) -> CliRun:
    """``absmc track ur5 --duration 0.3`` (default safety layer, seed, plant), run once.

    Its tests only read the folder (they are grouped by :data:`GROUPED_FIXTURES`).
    """
    return run_cli(["track", "ur5", "--duration", "0.3"],
                   tmp_path_factory.mktemp("track_ur5") / "ur5")
