"""absmc paper compiles later stages in a child process; the parent waits and loads them."""

import subprocess
import sys

SCRIPT = """
import sys
from absmc.compiled import pieces
from absmc.controllers.adaptive_backstepping import COMPILED
if sys.argv[1] == "fail":
    sys.executable = "/bin/false"  # the child dies at once: the parent must compile itself
stages = list(COMPILED.stages.values())
key = (stages[0].module, stages[0].raw)
pieces.compile_in_background(stages)
child = pieces._compiling[key]
pieces.compile_in_background(stages)  # a second call starts no second child
assert pieces._compiling[key] is child
address = stages[0].address
assert address != 0 and child.returncode == (1 if sys.argv[1] == "fail" else 0), child.returncode
assert key not in pieces._compiling
assert all(s.address != 0 for s in stages)
assert not pieces._compiling
pieces.compile_in_background(stages)  # compiled here: nothing to start
assert not pieces._compiling
print("ok")
"""


def _run(mode):
    return subprocess.run([sys.executable, "-c", SCRIPT, mode], capture_output=True, text=True,
                          timeout=300)


def test_native_law_waits_for_the_child_and_loads_its_kernel():
    res = _run("ok")
    assert res.returncode == 0 and res.stdout.strip() == "ok", res.stderr


def test_a_child_that_fails_leaves_the_compile_to_the_parent():
    res = _run("fail")
    assert res.returncode == 0 and res.stdout.strip() == "ok", res.stderr


def test_matplotlib_is_imported_in_a_thread_on_the_agg_backend():
    code = ("import sys; from absmc import figures; assert 'matplotlib' not in sys.modules; "
            "t = figures.import_in_background(); t.join(60); "
            "import matplotlib; print('matplotlib.pyplot' in sys.modules, "
            "matplotlib.get_backend().lower())")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0 and res.stdout.split() == ["True", "agg"], res.stderr
