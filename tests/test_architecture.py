"""The module map of docs/design.md §10 holds: imports run downward, the layout lives once,
no function is longer than 80 lines and no module longer than 800.

Every ``import absmc...`` in the package, at module level or inside a function (type-only
imports under ``if TYPE_CHECKING:`` excepted), goes to a module of the same or a lower
floor.
"""

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "absmc"

#: Floors of the package, bottom first: a module imports from its own floor or below.
FLOORS = [
    ("absmc.errors", "absmc.compiled", "absmc._native"),
    ("absmc.urdf", "absmc.joints", "absmc.robot", "absmc.gains", "absmc.references",
     "absmc.disturbances", "absmc.sensors", "absmc.safety", "absmc.trajectories"),
    ("absmc.observers", "absmc.forcing"),
    ("absmc.controllers", "absmc.plants"),
    ("absmc.simulate", "absmc.metrics", "absmc.loop"),
    ("absmc.figures", "absmc.output", "absmc.viz", "absmc.native", "absmc.gains_file",
     "absmc.cluster"),
    ("absmc.paper", "absmc.track", "absmc.montecarlo", "absmc.info", "absmc.feasibility",
     "absmc.tune", "absmc.bench"),
    ("absmc.cli", "absmc"),
]


def floor(module: str) -> int:
    best = None
    for level, prefixes in enumerate(FLOORS):
        for prefix in prefixes:
            if module == prefix or module.startswith(prefix + "."):
                if best is None or len(prefix) > best[1]:
                    best = (level, len(prefix))
    assert best is not None, f"{module} is on no floor of the module map"
    return best[0]


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def runtime_imports(path: Path):
    """(line, imported module) of every absmc import outside ``if TYPE_CHECKING:``."""
    tree = ast.parse(path.read_text())
    type_only = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            type_only.update(id(n) for n in ast.walk(node))
    for node in ast.walk(tree):
        if id(node) in type_only:
            continue
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module == "absmc":  # from absmc import x: x may be a submodule
                for alias in node.names:
                    yield node.lineno, f"absmc.{alias.name}"
            elif node.module.startswith("absmc."):
                yield node.lineno, node.module
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("absmc"):
                    yield node.lineno, alias.name


MODULES = sorted(p for p in PACKAGE.rglob("*.py"))


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(ROOT)))
def test_imports_run_downward(path):
    me = module_name(path)
    upward = [f"line {line}: {target}" for line, target in runtime_imports(path)
              if floor(target) > floor(me)]
    assert not upward, f"{me} (floor {floor(me)}) imports from above: {upward}"


def test_the_floor_check_can_fail():
    assert floor("absmc.compiled.kernels") < floor("absmc.controllers.base")
    assert floor("absmc.cli") > floor("absmc.simulate")


def test_the_compiled_core_imports_no_layer_above_it():
    for path in (PACKAGE / "compiled").glob("*.py"):
        for line, target in runtime_imports(path):
            assert target.startswith(("absmc.compiled", "absmc.errors", "absmc._native")), (
                f"{path.name}:{line} imports {target}")


#: Each layout's constants, by the one module that assigns them: the frame's, the safety
#: layer's and each observer's (each law's are in its own file, ``ROWS``, ``MATS``, ``SIZE``).
LAYOUTS = {"absmc/compiled/layout.py": ("F_ROWS", "F_MATS", "FS_SIZE", "TAU_NEW", "FS_DT"),
           "absmc/safety/state.py": ("SV_ROWS", "SS_SIZE", "SV_LAST"),
           "absmc/observers/ndo.py": ("O_ROWS", "OM_MATS", "OS_SIZE", "O_DHAT"),
           "absmc/observers/momentum.py": ("MO_ROWS", "MS_SIZE", "MO_DHAT")}


@pytest.mark.parametrize("owner", sorted(LAYOUTS))
def test_each_buffer_layout_is_defined_once(owner):
    """Only its owner assigns a layout's constants; the C++ step knows none of them."""
    names = LAYOUTS[owner]
    assign = re.compile(r"^\s*(?:[A-Z_0-9]+\s*,\s*)*({})\b[^=\n]*=(?!=)".format(
        "|".join(names)), re.M)
    owners = [str(p.relative_to(ROOT)) for p in MODULES if assign.search(p.read_text())]
    assert owners == [owner]
    cpp = (PACKAGE / "_native.cpp").read_text()
    assert not [name for name in names if name in cpp]


def test_every_law_declares_its_own_layout():
    """A law's file holds its rows, matrices and scalars and its compiled form."""
    for path in (PACKAGE / "controllers").glob("*.py"):
        text = path.read_text()
        if "CompiledLaw(" in text:
            assert re.search(r"^ROWS\b|^ROWS, MATS, SIZE =", text, re.M), path.name


#: The longest function (from its ``def`` to its end) and module in absmc/, in lines.
MAX_FUNCTION_LINES = 80
MAX_MODULE_LINES = 800
#: Over the limits on purpose (none today): the test fails on any other offender and on an
#: entry here that fits again (then delete the entry).
KNOWN_EXCEPTIONS: set[str] = set()


def oversized(name: str, text: str) -> dict[str, int]:
    """Lines of module ``name`` and of each function in it (``name::Class.f``) over the limits."""
    found = {}
    if len(text.splitlines()) > MAX_MODULE_LINES:
        found[name] = len(text.splitlines())

    def visit(node, prefix):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                qualname = f"{prefix}{child.name}"
                length = child.end_lineno - child.lineno + 1
                if not isinstance(child, ast.ClassDef) and length > MAX_FUNCTION_LINES:
                    found[f"{name}::{qualname}"] = length
                visit(child, f"{qualname}.")
            else:
                visit(child, prefix)

    visit(ast.parse(text), "")
    return found


def package_oversized() -> dict[str, int]:
    found = {}
    for path in MODULES:
        found.update(oversized(path.relative_to(ROOT).as_posix(), path.read_text()))
    return found


def test_no_function_or_module_is_too_long():
    new = {k: v for k, v in package_oversized().items() if k not in KNOWN_EXCEPTIONS}
    assert not new, (f"over {MAX_FUNCTION_LINES} lines a function or {MAX_MODULE_LINES} a "
                     f"module: {new}")


def test_every_known_exception_is_still_over():
    fixed = KNOWN_EXCEPTIONS - package_oversized().keys()
    assert not fixed, f"within the limits now: delete {sorted(fixed)} from KNOWN_EXCEPTIONS"


def test_the_length_check_can_fail():
    def function(name, lines, indent=""):
        body = "".join(f"{indent}    x = {k}\n" for k in range(lines - 1))
        return f"{indent}def {name}():\n{body}"

    assert oversized("m.py", function("f", MAX_FUNCTION_LINES)) == {}
    over = MAX_FUNCTION_LINES + 1
    source = function("g", over) + "class A:\n" + function("h", over, indent="    ")
    assert oversized("m.py", source) == {"m.py::g": over, "m.py::A.h": over}
    assert oversized("m.py", "x = 1\n" * (MAX_MODULE_LINES + 1)) == {"m.py": MAX_MODULE_LINES + 1}
