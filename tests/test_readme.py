"""The README: its two set-up commands and the guides copied from docs/."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_readme_opens_with_the_two_setup_commands() -> None:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    block = text.split("```bash\n", 1)[1].split("```", 1)[0].strip().splitlines()
    assert len(block) == 2
    assert block[0].endswith("squeal-service quickstart")
    assert block[1].endswith("python -m pytest")
    assert block[1] in (ROOT / ".ci" / "run").read_text(encoding="utf-8")


def test_readme_guides_are_in_sync_with_docs() -> None:
    result = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "sync_readme.py"), "--check"], capture_output=True, text=True
    )
    assert result.returncode == 0, result.stderr
