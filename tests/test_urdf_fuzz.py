"""A seeded URDF fuzzer: every mutant loads and runs, or is refused with one AbsmcError.

Mutants of the paper's URDF and example-robot-data's UR5 (elements deleted or duplicated,
attribute values swapped, set to extreme or non-numeric numbers or dropped, links and
joints reordered or renamed, joint types changed, mimic tags added) are loaded with
:func:`absmc.load_robot`; a robot that loads runs one NDO-ABSMC control step. The outcome
must be a run or an :class:`~absmc.errors.AbsmcError`: never another exception (a
RuntimeWarning from absmc counts as one, as in the test suite's settings), a crash or a
hang. The mutants run in a subprocess, this file run as a script, one output line each,
so a SIGSEGV or a hang fails the test naming the seed and mutation that caused it.
"""

from __future__ import annotations

import copy
import sys
import warnings
import xml.etree.ElementTree as ElementTree
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from fuzzing import run_batch

PAPER_URDF = Path(__file__).resolve().parent.parent / "robots" / "two_link_paper.urdf"

#: Values a numeric attribute is set to: extremes, non-numbers, odd spellings.
EXTREMES = ("1e308", "-1e308", "0", "-0", "1e-320", "nan", "inf", "-inf", "1e400", "abc", "",
            "1 2", "0x10", "1_0", " 1 ", "9" * 5000, "x" * 5000)

JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")

MUTATIONS = ("delete", "duplicate", "swap", "extreme", "component", "drop", "reorder",
             "rename", "retype", "mimic")


def _pick(rng, items):
    return items[int(rng.integers(len(items)))] if items else None


def mutate(root: ElementTree.Element, rng: np.random.Generator) -> str:
    """Apply one random mutation to the tree in place; a short description of it."""
    kind = _pick(rng, MUTATIONS)
    parents = {child: parent for parent in root.iter() for child in parent}
    elements = list(parents)
    attributes = [(e, a) for e in root.iter() for a in e.attrib]
    if kind == "delete":
        element = _pick(rng, elements)
        parents[element].remove(element)
        return f"delete <{element.tag} {element.get('name', '')}>"
    if kind == "duplicate":
        element = _pick(rng, elements)
        parent = parents[element]
        parent.insert(list(parent).index(element) + 1, copy.deepcopy(element))
        return f"duplicate <{element.tag} {element.get('name', '')}>"
    if kind == "swap":
        (e1, a1), (e2, a2) = _pick(rng, attributes), _pick(rng, attributes)
        v1, v2 = e1.get(a1), e2.get(a2)
        e1.set(a1, v2)
        e2.set(a2, v1)
        return f"swap <{e1.tag}>.{a1} <-> <{e2.tag}>.{a2}"
    if kind in ("extreme", "component"):
        value = _pick(rng, EXTREMES)
        element, attribute = _pick(rng, attributes)
        tokens = element.get(attribute).split()
        if kind == "component" and len(tokens) > 1:
            tokens[int(rng.integers(len(tokens)))] = value
            value = " ".join(tokens)
        element.set(attribute, value)
        return f"{kind} <{element.tag}>.{attribute} = {value[:12]!r}"
    if kind == "drop":
        element, attribute = _pick(rng, attributes)
        del element.attrib[attribute]
        return f"drop <{element.tag}>.{attribute}"
    if kind == "reorder":
        children = list(root)
        for child in children:
            root.remove(child)
        for i in rng.permutation(len(children)):
            root.append(children[i])
        return "reorder"
    joints = root.findall("joint")
    joint = _pick(rng, joints)
    if joint is None:
        return f"{kind}: no joint"
    if kind == "rename":
        ref = joint.find(_pick(rng, ("parent", "child")))
        if ref is None:
            return "rename: no reference"
        old = ref.get("link")
        if rng.random() < 0.5:
            ref.set("link", "renamed")
            return f"rename reference {old!r} of joint {joint.get('name')!r}"
        for link in root.findall("link"):
            if link.get("name") == old:
                link.set("name", "renamed")
        return f"rename link {old!r}"
    if kind == "retype":
        new = _pick(rng, JOINT_TYPES)
        joint.set("type", new)
        return f"retype joint {joint.get('name')!r} {new}"
    leader = _pick(rng, [j.get("name", "") for j in joints] + ["ghost"])
    ElementTree.SubElement(joint, "mimic", joint=leader, multiplier="-1", offset="0.1")
    return f"mimic joint {joint.get('name')!r} follows {leader!r}"


def base_urdfs() -> dict[str, Path]:
    """The URDFs the mutants come from."""
    from example_robot_data.robots_loader import ROBOTS

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ur5 = Path(ROBOTS["ur5"]().df_path)
    return {"paper": PAPER_URDF, "ur5": ur5}


def urdf_mass(path: Path) -> float:
    """Sum of the links' masses as the file gives them (each link's first ``<inertial>``)."""
    links = ElementTree.parse(path).getroot().findall("link")
    return sum(float(link.find("inertial/mass").get("value")) for link in links
               if link.find("inertial") is not None)


def outcome(path: Path) -> str:
    """``OK nv=…`` when the URDF loads and a control step runs, ``ERR <type>`` or ``OTHER``.

    A model that loads must carry the file's mass: urdfdom drops an ``<inertial>`` it
    cannot read, and absmc would then simulate another model than it checked.
    """
    import absmc

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # missing meshes, example-robot-data chatter
            warnings.filterwarnings("error", category=RuntimeWarning, module="absmc")
            robot = absmc.load_robot(path)
            controller = absmc.NDOABSMC(robot)
            controller.reset(robot.q_home)
            zero = np.zeros(robot.nv)
            tau = controller(robot.q_home, zero, robot.q_home, zero, zero)
        model = robot.model
        mass = sum(model.inertias[i].mass for i in range(model.njoints))
        if not np.isclose(mass, urdf_mass(path), rtol=1e-9, atol=1e-12):
            return f"OTHER mass: Pinocchio has {mass!r} kg, the file {urdf_mass(path)!r} kg"
        return f"OK nv={robot.nv} |tau|={np.abs(tau).max():.3g}"
    except absmc.AbsmcError as exc:
        return f"ERR {type(exc).__name__}: {str(exc)[:150]}"
    except Exception as exc:  # what the fuzzer looks for
        return f"OTHER {type(exc).__name__}: {str(exc)[:300]}"


def run(first: int, count: int, out_dir: Path) -> None:
    """Print ``seed base mutations -> outcome`` for seeds first … first + count − 1.

    The line's head is flushed before the mutant is loaded, so the last line of a run
    that crashes or hangs names the mutant.
    """
    bases = {name: ElementTree.parse(path) for name, path in base_urdfs().items()}
    names = sorted(bases)
    for seed in range(first, first + count):
        rng = np.random.default_rng(seed)
        base = names[int(rng.integers(len(names)))]
        root = copy.deepcopy(bases[base].getroot())
        done = [mutate(root, rng) for _ in range(int(rng.integers(1, 4)))]
        path = out_dir / f"mutant_{seed}.urdf"
        ElementTree.ElementTree(root).write(path, encoding="utf-8", xml_declaration=True)
        print(f"{seed} {base} [{'; '.join(done)}] -> ", end="", flush=True)
        print(outcome(path), flush=True)
        path.unlink()


def fuzz(tmp_path: Path, first: int, count: int, timeout: float) -> list[str]:
    """Run seeds first … first + count − 1 in a subprocess; its lines, checked."""
    return run_batch(__file__, first, count, tmp_path, timeout)


def _outcomes(lines: list[str]) -> Counter:
    return Counter(line.split("-> ", 1)[1].split(":")[0].split(" nv=")[0] for line in lines)


def test_mutants_load_or_are_refused_with_an_absmc_error(tmp_path):
    lines = fuzz(tmp_path, 0, 300, timeout=240)
    kinds = _outcomes(lines)
    # the mutants reach both ends: some still run, and the checks refuse many
    assert kinds["OK"] >= 30 and kinds["ERR RobotModelError"] >= 100, kinds


@pytest.mark.slow
def test_thousands_of_mutants(tmp_path):
    lines = fuzz(tmp_path, 300, 3000, timeout=1800)
    assert _outcomes(lines)["OK"] >= 300


def test_continuous_joint_on_an_unaligned_axis(tmp_path):
    import absmc

    text = PAPER_URDF.read_text().replace('name="joint2" type="revolute"',
                                          'name="joint2" type="continuous"')
    path = tmp_path / "continuous.urdf"
    path.write_text(text)
    robot = absmc.load_robot(path)  # axis 0 -1 0: JointModelRevoluteUnboundedUnaligned
    from absmc.compiled import bridge

    ctrl = absmc.NDOABSMC(robot)  # native only if its M, C, G matched the bindings'
    assert ctrl.path.name == "native" or not bridge.enabled()
    ctrl.reset(robot.q_home)
    tau = ctrl(robot.q_home, np.zeros(2), robot.q_home, np.zeros(2), np.zeros(2))
    assert np.all(np.isfinite(tau))


if __name__ == "__main__":
    run(int(sys.argv[1]), int(sys.argv[2]), Path(sys.argv[3]))
