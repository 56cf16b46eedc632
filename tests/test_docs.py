"""The documentation site builds with no warning, and its API reference is complete.

``sphinx-build -W --keep-going -b html docs OUT`` (the docs extra: ``pip install -e
".[docs]"``): a broken cross-reference, a link to a missing page, a public name without a
docstring or not on an API page (docs/_ext/absmc_api.py) is a warning, so the build fails.
Nothing is fetched while building (no intersphinx).
"""

from __future__ import annotations

import html as html_module
import inspect
import re
import subprocess
import sys
import time
import zlib
from pathlib import Path

import pytest

pytest.importorskip("sphinx", reason="the docs extra is not installed: pip install -e '.[docs]'")
pytest.importorskip("furo", reason="the docs extra is not installed: pip install -e '.[docs]'")
pytest.importorskip("myst_parser",
                    reason="the docs extra is not installed: pip install -e '.[docs]'")

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
sys.path.insert(0, str(DOCS / "_ext"))
import absmc_api  # noqa: E402  (docs/_ext: the build's own check)

import absmc  # noqa: E402


def sphinx_build(source: Path, out: Path, *extra: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-b", "html",
                           "-q", *extra, str(source), str(out)],
                          capture_output=True, text=True, timeout=600)


def inventory_names(html: Path) -> set[str]:
    """The Python objects of the built site's objects.inv."""
    raw = (html / "objects.inv").read_bytes()
    body = zlib.decompress(raw.split(b"\n", 4)[4]).decode()
    return {line.split(" ", 2)[0] for line in body.splitlines()
            if " py:" in line}


# ------------------------------------------------------------------ fast: the check itself
def test_required_names_cover_every_public_name():
    required = set(absmc_api.required_names())
    assert {f"absmc.{name}" for name in absmc.__all__} <= required
    for module in ("absmc.plants", "absmc.trajectories", "absmc.loop", "absmc.viz"):
        names = absmc_api.public_names(module)
        assert names, f"{module} has no __all__: the API check could not cover it"
        top = {id(getattr(absmc, n)) for n in absmc.__all__}
        mod = __import__(module, fromlist=["_"])
        for name in names:
            assert (f"{module}.{name}" in required) or id(getattr(mod, name)) in top


@pytest.mark.parametrize("full", absmc_api.required_names())
def test_every_public_name_has_a_docstring(full):
    obj = absmc_api._resolve(full)
    assert obj is not None, f"{full} is in its module's __all__ but does not exist"
    if inspect.isclass(obj) or inspect.isroutine(obj) or inspect.ismodule(obj):
        doc = inspect.getdoc(obj)
        assert doc and doc.strip(), f"{full} has no docstring"
        if inspect.isclass(obj):
            assert obj.__doc__ is not None and obj.__doc__ is not type.__doc__, full


def test_bars_are_escaped_outside_code_and_math():
    lines = ["|q̇_i| above ``|x|`` and :math:`|z|`", ".. math::", "", "   |s|", "", "end |a|"]
    absmc_api.escape_bars(lines)
    assert lines == ["\\|q̇_i\\| above ``|x|`` and :math:`|z|`", ".. math::", "", "   |s|", "",
                     "end \\|a\\|"]


# ------------------------------------------------------------------ slow: the builds
@pytest.mark.slow
def test_the_site_builds_without_a_warning(tmp_path):
    start = time.perf_counter()
    done = sphinx_build(DOCS, tmp_path / "html", "-d", str(tmp_path / "doctrees"))
    seconds = time.perf_counter() - start
    assert done.returncode == 0, f"sphinx-build failed:\n{done.stderr[-8000:]}"
    assert not done.stderr.strip(), done.stderr[-8000:]
    assert seconds < 120, f"the site took {seconds:.0f} s to build (the issue's bound: 120 s)"
    html = tmp_path / "html"
    documented = inventory_names(html)
    missing = [n for n in absmc_api.required_names() if n not in documented]
    assert not missing, f"not in the API reference: {missing}"
    for script in sorted((ROOT / "examples").glob("*.py")):
        page = html / "gallery" / f"{script.stem}.html"
        assert page.is_file(), f"examples/{script.name} has no page (docs/gallery/)"
        text = html_module.unescape(re.sub(r"<[^>]+>", "", page.read_text()))
        assert "def main(" in text, f"{page.name} does not show the script"
    for page in ("index", "design", "changelog", "api/index"):
        assert (html / f"{page}.html").is_file(), page


@pytest.mark.slow
def test_a_broken_reference_or_an_undocumented_name_fails_the_build(tmp_path):
    source = tmp_path / "src"
    source.mkdir()
    (source / "conf.py").write_text(
        "import sys\n"
        f"sys.path.insert(0, {str(DOCS / '_ext')!r})\n"
        "extensions = ['sphinx.ext.autodoc', 'sphinx.ext.napoleon', 'absmc_api']\n"
        "nitpicky = True\n")
    (source / "index.rst").write_text(
        "Index\n=====\n\n.. autofunction:: absmc.simulate\n\n"
        "See :func:`absmc.no_such_function` and :doc:`no-such-page`.\n")
    done = sphinx_build(source, tmp_path / "html")
    assert done.returncode != 0
    assert "absmc.no_such_function" in done.stderr
    assert "no-such-page" in done.stderr
    assert "absmc.NDOABSMC (in its module's __all__) is on no API page" in done.stderr
    assert "absmc.simulate (in" not in done.stderr  # the one documented is not flagged
