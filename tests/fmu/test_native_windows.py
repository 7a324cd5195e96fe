"""The native FMUs' Windows DLLs (mingw-w64 cross build): exports (objdump) and a run under wine (marker ``fmu``)."""

from __future__ import annotations

import re
import shutil
import subprocess
import zipfile
from pathlib import Path
from xml.etree import ElementTree

import pytest

from fmu.native.build import MODEL_IDENTIFIER, build_native_fmus, fmi_headers_dir, linux_compiler, windows_compiler
from squeal_model import analyse, make_params

from .native_support import missing

pytestmark = [
    pytest.mark.fmu,
    pytest.mark.skipif(
        missing(linux_compiler() is None or windows_compiler() is None or shutil.which("objdump") is None),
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
            zf.extract("modelDescription.xml", out / f"v{version}")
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


def _windows_path(path: Path) -> str:
    """The path as wine's Z: drive (the Linux root) names it."""
    return "Z:" + str(path.resolve()).replace("/", "\\")


@pytest.fixture(scope="module")
def win_harness(tmp_path_factory: pytest.TempPathFactory) -> Path:
    cc = windows_compiler()
    assert cc is not None
    exe = tmp_path_factory.mktemp("win_harness") / "native_win_harness.exe"
    source = Path(__file__).resolve().parent / "native_win_harness.c"
    cmd = [cc, "-std=c99", "-O1", "-Wall", "-Wextra", "-Werror", f"-I{fmi_headers_dir(2)}", str(source), "-o", str(exe)]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    return exe


@pytest.mark.skipif(
    missing(shutil.which("wine") is None), reason="Debian's wine is not installed (.ci/run installs it)"
)
@pytest.mark.parametrize("version", [2, 3])
def test_dll_runs_in_a_windows_importer_under_wine(
    dlls: dict[int, Path], win_harness: Path, version: int, tmp_path_factory: pytest.TempPathFactory
) -> None:
    """LoadLibrary, instantiate, initialise, doStep and read the outputs in a Windows process (wine)."""
    root = dlls[version].parents[2]
    md = ElementTree.parse(_model_description(root, version)).getroot()
    refs = {
        e.attrib["name"]: e.attrib["valueReference"]
        for e in md.iter()
        if "name" in e.attrib and "valueReference" in e.attrib
    }
    token = md.attrib["guid" if version == 2 else "instantiationToken"]
    names = ["mode1_frequency_hz", "mode2_frequency_hz", "mode3_frequency_hz", "max_growth_rate_per_s"]
    names += ["normal_force_n", "contact_length_m", "max_pressure_pa", "disc_displacement_m"]
    args = [str(version), _windows_path(dlls[version]), token, refs["nx"], refs["nz"], refs["mu"], "0.3"]
    prefix = tmp_path_factory.getbasetemp() / "wineprefix"  # one prefix for both runs (its creation is slow)
    env = {"WINEPREFIX": str(prefix), "WINEDEBUG": "-all", "HOME": str(prefix.parent), "PATH": "/usr/bin:/bin"}
    out = subprocess.run(
        ["wine", str(win_harness), *args, *(refs[n] for n in names)],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
        check=False,
    )
    lines = out.stdout.splitlines()
    assert out.returncode == 0 and "done" in lines, out.stdout + out.stderr[-2000:]
    got = {int(line.split()[1]): float(line.split()[2]) for line in lines if line.startswith("value ")}
    analysis = analyse(make_params("paper", {"nx": 30, "nz": 20}), mu=0.3)
    want = {
        "mode1_frequency_hz": analysis.modes[0].frequency_hz,
        "mode2_frequency_hz": analysis.modes[1].frequency_hz,
        "mode3_frequency_hz": analysis.modes[2].frequency_hz,
        "max_growth_rate_per_s": max(m.growth_rate_per_s for m in analysis.modes),
        "normal_force_n": analysis.equilibrium.normal_force_n,
        "contact_length_m": analysis.equilibrium.contact_length_m,
        "max_pressure_pa": analysis.equilibrium.max_pressure_pa,
    }
    for name, value in want.items():
        assert abs(got[int(refs[name])] - value) <= 1e-9 * abs(value), name
    assert got[int(refs["disc_displacement_m"])] != 0.0
    assert any("friction coefficient must be finite" in line for line in lines if line.startswith("log "))


def _model_description(root: Path, version: int) -> Path:
    path = root / "modelDescription.xml"
    assert path.is_file(), f"FMI {version}.0 model description missing in {root}"
    return path
