"""A seeded MJCF fuzzer: every mutant runs as a plant, or is refused with one AbsmcError.

Mutants of tests/fixtures/mujoco/arm3_renamed.xml (torque motors with ranges) and of
arm3_servo.xml (servos, replaced by generalised force) change what a user's MJCF can get
wrong: the time step and integrator, gains, gears, ranges, masses, inertias, damping and
the other joint attributes set to extreme, non-finite or non-numeric values; joints
retyped; elements removed or duplicated; flags and sizes added. Each mutant is built with
:meth:`MujocoPlant.from_mjcf` and, when built, runs 20 periods of NDO-ABSMC through
:func:`absmc.simulate` (the compiled loop, or every third mutant the Python one). The
outcome must be a run or an :class:`~absmc.errors.AbsmcError`: never another exception
(a RuntimeWarning from absmc counts as one), a crash or a hang, and no file written into
the working directory (MuJoCo's MUJOCO_LOG.TXT).

The mutants run in batches in a child process, this file run as a script, under
``resource.setrlimit`` limits of memory (address space) and CPU time, one output line
each, so a crash, a memory blow-up or a hang fails the test naming the seed and mutation.
"""

from __future__ import annotations

import copy
import resource
import sys
import warnings
import xml.etree.ElementTree as ElementTree
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from fuzzing import run_batch

pytest.importorskip("mujoco")

FIXTURES = Path(__file__).resolve().parent / "fixtures" / "mujoco"
BASES = {"motors": ("arm3_renamed.xml", {"shoulder": "j1", "elbow": "j2", "wrist": "j3"}),
         "servos": ("arm3_servo.xml", {})}

#: Address space [bytes] and CPU time [s] a child (a batch of mutants) may use.
MEMORY_LIMIT = 4 * 2**30
CPU_LIMIT = 120

#: Mutants per child process.
BATCH = 500

#: Numbers a numeric attribute's components are set to: extremes and non-finite ones.
NUMBERS = ("0", "-0", "-1", "1e-300", "1e-320", "1e300", "-1e300", "nan", "inf", "-inf",
           "1e-7", "1e-12", "1e12", "1e6", "0.5", "-0.5", "2")

#: Values any attribute is set to, rarely: what MuJoCo's parser must refuse.
SPELLINGS = ("abc", "", "1e400", "1 2", "0x10", " 1 ", "9" * 400)

#: The attributes the mutations aim at (any attribute of the file may be hit as well).
TARGETS = ("timestep", "gear", "gainprm", "ctrlrange", "forcerange", "range", "mass",
           "diaginertia", "damping", "armature", "frictionloss", "stiffness", "axis", "pos",
           "kp", "kv", "biasprm", "actuatorfrcrange", "springref", "ref")

#: Attributes added to an element (tag: (attribute, values)).
ADDED = {
    "joint": (("damping", "armature", "frictionloss", "stiffness", "range", "limited",
               "actuatorfrcrange", "actuatorgravcomp", "type"),
              ("1e6", "1e-9", "nan", "true", "-1 1", "1 -1", "0 0", "ball", "free", "slide")),
    "motor": (("ctrlrange", "forcerange", "ctrllimited", "gear", "group"),
              ("-1e-300 1e-300", "1 -1", "true", "0", "1e-300", "nan", "5")),
    "option": (("timestep", "integrator", "gravity", "viscosity", "density",
                "actuatorgroupdisable"),
               ("1e-300", "Euler", "implicit", "implicitfast", "RK4", "bogus", "0 0 1e300",
                "nan nan nan", "1e6", "0")),
}

INTEGRATORS = ("Euler", "RK4", "implicit", "implicitfast", "bogus", "")
JOINT_TYPES = ("hinge", "hinge", "slide", "ball", "free", "bogus")
FLAGS = ('<flag actuation="disable"/>', '<flag gravity="disable"/>',
         '<flag clampctrl="disable"/>', '<flag constraint="disable"/>',
         '<flag autoreset="disable"/>', '<flag energy="enable"/>')
SIZES = ('<size memory="1K"/>', '<size memory="3G"/>', '<size memory="100G"/>',
         '<size memory="-1"/>', '<size nstack="1"/>')

MUTATIONS = ("target", "target", "target", "target", "number", "number", "add", "add",
             "integrator", "retype", "delete", "duplicate", "flag", "size", "spelling")


def _pick(rng, items):
    items = list(items)
    return items[int(rng.integers(len(items)))] if items else None


def _option(root: ElementTree.Element) -> ElementTree.Element:
    option = root.find("option")
    if option is None:
        option = ElementTree.Element("option")
        root.insert(0, option)
    return option


def _set(element, attribute: str, value: str, kind: str) -> str:
    element.set(attribute, value)
    return f"{kind} <{element.tag}>.{attribute} = {value[:16]!r}"


def _numeric(value: str) -> bool:
    try:
        return bool([float(token) for token in value.split()])
    except ValueError:
        return False


def _numbers(element, attribute: str, rng, kind: str) -> str:
    """Set one component of a numeric attribute, or all of them, to numbers of NUMBERS."""
    tokens = element.get(attribute).split()
    if rng.random() < 0.5:
        tokens[int(rng.integers(len(tokens)))] = _pick(rng, NUMBERS)
    else:
        tokens = [_pick(rng, NUMBERS) for _ in tokens]
    return _set(element, attribute, " ".join(tokens), kind)


def mutate(root: ElementTree.Element, rng: np.random.Generator) -> str:
    """Apply one random mutation to the tree in place; a short description of it."""
    kind = _pick(rng, MUTATIONS)
    parents = {child: parent for parent in root.iter() for child in parent}
    attributes = [(e, a) for e in root.iter() for a in e.attrib]
    numeric = [(e, a) for e, a in attributes if _numeric(e.get(a))]
    if kind in ("target", "number"):
        aimed = [(e, a) for e, a in numeric if kind == "number" or a in TARGETS]
        element, attribute = _pick(rng, aimed or numeric)
        return _numbers(element, attribute, rng, kind)
    if kind == "spelling":
        element, attribute = _pick(rng, attributes)
        return _set(element, attribute, _pick(rng, SPELLINGS), kind)
    if kind == "add":
        tag = _pick(rng, ADDED)
        element = _option(root) if tag == "option" else _pick(rng, root.iter(tag))
        if element is None:
            return f"add: no <{tag}>"
        names, values = ADDED[tag]
        return _set(element, _pick(rng, names), _pick(rng, values), kind)
    if kind == "integrator":
        return _set(_option(root), "integrator", _pick(rng, INTEGRATORS), kind)
    if kind == "retype":
        joint = _pick(rng, root.iter("joint"))
        if joint is None:
            return "retype: no <joint>"
        return _set(joint, "type", _pick(rng, JOINT_TYPES), kind)
    if kind in ("flag", "size"):
        text = _pick(rng, FLAGS if kind == "flag" else SIZES)
        (_option(root) if kind == "flag" else root).insert(0, ElementTree.fromstring(text))
        return f"{kind} {text}"
    element = _pick(rng, parents)
    parent = parents[element]
    if kind == "delete":
        parent.remove(element)
    else:
        parent.insert(list(parent).index(element) + 1, copy.deepcopy(element))
    return f"{kind} <{element.tag} {element.get('name', '')}>"


def outcome(path: Path, robot, joint_map: dict, replace: bool, compiled: bool) -> str:
    """``OK …`` when the mutant builds and runs, ``ERR <type>: …`` or ``OTHER …``."""
    import absmc
    from absmc.plants.mujoco import MujocoPlant

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # MuJoCo's parser warnings (MujocoWarning)
            warnings.filterwarnings("error", category=RuntimeWarning, module="absmc")
            plant = MujocoPlant.from_mjcf(path, robot, 1e-3, joint_map=joint_map,
                                          replace_actuators=replace)
            if not compiled:
                plant.compiled_periods = lambda *args, **kwargs: None
            reference = absmc.SinusoidReference(0.2, 1.0, center=robot.q_home, robot=robot)
            result = absmc.simulate(absmc.NDOABSMC(robot), reference, duration=0.02,
                                    plant=plant)
        if not np.isfinite(result.q).all():
            return "OTHER a run that returned a non-finite state"
        return f"OK substeps={plant.substeps}"
    except absmc.AbsmcError as exc:
        return f"ERR {type(exc).__name__}: {str(exc)[:150]}"
    except Exception as exc:  # what the fuzzer looks for
        return f"OTHER {type(exc).__name__}: {str(exc)[:300]}"


def run(first: int, count: int, out_dir: Path) -> None:
    """Print ``seed base mutations -> outcome`` for seeds first … first + count − 1.

    The line's head is flushed before the mutant is built, so the last line of a run that
    crashes or hangs names the mutant.
    """
    import absmc

    robot = absmc.Robot.from_urdf(FIXTURES / "arm3.urdf")
    trees = {name: ElementTree.parse(FIXTURES / file) for name, (file, _) in BASES.items()}
    names = sorted(BASES)
    for seed in range(first, first + count):
        rng = np.random.default_rng(seed)
        base = names[int(rng.integers(len(names)))]
        root = copy.deepcopy(trees[base].getroot())
        done = [mutate(root, rng) for _ in range(int(rng.integers(1, 4)))]
        path = out_dir / f"mutant_{seed}.xml"
        ElementTree.ElementTree(root).write(path, encoding="utf-8")
        print(f"{seed} {base} [{'; '.join(done)}] -> ", end="", flush=True)
        print(outcome(path, robot, BASES[base][1], base == "servos", seed % 3 != 0),
              flush=True)
        path.unlink()


def _limit() -> None:
    """The child's limits: address space and CPU time."""
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))
    resource.setrlimit(resource.RLIMIT_CPU, (CPU_LIMIT, CPU_LIMIT))


def fuzz(tmp_path: Path, first: int, count: int, timeout: float) -> list[str]:
    """Run seeds first … first + count − 1 in limited child processes; their lines, checked."""
    lines = []
    for start in range(first, first + count, BATCH):
        lines += _batch(tmp_path, start, min(BATCH, first + count - start), timeout)
    return lines


def _batch(tmp_path: Path, first: int, count: int, timeout: float) -> list[str]:
    """Run seeds first … first + count − 1 in one limited child process; its lines, checked."""
    cwd = tmp_path / f"cwd_{first}"
    cwd.mkdir()
    lines = run_batch(__file__, first, count, tmp_path, timeout, cwd=cwd, preexec_fn=_limit)
    assert list(cwd.iterdir()) == [], "a file in the working directory"
    return lines


def _outcomes(lines: list[str]) -> Counter:
    return Counter(line.split("-> ", 1)[1].split(":")[0].split(" substeps=")[0]
                   for line in lines)


def test_mutants_run_or_are_refused_with_an_absmc_error(tmp_path):
    lines = fuzz(tmp_path, 0, 100, timeout=300)
    kinds = _outcomes(lines)
    # the mutants reach both ends: some still run, and the checks refuse many
    assert kinds["OK"] >= 15 and sum(n for k, n in kinds.items() if k != "OK") >= 15, kinds


@pytest.mark.slow
def test_thousands_of_mutants(tmp_path):
    lines = fuzz(tmp_path, 100, 3000, timeout=600)
    assert _outcomes(lines)["OK"] >= 300


if __name__ == "__main__":
    run(int(sys.argv[1]), int(sys.argv[2]), Path(sys.argv[3]))
