import os
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DESIGN = ROOT / "docs" / "design.md"
HEADING = re.compile(r"^#+\s*(?:§\s*)?(\d+(?:\.\d+)?)[.)\s]")
# "docs/design.md §8.7" in code and docs; "{doc}`../design` §14.1" in the site's guide pages
CITATION = re.compile(r"(?:design\.md|\{doc\}`[./]*design`) §(\d+(?:\.\d+)?)")
FORBIDDEN = ("SPEC §", "SPEC.md")
MIN_PACKAGE_CITATIONS = 20
REQUIRED_SECTIONS = {str(n) for n in range(1, 11)} | {f"3.{n}" for n in range(1, 6)}
# Build products and caches under absmc/ that are not sources (numba caches, the extension).
SKIPPED_SUFFIXES = {".pyc", ".pyo", ".so", ".pyd", ".nbi", ".nbc", ".o"}


def design_sections(text: str) -> set[str]:
    sections = set()
    in_code = False
    for line in text.splitlines():
        if line.lstrip().startswith("```"):
            in_code = not in_code
            continue
        match = None if in_code else HEADING.match(line)
        if match:
            sections.add(match.group(1))
    return sections


def files_under(directory: Path) -> list[Path]:
    """Every file below ``directory``, through symlinked folders (absmc/robots is one)."""
    found, seen = [], set()
    for top, dirs, names in os.walk(directory, followlinks=True):
        real = os.path.realpath(top)
        if real in seen or "__pycache__" in Path(top).parts:
            dirs[:] = []
            continue
        seen.add(real)
        found += [Path(top) / name for name in names]
    return sorted(found)


def citing_files(root: Path) -> list[Path]:
    package = [f for f in files_under(root / "absmc") if f.suffix in (".py", ".cpp")]
    files = list(package)
    files += sorted((root / "scripts").glob("*.py"))
    files += sorted(f for f in (root / "docs").rglob("*.md") if "_build" not in f.parts)
    readme = root / "README.md"
    if readme.is_file():
        files.append(readme)
    return files


def citations(path: Path) -> list[tuple[int, str]]:
    found = []
    for lineno, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        found += [(lineno, m.group(1)) for m in CITATION.finditer(line)]
    return found


def source_texts(directory: Path):
    for path in files_under(directory):
        if path.suffix in SKIPPED_SUFFIXES:
            continue
        try:
            yield path, path.read_text(encoding="utf-8")
        except UnicodeDecodeError:  # a binary file
            continue


def test_design_has_the_numbered_sections():
    sections = design_sections(DESIGN.read_text(encoding="utf-8"))
    missing = sorted(REQUIRED_SECTIONS - sections, key=lambda s: [int(x) for x in s.split(".")])
    assert not missing, f"docs/design.md lacks the sections {', '.join(missing)}"


def test_every_design_citation_names_an_existing_section():
    sections = design_sections(DESIGN.read_text(encoding="utf-8"))
    broken = []
    for path in citing_files(ROOT):
        for lineno, section in citations(path):
            if section not in sections:
                broken.append(f"{path.relative_to(ROOT)}:{lineno}: design.md §{section}")
    assert not broken, "citations of sections docs/design.md does not have:\n" + "\n".join(
        broken)


def test_the_repository_does_not_cite_the_external_spec():
    offenders = []
    texts = list(source_texts(ROOT / "absmc"))
    readme = ROOT / "README.md"
    texts.append((readme, readme.read_text(encoding="utf-8")))
    for path, text in texts:
        for lineno, line in enumerate(text.splitlines(), start=1):
            for needle in FORBIDDEN:
                if needle in line:
                    offenders.append(f"{path.relative_to(ROOT)}:{lineno}: {needle!r}")
    assert not offenders, ("the repository must stand on its own; cite docs/design.md "
                           "instead:\n" + "\n".join(offenders))


def test_the_package_cites_the_design():
    package = [f for f in files_under(ROOT / "absmc") if f.suffix in (".py", ".cpp")]
    count = sum(len(citations(p)) for p in package)
    assert count >= MIN_PACKAGE_CITATIONS, (
        f"only {count} citations of docs/design.md under absmc/ "
        f"(expected at least {MIN_PACKAGE_CITATIONS})")
