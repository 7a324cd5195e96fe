"""The FMI 3.0 C-host example of docs/fmu.md, run verbatim (marker ``fmu``).

The page's script must be ``fmu.variables.c_host_script()`` (value references generated from the
variable table), and the whole bash block must run as written: compile the C importer, extract the
FMU, run the script with every status as expected.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from fmu.variables import c_host_script

pytestmark = pytest.mark.fmu

REPO = Path(__file__).resolve().parents[2]
PAGE = REPO / "docs" / "fmu.md"


def c_host_block() -> str:
    text = PAGE.read_text(encoding="utf-8")
    section = text[text.index("### Example: a C host") :]
    match = re.search(r"```bash\n(.*?)```", section, re.S)
    assert match is not None, "docs/fmu.md: no bash block under 'Example: a C host'"
    return match.group(1)


def test_the_page_shows_the_generated_script() -> None:
    block = c_host_block()
    script = block[block.index("<<'SCRIPT'\n") + len("<<'SCRIPT'\n") : block.index("\nSCRIPT\n") + 1]
    assert script == c_host_script(), "docs/fmu.md: paste fmu.variables.c_host_script() into the C-host example"


def test_the_c_host_example_runs_verbatim(fmu_paths: dict[int, Path], tmp_path: Path) -> None:
    for tool in ("gcc", "bash"):
        if shutil.which(tool) is None and not os.environ.get("CI"):
            pytest.skip(f"{tool} is not installed")
    (tmp_path / "tests").symlink_to(REPO / "tests")
    (tmp_path / "build" / "fmu").mkdir(parents=True)
    (tmp_path / "build" / "fmu" / fmu_paths[3].name).symlink_to(fmu_paths[3])
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"  # python3: this environment's
    out = subprocess.run(
        ["bash", "-euo", "pipefail", "-c", c_host_block()],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    lines = out.stdout.splitlines()
    assert lines[-1].startswith('{"done": true, "mismatches": 0}'), lines[-5:]
    assert sum('"call"' in line for line in lines) == len(c_host_script().splitlines())


def _python_example() -> tuple[str, str]:
    """The ramp example's Python block and the output the page says it prints."""
    text = PAGE.read_text(encoding="utf-8")
    section = text[text.index("## Example: the squeal's onset and level") :]
    code = re.search(r"```python\n(.*?)```", section, re.S)
    shown = re.search(r"```text\n(.*?)```", section, re.S)
    assert code is not None and shown is not None, "docs/fmu.md: the ramp example needs its python and text blocks"
    return code.group(1), shown.group(1)


def test_the_friction_ramp_example_runs_verbatim_and_prints_what_the_page_says(
    fmu_paths: dict[int, Path], tmp_path: Path
) -> None:
    code, shown = _python_example()
    (tmp_path / "build" / "fmu").mkdir(parents=True)
    (tmp_path / "build" / "fmu" / fmu_paths[2].name).symlink_to(fmu_paths[2])
    (tmp_path / "example.py").write_text(code, encoding="utf-8")
    run = subprocess.run([sys.executable, "example.py"], cwd=tmp_path, capture_output=True, text=True, check=False)
    assert run.returncode == 0, run.stderr
    assert run.stdout == shown
