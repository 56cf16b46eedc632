"""Build absmc's optional compiled step, ``absmc._native``, from Pinocchio's headers.

Everything else is in pyproject.toml. The extension instantiates Pinocchio's CRBA, Coriolis,
gravity and ABA algorithms from the headers of the build environment's ``libpinocchio``, with
Eigen's headers from ``cmeel-eigen`` and Boost's from ``cmeel-boost`` (pyproject.toml's
build requirements), for the twelve joint kinds it rebuilds models from (about 40 s to
compile; Pinocchio's default collection of 25 kinds took 3 minutes). Without a C++ compiler,
or without those headers, absmc installs without it and runs the same numbers on Pinocchio's
Python bindings (absmc/compiled/bridge.py). ``ABSMC_BUILD_NATIVE=0`` skips it.
"""

import os
import sys
from importlib.metadata import PackageNotFoundError, distribution

from setuptools import Extension, setup


def _include_dirs() -> list[str]:
    """Pinocchio's, Boost's and Eigen's header folders in the build environment."""
    return [str(distribution("libpinocchio").locate_file("cmeel.prefix/include")),
            str(distribution("cmeel-boost").locate_file("cmeel.prefix/include")),
            str(distribution("cmeel-eigen").locate_file("cmeel.prefix/include/eigen3"))]


def _extensions() -> list[Extension]:
    if os.environ.get("ABSMC_BUILD_NATIVE", "1") == "0":
        return []
    try:
        include_dirs = _include_dirs()
    except PackageNotFoundError as exc:
        print(f"absmc: not building absmc._native ({exc.name} is not installed in the build "
              "environment); the Python path is used", file=sys.stderr)
        return []
    return [Extension(
        "absmc._native", ["absmc/_native.cpp"], include_dirs=include_dirs, language="c++",
        # boost::get of a joint kind outside the extension's collection (Pinocchio asks
        # for mimic joints) answers "not this kind" instead of failing to compile
        define_macros=[("NDEBUG", None), ("BOOST_VARIANT_USE_RELAXED_GET_BY_DEFAULT", None)],
        extra_compile_args=["-std=c++17", "-O3", "-g0", "-fvisibility=hidden", "-ffp-contract=off"],
        optional=True)]


setup(ext_modules=_extensions())
