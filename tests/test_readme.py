"""The README's set-up commands (the first installs only the service, CI runs the second) and the site nav."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _setup_commands() -> list[str]:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    return text.split("```bash\n", 1)[1].split("```", 1)[0].strip().splitlines()


def _extras(command: str) -> set[str]:
    m = re.search(r'pip install -q -e "\.\[([\w,-]+)\]"', command)
    assert m, f"no editable install of the project in {command!r}"
    return set(m.group(1).split(","))


def test_readme_opens_with_the_two_setup_commands() -> None:
    block = _setup_commands()
    assert len(block) == 2
    assert block[0].endswith("squeal-service quickstart")
    assert block[1].endswith("python -m pytest")


def test_ci_runs_exactly_the_readme_test_command() -> None:
    assert _setup_commands()[1] in (ROOT / ".ci" / "run").read_text(encoding="utf-8").splitlines()


def test_first_command_installs_the_service_not_the_test_stack() -> None:
    assert _extras(_setup_commands()[0]) == {"service"}
    assert _extras(_setup_commands()[1]) == {"test"}


def test_every_docs_page_is_in_the_site_nav() -> None:
    # `mkdocs build --strict` (CI) fails on a page left out of the nav; this says so without mkdocs
    nav = set(re.findall(r"^\s*- [^:\n]+: ([\w./-]+\.md)\s*$", (ROOT / "mkdocs.yml").read_text(encoding="utf-8"), re.M))
    pages = {str(p.relative_to(ROOT / "docs")) for p in (ROOT / "docs").rglob("*.md")}
    assert pages <= nav, f"add these pages to `nav` in mkdocs.yml (see docs/index.md): {sorted(pages - nav)}"
    assert nav <= pages, f"mkdocs.yml lists pages that do not exist: {sorted(nav - pages)}"


def _bash_blocks(path: Path) -> list[str]:
    return re.findall(r"```bash\n(.*?)```", path.read_text(encoding="utf-8"), re.S)


def test_readme_commands_run_in_the_virtual_environment_the_setup_made() -> None:
    # the set-up lines install into .venv; a later bare `squeal` or `pip` only works with it activated
    for block in _bash_blocks(ROOT / "README.md")[1:]:
        activated = False
        for line in block.splitlines():
            command = line.split("#", 1)[0].strip()
            if command.startswith("source .venv/bin/activate"):
                activated = True
            for tool in re.findall(r"(?:^|&&|\|)\s*([\w./-]+)", command):
                if tool.split("/")[-1] in {"squeal", "pip", "python", "squeal-service", "mkdocs"}:
                    assert activated or tool.startswith(".venv/bin/"), f"README runs {tool!r} outside .venv: {line!r}"


def test_readme_sets_every_shell_variable_it_uses() -> None:
    for block in _bash_blocks(ROOT / "README.md"):
        for name in re.findall(r"\$\{?(\w+)", block):
            assert re.search(rf"^\s*(export\s+)?{name}=", block, re.M), f"README uses ${name} without setting it"
