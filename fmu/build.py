"""Build the FMI 2.0 and FMI 3.0 co-simulation FMUs (``squeal fmu build --out DIR``).

Each FMU carries its slave script, the pythonfmu runtime, and copies of the packages
``squeal_model`` and ``fmu`` (without this build module) in its ``resources`` folder,
so an importer needs only a Python with numpy and scipy.
"""

from __future__ import annotations

import shutil
import sys
import tempfile
from pathlib import Path

import squeal_model
from squeal_model import SquealError

__all__ = ["FMI2_NAME", "FMI3_NAME", "FmuBuildError", "build_fmus"]

FMI2_NAME = "SquealPinOnDisc.fmu"
FMI3_NAME = "SquealPinOnDisc-fmi3.fmu"

_HERE = Path(__file__).resolve().parent
_RUNTIME_FILES = ("__init__.py", "_blas.py", "adapter.py", "variables.py", "py.typed")
_SLAVES = {2: "squeal_fmi2_slave.py", 3: "squeal_fmi3_slave.py"}


class FmuBuildError(SquealError, RuntimeError):
    """An FMU could not be built (missing builder, unwritable output folder, builder failure)."""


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
    return [fmi2, fmi3]
