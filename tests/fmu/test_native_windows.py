"""The native FMUs' Windows DLLs (mingw-w64 cross build): exports checked with objdump (marker ``fmu``)."""

from __future__ import annotations

import re
import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest

from fmu.native.build import MODEL_IDENTIFIER, build_native_fmus, fmi_headers_dir, linux_compiler, windows_compiler

pytestmark = [
    pytest.mark.fmu,
    pytest.mark.skipif(
        linux_compiler() is None or windows_compiler() is None or shutil.which("objdump") is None,
        reason="needs gcc, Debian's gcc-mingw-w64-x86-64 and objdump (.ci/run installs them)",
    ),
]

PLATFORM = {2: "win64", 3: "x86_64-windows"}
#: FMI 2.0 model-exchange functions, which a co-simulation-only FMU does not provide
FMI2_MODEL_EXCHANGE = {
    "fmi2EnterEventMode",
    "fmi2NewDiscreteStates",
    "fmi2EnterContinuousTimeMode",
    "fmi2CompletedIntegratorStep",
    "fmi2SetTime",
    "fmi2SetContinuousStates",
    "fmi2GetDerivatives",
    "fmi2GetEventIndicators",
    "fmi2GetContinuousStates",
    "fmi2GetNominalsOfContinuousStates",
}


@pytest.fixture(scope="module")
def dlls(tmp_path_factory: pytest.TempPathFactory) -> dict[int, Path]:
    out = tmp_path_factory.mktemp("native_win")
    paths = build_native_fmus(out)
    dlls = {}
    for version, path in zip((2, 3), paths, strict=True):
        member = f"binaries/{PLATFORM[version]}/{MODEL_IDENTIFIER}.dll"
        with zipfile.ZipFile(path) as zf:
            assert member in zf.namelist()
            zf.extract(member, out / f"v{version}")
        dlls[version] = out / f"v{version}" / member
    return dlls


def _declared_functions(version: int) -> set[str]:
    """Every function the FMI standard header declares for a co-simulation FMU (FMI 3.0: all of them)."""
    text = (fmi_headers_dir(version) / f"fmi{version}Functions.h").read_text()
    declared = set(re.findall(rf"FMI{version}_Export\s+fmi{version}\w+TYPE\s+(fmi{version}\w+);", text))
    return declared - FMI2_MODEL_EXCHANGE if version == 2 else declared


@pytest.mark.parametrize("version", [2, 3])
def test_dll_exports_every_fmi_function_and_imports_only_the_c_runtime(dlls: dict[int, Path], version: int) -> None:
    dump = subprocess.run(["objdump", "-p", str(dlls[version])], capture_output=True, text=True, check=True).stdout
    exports = set(re.findall(rf"\]\s+(fmi{version}\w+)", dump))
    declared = _declared_functions(version)
    assert len(declared) > 30
    assert declared <= exports, sorted(declared - exports)
    imports = {name.lower() for name in re.findall(r"DLL Name: (\S+)", dump)}
    assert imports <= {"kernel32.dll", "msvcrt.dll"}, imports
    assert not any("python" in name for name in imports)
