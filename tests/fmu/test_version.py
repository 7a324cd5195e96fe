"""The FMUs carry the squeal version they were built from, also into an importer's Python without squeal's metadata."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from importlib.metadata import version
from pathlib import Path
from xml.etree import ElementTree

import pytest

from fmu.slave_support import VERSION_FILE, model_version

_SLAVES = {2: ("squeal_fmi2_slave", "SquealPinOnDisc"), 3: ("squeal_fmi3_slave", "SquealPinOnDisc")}

# The slave as the FMU's wrapper creates it, in a Python where squeal is not an installed distribution.
_IMPORTER = textwrap.dedent(
    """
    import importlib, importlib.metadata, json, sys
    real = importlib.metadata.version
    def version(name):
        if name == "squeal":
            raise importlib.metadata.PackageNotFoundError(name)  # as in an importer's Python
        return real(name)
    importlib.metadata.version = version
    sys.path.insert(0, {resources!r})
    slave = getattr(importlib.import_module({module!r}), {cls!r})(instance_name="i", resources={resources!r})
    print(json.dumps({{"version": slave.version}}))
    """
)


@pytest.mark.parametrize("v", [2, 3], ids=["fmi2", "fmi3"])
def test_the_fmu_reports_the_version_it_was_built_from(unzipped: dict[int, Path], v: int) -> None:
    expected = version("squeal")
    resources = unzipped[v] / "resources"
    assert (resources / VERSION_FILE).read_text(encoding="utf-8").strip() == expected
    assert ElementTree.parse(unzipped[v] / "modelDescription.xml").getroot().attrib["version"] == expected
    module, cls = _SLAVES[v]
    code = _IMPORTER.format(resources=str(resources), module=module, cls=cls)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=resources)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout.strip().splitlines()[-1]) == {"version": expected}


def test_model_version_reads_the_resources_first_then_the_metadata(tmp_path: Path) -> None:
    assert model_version(None) == version("squeal")
    assert model_version(str(tmp_path)) == version("squeal")  # no version file: the installed distribution
    (tmp_path / VERSION_FILE).write_text("1.2.3\n", encoding="utf-8")
    assert model_version(str(tmp_path)) == "1.2.3"
