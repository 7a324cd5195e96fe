"""Fixtures of the FMU tests: the two FMUs, built once per session, and a small FMI driver."""

from __future__ import annotations

import contextlib
import os
import shutil
from collections.abc import Iterator
from ctypes import byref
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.fmi2 import calloc as fmi2_calloc
from fmpy.fmi2 import free as fmi2_free
from fmpy.fmi3 import FMU3Slave
from fmpy.logging import addLoggerProxy

from fmu.build import build_fmus

from .c_harness import HarnessError, compile_harness


@pytest.fixture(scope="session", autouse=True)
def kernel_cache_home(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """One per-user cache folder for the session (the slaves' copy of the core and numba's cache in it).

    Fresh interpreters that load an FMU (C importer, fmpy in a child) compile the kernel once per
    session instead of once per FMU version, and the tests write nothing into the home folder.
    """
    home = tmp_path_factory.mktemp("xdg_cache")
    before = os.environ.get("XDG_CACHE_HOME")
    os.environ["XDG_CACHE_HOME"] = str(home)
    yield home
    if before is None:
        os.environ.pop("XDG_CACHE_HOME", None)
    else:
        os.environ["XDG_CACHE_HOME"] = before


@pytest.fixture(scope="session")
def fmu_paths(tmp_path_factory: pytest.TempPathFactory) -> dict[int, Path]:
    """``{2: FMI 2.0 FMU, 3: FMI 3.0 FMU}``, built by ``build_fmus`` into a temporary folder."""
    fmi2, fmi3 = build_fmus(tmp_path_factory.mktemp("fmus"))
    return {2: fmi2, 3: fmi3}


@pytest.fixture(scope="session")
def native_dirs(tmp_path_factory: pytest.TempPathFactory) -> dict[int, Path]:
    """``{2: native FMI 2.0 FMU, 3: FMI 3.0}``, extracted, from ``build_native_fmus`` (Linux, with mingw Windows)."""
    from fmu.native.build import build_native_fmus, linux_compiler

    from .native_support import missing

    if missing(linux_compiler() is None):
        pytest.skip("no C compiler (gcc/cc) to build the native FMUs")
    out = tmp_path_factory.mktemp("native_dirs")
    paths = build_native_fmus(out)
    return {v: Path(extract(str(p), str(out / f"x{v}"))) for v, p in zip((2, 3), paths, strict=True)}


@pytest.fixture(scope="session")
def c_harness(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The C importer of ``tests/fmu/c_harness`` compiled with gcc (required in CI)."""
    try:
        return compile_harness(tmp_path_factory.mktemp("c_harness"))
    except HarnessError as exc:
        if os.environ.get("CI"):
            raise
        pytest.skip(f"no C harness: {exc}")


@pytest.fixture(scope="session")
def unzipped(fmu_paths: dict[int, Path], tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[int, Path]]:
    """The FMUs extracted once (each instance may share an extracted folder)."""
    dirs = {v: Path(extract(str(p), str(tmp_path_factory.mktemp(f"unzip{v}")))) for v, p in fmu_paths.items()}
    yield dirs
    for d in dirs.values():
        shutil.rmtree(d, ignore_errors=True)


@dataclass
class Driver:
    """One FMU instance driven through fmpy's low-level API, FMI 2.0 or 3.0 alike."""

    version: int
    unzipdir: Path
    name: str = "instance"
    messages: list[tuple[int, str]] = field(default_factory=list)
    guid: str | None = None  # the GUID / instantiation token to pass (default: the model description's)

    def __post_init__(self) -> None:
        md = read_model_description(str(self.unzipdir))
        self.variables = {v.name: v for v in md.modelVariables}
        common = {"unzipDirectory": str(self.unzipdir), "modelIdentifier": md.coSimulation.modelIdentifier}
        guid = md.guid if self.guid is None else self.guid
        if self.version == 2:
            self.fmu: Any = FMU2Slave(guid=guid, instanceName=self.name, **common)
            callbacks = fmi2CallbackFunctions()
            callbacks.logger = fmi2CallbackLoggerTYPE(self._log2)
            callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmi2_calloc)
            callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(fmi2_free)
            addLoggerProxy(byref(callbacks))
            self._callbacks = callbacks
            self.fmu.instantiate(callbacks=callbacks, loggingOn=True)
        else:
            self.fmu = FMU3Slave(guid=guid, instanceName=self.name, **common)
            self.fmu.instantiate(loggingOn=True, logMessage=self._log3)

    def _log2(self, env: Any, instance: Any, status: int, category: Any, message: bytes) -> None:
        self.messages.append((int(status), message.decode("utf-8", "replace")))

    def _log3(self, env: Any, status: int, category: Any, message: bytes) -> None:
        self.messages.append((int(status), message.decode("utf-8", "replace")))

    def log_text(self) -> str:
        return "\n".join(m for _, m in self.messages)

    # -- values -----------------------------------------------------------------------
    def set(self, name: str, value: Any) -> None:
        v = self.variables[name]
        vr = [v.valueReference]
        if isinstance(value, str):
            self.fmu.setString(vr, [value])
        elif v.type in ("Real", "Float64"):
            values = list(value) if hasattr(value, "__len__") else [value]
            (self.fmu.setReal if self.version == 2 else self.fmu.setFloat64)(vr, values)
        elif v.type == "Boolean":
            self.fmu.setBoolean(vr, [value])
        elif v.type == "UInt64":
            self.fmu.setUInt64(vr, [value])
        elif self.version == 2:
            self.fmu.setInteger(vr, [value])
        else:
            self.fmu.setInt32(vr, [value])

    def get(self, name: str, n: int | None = None) -> Any:
        v = self.variables[name]
        vr = [v.valueReference]
        if v.type == "Boolean":
            return bool(self.fmu.getBoolean(vr)[0])
        if v.type == "String":
            return self.fmu.getString(vr)[0]
        if v.type == "UInt64":
            return int(self.fmu.getUInt64(vr)[0])
        if v.type in ("Integer", "Int32"):
            return int((self.fmu.getInteger if self.version == 2 else self.fmu.getInt32)(vr)[0])
        if self.version == 2:
            return float(self.fmu.getReal(vr)[0])
        values = self.fmu.getFloat64(vr, nValues=n or 1)
        return list(values) if n else float(values[0])

    # -- life cycle ---------------------------------------------------------------------
    def setup(self, **values: Any) -> None:
        """Set values in the instantiated state and enter initialisation mode."""
        if self.version == 2:
            self.fmu.setupExperiment(startTime=0.0)
        for name, value in values.items():
            self.set(name, value)
        self.fmu.enterInitializationMode()

    def start(self, **values: Any) -> None:
        self.setup(**values)
        self.fmu.exitInitializationMode()

    def step(self, t: float, dt: float) -> None:
        self.fmu.doStep(t, dt)

    def initialisation_error(self) -> str:
        """Leave initialisation mode, which must fail with an Error status; the log so far (its message)."""
        with pytest.raises(FMICallException) as info:
            self.fmu.exitInitializationMode()
        assert info.value.status == 3  # fmi2Error / fmi3Error
        return self.log_text()

    def close(self) -> None:
        # after fmiFatal the FMI standard allows no call but freeInstance (pythonfmu crashes on terminate)
        if not any(status == 4 for status, _ in self.messages):
            with contextlib.suppress(FMICallException):
                self.fmu.terminate()
        self.fmu.freeInstance()


@pytest.fixture(params=[2, 3], ids=["fmi2", "fmi3"])
def version(request: pytest.FixtureRequest) -> int:
    return int(request.param)


@pytest.fixture
def driver(version: int, unzipped: dict[int, Path]) -> Iterator[Driver]:
    """A fresh instance of the FMU of ``version``."""
    d = Driver(version, unzipped[version])
    yield d
    d.close()
