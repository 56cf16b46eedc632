"""Robots shared by the test files that do not make their own (loaded once per session)."""

import warnings

import pytest

import absmc


def _load(name):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # effort limits, meshes: not what the tests are about
        return absmc.load_robot(name)


@pytest.fixture(scope="session")
def ur5():
    return _load("ur5")


@pytest.fixture(scope="session")
def paper():
    return _load("paper")


@pytest.fixture(scope="session")
def kinova():
    return _load("kinova")
