"""Copy the user guides of docs/ into README.md between their markers.

Run: .venv/bin/python scripts/sync_readme.py [--check]

README.md holds ``<!-- BEGIN docs/NAME.md -->`` ... ``<!-- END docs/NAME.md -->``
blocks; each is replaced by that file without its title, headings demoted so
that they nest under the README section. ``--check`` exits 1 when README.md is
out of date (a test runs it).
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BLOCK = re.compile(r"(<!-- BEGIN (docs/[\w.-]+\.md) -->\n)(.*?)(<!-- END \2 -->)", re.S)


def section(path: Path) -> str:
    """The guide without its first heading, with its headings one level deeper than ``##``."""
    lines = path.read_text(encoding="utf-8").splitlines()
    title = next(i for i, line in enumerate(lines) if line.startswith("#"))
    level = len(lines[title]) - len(lines[title].lstrip("#"))
    out, fenced = [], False
    for line in lines[title + 1 :]:
        if line.startswith("```"):
            fenced = not fenced
        if not fenced and line.startswith("#"):
            depth = len(line) - len(line.lstrip("#"))
            line = "#" * (depth - level + 2) + line[depth:]
        out.append(line)
    return "\n".join(out).strip("\n") + "\n"


def render(readme: str) -> str:
    """README text with every block refreshed."""
    return BLOCK.sub(lambda m: m.group(1) + section(ROOT / m.group(2)) + m.group(4), readme)


def main() -> int:
    """Refresh README.md, or with ``--check`` report whether it is stale."""
    path = ROOT / "README.md"
    old = path.read_text(encoding="utf-8")
    new = render(old)
    if "--check" in sys.argv[1:]:
        if new != old:
            print("README.md is out of date: run .venv/bin/python scripts/sync_readme.py", file=sys.stderr)
            return 1
        return 0
    path.write_text(new, encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
