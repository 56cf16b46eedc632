"""Tests of the public API: what ``absmc`` exports and the error hierarchy."""

from __future__ import annotations

import importlib
import importlib.metadata
import inspect

import pytest

import absmc
import absmc.errors


def test_all_has_no_duplicates_and_only_strings():
    assert all(isinstance(name, str) for name in absmc.__all__)
    assert len(absmc.__all__) == len(set(absmc.__all__))


@pytest.mark.parametrize("name", absmc.__all__)
def test_every_name_in_all_is_importable(name):
    module = importlib.import_module("absmc")
    assert hasattr(module, name), f"absmc.__all__ lists {name!r} but absmc has no such name"
    assert getattr(module, name) is not None


def test_star_import_gives_all():
    namespace: dict = {}
    exec("from absmc import *", namespace)
    assert set(absmc.__all__) <= set(namespace)


def public_error_classes():
    return [obj for name, obj in vars(absmc.errors).items()
            if inspect.isclass(obj) and issubclass(obj, BaseException)
            and not name.startswith("_") and obj.__module__ == "absmc.errors"]


def test_errors_module_defines_errors():
    assert len(public_error_classes()) >= 10


@pytest.mark.parametrize("cls", public_error_classes(), ids=lambda c: c.__name__)
def test_every_error_derives_from_absmc_error(cls):
    assert issubclass(cls, absmc.AbsmcError)
    assert cls.__name__ in absmc.__all__, f"{cls.__name__} is not exported from absmc"
    assert getattr(absmc, cls.__name__) is cls


def test_every_exported_exception_is_an_absmc_error_or_a_warning():
    for name in absmc.__all__:
        obj = getattr(absmc, name)
        if inspect.isclass(obj) and issubclass(obj, BaseException):
            assert issubclass(obj, (absmc.AbsmcError, Warning)), name


def test_absmc_error_is_an_exception():
    assert issubclass(absmc.AbsmcError, Exception)
    assert not issubclass(absmc.AbsmcError, (ValueError, RuntimeError, OSError))


def test_error_subclasses_keep_standard_bases():
    # callers that catch the standard types still catch absmc's
    assert issubclass(absmc.ShapeError, ValueError)
    assert issubclass(absmc.NonFiniteError, ValueError)
    assert issubclass(absmc.GainsError, ValueError)
    assert issubclass(absmc.ConfigurationError, ValueError)
    assert issubclass(absmc.ReferenceLimitError, ValueError)
    assert issubclass(absmc.DivergenceError, RuntimeError)
    assert issubclass(absmc.ControllerStateError, RuntimeError)
    assert issubclass(absmc.OutputError, OSError)
    assert issubclass(absmc.UnknownRobotError, absmc.RobotModelError)


def test_errors_carry_their_data():
    err = absmc.DivergenceError(1.25, "elbow", "velocity is not finite")
    assert (err.time, err.joint) == (1.25, "elbow")
    assert "t = 1.2500 s" in str(err) and "'elbow'" in str(err)
    err = absmc.ReferenceLimitError("wrist", 3.5, -1.0, 2.0)
    assert (err.joint, err.value, err.lower, err.upper) == ("wrist", 3.5, -1.0, 2.0)
    assert "wrist" in str(err) and "3.5" in str(err)
    err = absmc.UnknownRobotError("pnda", ["panda"])
    assert err.suggestions == ["panda"] and "did you mean panda" in str(err)


def test_observer_warning_is_a_warning():
    assert issubclass(absmc.ObserverConditionWarning, Warning)


def test_version_matches_the_package_metadata():
    try:
        installed = importlib.metadata.version("absmc")
    except importlib.metadata.PackageNotFoundError:
        pytest.skip("absmc is not installed")
    assert absmc.__version__ == installed


def test_controllers_registry():
    assert set(absmc.CONTROLLERS) == {"smc", "absmc", "ndo_absmc", "pd_gravity",
                                      "computed_torque", "computed_torque_mo",
                                      "computed_torque_ndo", "smc_boundary", "super_twisting",
                                      "nftsmc", "tde", "adrc", "slotine_li"}
    for name, cls in absmc.CONTROLLERS.items():
        assert issubclass(cls, absmc.Controller) and cls.name == name
