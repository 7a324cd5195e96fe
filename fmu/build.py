"""Build the FMI 2.0 and FMI 3.0 co-simulation FMUs (``squeal fmu build --out DIR``).

Each FMU carries its slave script, the pythonfmu runtime, and copies of the packages
``squeal_model`` and ``fmu`` (without the build modules) in its ``resources`` folder,
so an importer needs only a Python with numpy and scipy.

After pythonfmu/pythonfmu3 have written an FMU, the build

- replaces the Linux wrapper binary by one compiled from the packages' own sources with the
  changes of :mod:`fmu.wrapper` (stock binary and a :class:`FmuWrapperWarning` when that is not
  possible), and records which one is inside in ``resources/squeal_wrapper.txt`` (the slaves
  raise errors as FMI statuses only with squeal's wrapper);
- completes the model description from :mod:`fmu.variables`: ``unit`` and ``min``/``max`` on
  the variables, ``UnitDefinitions``, ``DefaultExperiment``, output ``dependencies=""`` (the
  outputs change only in ``doStep``: no direct feed-through), and in FMI 3.0
  ``canHandleVariableCommunicationStepSize="true"`` (pythonfmu3 writes ``false``).
"""

from __future__ import annotations

import os
import shutil
import sys
import tempfile
import warnings
import zipfile
from datetime import UTC, datetime
from pathlib import Path
from xml.etree import ElementTree

import squeal_model
from squeal_model import SquealError

from .slave_support import STOCK_WINDOWS_REASON, TOKEN_FILE, VERSION_FILE, WRAPPER_MARKER, model_version

__all__ = [
    "FMI2_NAME",
    "FMI3_NAME",
    "WRAPPER_MARKER",
    "FmuBuildError",
    "FmuWrapperWarning",
    "build_all_fmus",
    "build_fmus",
]

FMI2_NAME = "SquealPinOnDisc.fmu"
FMI3_NAME = "SquealPinOnDisc-fmi3.fmu"

_HERE = Path(__file__).resolve().parent
_RUNTIME_FILES = ("__init__.py", "_blas.py", "adapter.py", "slave_support.py", "variables.py", "py.typed")
_SLAVES = {2: "squeal_fmi2_slave.py", 3: "squeal_fmi3_slave.py"}
_PLATFORM = {2: "linux64", 3: "x86_64-linux"}


class FmuBuildError(SquealError, RuntimeError):
    """An FMU could not be built (missing builder, unwritable output folder, builder failure)."""


class FmuWrapperWarning(UserWarning):
    """The FMU keeps pythonfmu's stock wrapper binary (see :mod:`fmu.wrapper` for what that means)."""


def generation_date_and_time() -> str:
    """The model descriptions' ``generationDateAndTime``: now (UTC), or ``SOURCE_DATE_EPOCH`` when set."""
    epoch = os.environ.get("SOURCE_DATE_EPOCH")
    moment = datetime.fromtimestamp(int(epoch), UTC) if epoch else datetime.now(UTC)
    return moment.replace(microsecond=0).strftime("%Y-%m-%dT%H:%M:%SZ")


def wrapper_marker(rebuilt: bool, reason: str) -> str:
    """``resources/squeal_wrapper.txt``: per platform, ``squeal`` or ``stock: <reason>`` (see ``has_squeal_wrapper``).

    Only the Linux binary is ever rebuilt; the Windows DLL is always pythonfmu's stock one.
    """
    linux = "squeal" if rebuilt else f"stock: {reason}"
    return f"linux: {linux}\nwindows: stock: {STOCK_WINDOWS_REASON}\n"


def _limit(value: float) -> str:
    return str(int(value)) if float(value).is_integer() else repr(float(value))


def _complete_model_description(xml: bytes, version: int) -> bytes:
    """Units, limits, unit definitions, default experiment and output dependencies (see the module docstring)."""
    from .variables import DEFAULT_EXPERIMENT, FMI3_ARRAYS, UNIT_DEFINITIONS, VARIABLES

    specs = {v.name: v for v in (*VARIABLES, *(FMI3_ARRAYS if version == 3 else ()))}
    root = ElementTree.fromstring(xml)
    builder = root.attrib.get("generationTool", "PythonFMU")
    root.set("generationTool", f"squeal {model_version()} ({builder})")
    root.set("generationDateAndTime", generation_date_and_time())
    for old in (*root.findall("UnitDefinitions"), *root.findall("DefaultExperiment")):
        root.remove(old)
    used: set[str] = set()
    if version == 2:
        elements = [(sv.attrib["name"], next(iter(sv))) for sv in root.iter("ScalarVariable")]
    else:
        elements = [(e.attrib["name"], e) for e in root.find("ModelVariables") or []]
    for name, element in elements:
        spec = specs.get(name)
        unit = "s" if name == "time" else (spec.unit if spec is not None else "")
        if unit and element.tag in ("Real", "Float64"):
            element.set("unit", unit)
            used.add(unit)
        if spec is not None and spec.minimum is not None:
            element.set("min", _limit(spec.minimum))
        if spec is not None and spec.maximum is not None:
            element.set("max", _limit(spec.maximum))
    units = ElementTree.Element("UnitDefinitions")
    for unit in sorted(used):
        ElementTree.SubElement(
            ElementTree.SubElement(units, "Unit", name=unit),
            "BaseUnit",
            {base: str(exponent) for base, exponent in UNIT_DEFINITIONS[unit].items()},
        )
    experiment = ElementTree.Element("DefaultExperiment", {k: repr(v) for k, v in DEFAULT_EXPERIMENT.items()})
    children = list(root)
    after_cs = next(i for i, c in enumerate(children) if c.tag == "CoSimulation") + 1
    root.insert(after_cs, units)
    children = list(root)
    before_vars = next(i for i, c in enumerate(children) if c.tag == "ModelVariables")
    root.insert(before_vars, experiment)
    structure = root.find("ModelStructure")
    assert structure is not None
    outputs = structure.find("Outputs") if version == 2 else structure
    for unknown in outputs.findall("Unknown" if version == 2 else "Output") if outputs is not None else []:
        unknown.set("dependencies", "")  # outputs change only in doStep: no direct feed-through
    if version == 3:
        cs = root.find("CoSimulation")
        assert cs is not None
        cs.set("canHandleVariableCommunicationStepSize", "true")  # pythonfmu3 writes "false"
        listed = {u.attrib["valueReference"] for u in structure.findall("InitialUnknown")}
        for element in root.find("ModelVariables") or []:  # FMI 3.0: calculated parameters are initial unknowns
            vr = element.attrib["valueReference"]
            if element.attrib.get("causality") == "calculatedParameter" and vr not in listed:
                structure.append(ElementTree.Element("InitialUnknown", valueReference=vr))
    ElementTree.indent(root, space="\t")
    body: bytes = ElementTree.tostring(root, encoding="utf-8")
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + body


def _finish(fmu: Path, version: int, work: Path) -> None:
    """Rewrite the FMU with squeal's wrapper (or the stock one and a warning) and the completed model description."""
    from .wrapper import build_wrapper

    wrapper = build_wrapper(version, work)
    if wrapper.library is None:
        warnings.warn(
            f"{fmu.name} keeps pythonfmu's stock wrapper ({wrapper.reason}): errors become fmiFatal and the process "
            "may crash at exit (see docs/fmu.md)",
            FmuWrapperWarning,
            stacklevel=3,
        )
    marker = wrapper_marker(wrapper.library is not None, wrapper.reason)
    rebuilt = work / f"rebuilt-{version}.fmu"
    with zipfile.ZipFile(fmu) as old, zipfile.ZipFile(rebuilt, "w", zipfile.ZIP_DEFLATED) as new:
        identifier = None
        token = ""
        for info in old.infolist():
            data = old.read(info)
            if info.filename == "modelDescription.xml":
                data = _complete_model_description(data, version)
                root = ElementTree.fromstring(data)
                token = root.attrib["guid" if version == 2 else "instantiationToken"]
            elif info.filename.startswith(f"binaries/{_PLATFORM[version]}/") and wrapper.library is not None:
                identifier = info.filename
                data = wrapper.library.read_bytes()
            new.writestr(info, data)
        new.writestr(f"resources/{WRAPPER_MARKER}", marker)
        new.writestr(f"resources/{TOKEN_FILE}", token + "\n")  # squeal's wrapper checks the importer's token
        new.writestr(f"resources/{VERSION_FILE}", model_version() + "\n")  # the importer's Python lacks the metadata
    if wrapper.library is not None and identifier is None:
        raise FmuBuildError(f"{fmu.name} has no binaries/{_PLATFORM[version]}/ library to replace")
    shutil.move(str(rebuilt), fmu)


def _stage_packages(root: Path) -> list[Path]:
    """Copy the packages that travel in the FMU below ``root``; return their folders."""
    core_src = Path(squeal_model.__file__).resolve().parent
    core = root / "squeal_model"
    shutil.copytree(core_src, core, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    runtime = root / "fmu"
    runtime.mkdir()
    for name in _RUNTIME_FILES:
        shutil.copy2(_HERE / name, runtime / name)
    return [core, runtime]


def _stage_script(root: Path, version: int) -> Path:
    folder = root / f"script{version}"
    folder.mkdir()
    script = folder / _SLAVES[version]
    shutil.copy2(_HERE / _SLAVES[version], script)
    return script


def _forget(script: Path) -> None:
    """Undo what the builders leave in the interpreter (the script's folder and module)."""
    while str(script.parent) in sys.path:
        sys.path.remove(str(script.parent))
    sys.modules.pop(script.stem, None)


def _build_fmi2(script: Path, packages: list[Path], dest: Path) -> Path:
    try:
        from pythonfmu import FmuBuilder
    except ImportError as exc:
        raise FmuBuildError(
            f"building the FMI 2.0 FMU needs pythonfmu ({exc}); install it with pip install 'squeal[fmu]'"
        ) from exc
    try:
        built = FmuBuilder.build_FMU(
            script,
            dest=dest,
            project_files=packages,
            canGetAndSetFMUstate=True,
            canSerializeFMUstate=True,
        )
    except SquealError:
        raise
    except Exception as exc:  # the builder raises assorted types for a broken slave or folder
        raise FmuBuildError(f"pythonfmu could not build {dest.name}: {type(exc).__name__}: {exc}") from exc
    finally:
        _forget(script)
    return Path(built)


def _build_fmi3(script: Path, packages: list[Path], dest: Path, work: Path) -> Path:
    try:
        from pythonfmu3 import FmuBuilder
    except ImportError as exc:
        raise FmuBuildError(
            f"building the FMI 3.0 FMU needs pythonfmu3 ({exc}); install it with pip install 'squeal[fmu]'"
        ) from exc
    out = work / "fmi3-out"
    try:
        built = FmuBuilder.build_FMU(
            script,
            dest=out,
            project_files=packages,
            canGetAndSetFMUState=True,
            canSerializeFMUState=True,
        )
    except SquealError:
        raise
    except Exception as exc:  # the builder raises assorted types for a broken slave or folder
        raise FmuBuildError(f"pythonfmu3 could not build {dest.name}: {type(exc).__name__}: {exc}") from exc
    finally:
        _forget(script)
    try:
        shutil.move(str(built), dest)
    except OSError as exc:
        raise FmuBuildError(f"cannot write {str(dest)!r}: {exc.strerror}") from exc
    return dest


def build_fmus(out_dir: Path) -> list[Path]:
    """Build ``out_dir/SquealPinOnDisc.fmu`` (FMI 2.0 CS) and ``out_dir/SquealPinOnDisc-fmi3.fmu`` (FMI 3.0 CS).

    Parameters
    ----------
    out_dir
        Output folder, created when missing.

    Returns
    -------
    list of pathlib.Path
        The two FMU files, FMI 2.0 first.

    Raises
    ------
    FmuBuildError
        The folder cannot be written, pythonfmu/pythonfmu3 is missing, or a builder fails.
    """
    out_dir = Path(out_dir)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise FmuBuildError(f"cannot create the output folder {str(out_dir)!r}: {exc.strerror}") from exc
    if not out_dir.is_dir():
        raise FmuBuildError(f"the output {str(out_dir)!r} is not a folder")
    with tempfile.TemporaryDirectory(prefix="squeal-fmu-") as tmp:
        work = Path(tmp)
        packages = _stage_packages(work / "packages")
        fmi2 = _build_fmi2(_stage_script(work, 2), packages, out_dir / FMI2_NAME)
        fmi3 = _build_fmi3(_stage_script(work, 3), packages, out_dir / FMI3_NAME, work)
        _finish(fmi2, 2, work)
        _finish(fmi3, 3, work)
    return [fmi2, fmi3]


def build_all_fmus(out_dir: Path) -> list[Path]:
    """``squeal fmu build``: the two pythonfmu FMUs of :func:`build_fmus`, then the two native (C) FMUs.

    The native ones are ``SquealPinOnDisc-native.fmu`` (FMI 2.0) and ``SquealPinOnDisc-native-fmi3.fmu``
    (FMI 3.0) of :func:`fmu.native.build.build_native_fmus`.

    Raises
    ------
    FmuBuildError
        As :func:`build_fmus`, or the native FMUs cannot be compiled (no C compiler, no FMI headers).
    """
    from .native.build import NativeBuildError, build_native_fmus

    paths = build_fmus(out_dir)
    try:
        return [*paths, *build_native_fmus(Path(out_dir))]
    except NativeBuildError as exc:
        raise FmuBuildError(str(exc)) from exc
