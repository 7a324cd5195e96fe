"""The repository documents itself: model references and relative links resolve inside it."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "docs" / "model.md"

#: "spec section 4", "spec sections 3, 4", "spec sections 7 and 8", "Spec section 10".
SPEC_REFERENCE = re.compile(r"\bspec sections? (\d+(?:(?:, | and | or )\d+)*)", re.IGNORECASE)
#: Markdown links and images, ``[text](target)``; the target up to a space or ``)``.
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
FENCE = re.compile(r"^```.*?^```", re.S | re.M)


def _tracked(*suffixes: str) -> list[Path]:
    """Files of the repository (tracked or new, not ignored) ending with one of ``suffixes``."""
    out = subprocess.run(
        ["git", "ls-files", "--cached", "--others", "--exclude-standard"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    return sorted(ROOT / name for name in out.splitlines() if name.endswith(suffixes) and (ROOT / name).is_file())


def _slug(heading: str) -> str:
    """The anchor MkDocs (and GitHub) give a heading: lower case, punctuation dropped, spaces to ``-``."""
    text = re.sub(r"[`*_]", "", heading.strip().lower())
    text = re.sub(r"[^\w\- ]", "", text)
    return re.sub(r"\s", "-", text)


def _anchors(path: Path) -> set[str]:
    text = FENCE.sub("", path.read_text(encoding="utf-8"))
    return {_slug(m.group(1)) for m in re.finditer(r"^#{1,6}\s+(.+?)\s*#*$", text, re.M)}


def model_sections() -> set[int]:
    """Numbers of the numbered sections (``## N. Title``) of docs/model.md."""
    return {int(m.group(1)) for m in re.finditer(r"^## (\d+)\. ", MODEL.read_text(encoding="utf-8"), re.M)}


def test_model_page_numbers_sections_1_to_16() -> None:
    assert model_sections() == set(range(1, 17))


def test_every_spec_section_reference_resolves_in_docs_model() -> None:
    sections = model_sections()
    missing = []
    for path in _tracked(".py", ".md", ".yml", ".yaml", ".toml"):
        text = path.read_text(encoding="utf-8")
        for m in SPEC_REFERENCE.finditer(text):
            for number in map(int, re.findall(r"\d+", m.group(1))):
                if number not in sections:
                    line = text.count("\n", 0, m.start()) + 1
                    missing.append(f"{path.relative_to(ROOT)}:{line}: {m.group(0)!r}")
    assert not missing, "no such section in docs/model.md:\n" + "\n".join(missing)


def test_nothing_points_outside_the_repository() -> None:
    outside = [
        f"{path.relative_to(ROOT)}:{n}"
        for path in _tracked(".py", ".md", ".yml", ".yaml", ".toml")
        if path.name != Path(__file__).name
        for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1)
        if "../shared" in line or "/work/shared" in line
    ]
    assert not outside, "references to files outside the repository:\n" + "\n".join(outside)


def _relative_links() -> list[tuple[Path, str]]:
    pages = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
    links = []
    for page in pages:
        for m in LINK.finditer(FENCE.sub("", page.read_text(encoding="utf-8"))):
            target = m.group(1)
            if not re.match(r"[a-z][a-z0-9+.-]*:", target):  # http:, https:, mailto: ...
                links.append((page, target))
    return links


@pytest.mark.parametrize(
    ("page", "target"), _relative_links(), ids=lambda v: str(v.relative_to(ROOT)) if isinstance(v, Path) else v
)
def test_relative_link_resolves(page: Path, target: str) -> None:
    name, _, anchor = target.partition("#")
    path = (page.parent / name).resolve() if name else page
    assert path.exists(), f"{page.relative_to(ROOT)} links to {target!r}: no file {path}"
    assert path.is_relative_to(ROOT), f"{page.relative_to(ROOT)} links outside the repository: {target!r}"
    if page.is_relative_to(ROOT / "docs"):
        # the site holds docs/ only: a link out of it breaks there (and fails `mkdocs build --strict`)
        assert path.is_relative_to(ROOT / "docs"), (
            f"{page.relative_to(ROOT)} links to {target!r} outside docs/; name the file in `code` instead of linking it"
        )
    if anchor and path.suffix == ".md":
        assert anchor in _anchors(path), f"{page.relative_to(ROOT)} links to {target!r}: no heading with that anchor"


def test_link_checker_sees_the_links() -> None:
    # the guard against a LINK pattern that silently matches nothing
    assert any(target.startswith("model-notes.md#") for _, target in _relative_links())


def _pyproject_markers() -> set[str]:
    import tomllib

    markers = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["tool"]["pytest"]["ini_options"]
    return {entry.split(":", 1)[0].strip() for entry in markers["markers"]}


def test_development_page_names_every_pytest_marker() -> None:
    # docs/index.md once listed slow, fmu, service, docker and left out faults and browser
    text = (ROOT / "docs" / "index.md").read_text(encoding="utf-8")
    line = next(line for line in text.split("\n- ") if line.startswith("Markers"))
    named = set(re.findall(r"`([a-z]+)`", line.split(":", 1)[1].split("Deselect")[0]))
    assert named == _pyproject_markers()


def test_development_page_names_every_debian_package_ci_installs() -> None:
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    packages = {
        name
        for m in re.finditer(r"apt-get install -y -qq ([^>|;&]+)", ci)
        for name in m.group(1).split()
        if not name.startswith("-")
    }
    assert packages >= {"postgresql", "chromium"}, packages  # the pattern sees the installs
    text = (ROOT / "docs" / "index.md").read_text(encoding="utf-8")
    missing = sorted(p for p in packages if f"`{p}`" not in text)
    assert not missing, f"docs/index.md does not say that .ci/run installs {missing}"
