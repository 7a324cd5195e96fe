"""Drive an FMU from C: compile ``fmi_harness.c`` with gcc and run FMI call scripts through it.

The harness (see the comment at the top of ``fmi_harness.c``) dlopens an extracted FMU's binary,
runs one FMI call per script line, checks every returned status against the expected one and
prints one JSON object per call and per log message. This module compiles it, finds the FMU's
binary, token and value references, and parses the output::

    harness = compile_harness(tmp_path)
    fmu = ExtractedFmu(unzipdir)
    result = run_harness(harness, fmu, ["instantiate", "enter_init", "exit_init",
                                        f"get_real {fmu.vr('mu')}", "free"])
    assert result.ok and result.calls[-2].values == [0.3]

The pythonfmu FMUs embed CPython without linking it, so :func:`run_harness` preloads the shared
library of the Python running the tests (``python_preload``) and points the embedded interpreter
at this environment's ``site-packages``; a native FMU needs ``preload=None``.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from xml.etree import ElementTree

__all__ = [
    "Call",
    "ExtractedFmu",
    "HarnessError",
    "HarnessResult",
    "compile_harness",
    "compile_windows_harness",
    "embedded_python_env",
    "python_preload",
    "run_harness",
    "windows_path",
]

SOURCE = Path(__file__).resolve().parent / "fmi_harness.c"


class HarnessError(RuntimeError):
    """The harness could not be compiled or printed something that is not its JSON protocol."""


def _fmi_headers() -> Path:
    """The folder of the FMI 2.0 and 3.0 headers (``fmi2FunctionTypes.h``, ``fmi3FunctionTypes.h``) fmpy ships."""
    import fmpy

    folder = Path(fmpy.__file__).resolve().parent / "c-code"
    if not (folder / "fmi2FunctionTypes.h").is_file() or not (folder / "fmi3FunctionTypes.h").is_file():
        raise HarnessError(f"fmpy at {folder.parent} ships no FMI 2.0/3.0 headers in c-code/")
    return folder


def compile_harness(out_dir: Path, compiler: str = "gcc") -> Path:
    """Compile ``fmi_harness.c`` into ``out_dir/fmi_harness``; return the executable.

    Raises
    ------
    HarnessError
        No compiler, or the source does not compile (the compiler's output is in the message).
    """
    cc = shutil.which(compiler)
    if cc is None:
        raise HarnessError(f"{compiler} not found on PATH (Debian: apt-get install gcc)")
    exe = Path(out_dir) / "fmi_harness"
    cmd = [cc, "-std=c11", "-O1", "-g", "-Wall", "-Wextra", "-Werror", f"-I{_fmi_headers()}", str(SOURCE)]
    out = subprocess.run([*cmd, "-o", str(exe), "-ldl", "-lm"], capture_output=True, text=True)
    if out.returncode != 0:
        raise HarnessError(f"compiling {SOURCE.name} failed:\n{out.stderr}")
    return exe


def compile_windows_harness(out_dir: Path, compiler: str = "x86_64-w64-mingw32-gcc") -> Path:
    """Cross-compile ``fmi_harness.c`` with mingw-w64 into ``out_dir/fmi_harness.exe`` (run it under wine).

    Raises
    ------
    HarnessError
        No cross compiler, or the source does not compile.
    """
    cc = shutil.which(compiler)
    if cc is None:
        raise HarnessError(f"{compiler} not found on PATH (Debian: apt-get install gcc-mingw-w64-x86-64)")
    exe = Path(out_dir) / "fmi_harness.exe"
    cmd = [cc, "-std=c11", "-O1", "-Wall", "-Wextra", "-Werror", "-D__USE_MINGW_ANSI_STDIO=1"]
    out = subprocess.run([*cmd, f"-I{_fmi_headers()}", str(SOURCE), "-o", str(exe)], capture_output=True, text=True)
    if out.returncode != 0:
        raise HarnessError(f"cross-compiling {SOURCE.name} failed:\n{out.stderr}")
    return exe


def windows_path(path: Path) -> str:
    """The path as wine's Z: drive (the Linux root) names it."""
    return "Z:" + str(Path(path).resolve()).replace("/", "\\")


@dataclass(frozen=True)
class ExtractedFmu:
    """An extracted FMU: its FMI version, binary, resource location, token and value references.

    ``windows`` selects the ``.dll`` of ``binaries/win64`` (``x86_64-windows``), named as wine sees it.
    """

    unzipdir: Path
    windows: bool = False

    @property
    def _root(self) -> ElementTree.Element:
        return ElementTree.parse(self.unzipdir / "modelDescription.xml").getroot()

    @property
    def version(self) -> int:
        return int(self._root.attrib["fmiVersion"].split(".")[0])

    @property
    def token(self) -> str:
        root = self._root
        return root.attrib["guid"] if self.version == 2 else root.attrib["instantiationToken"]

    @property
    def binary(self) -> Path:
        cs = self._root.find("CoSimulation")
        if cs is None:
            raise HarnessError(f"{self.unzipdir} is not a co-simulation FMU")
        if self.windows:
            platform = "win64" if self.version == 2 else "x86_64-windows"
            return self.unzipdir / "binaries" / platform / f"{cs.attrib['modelIdentifier']}.dll"
        platform = "linux64" if self.version == 2 else "x86_64-linux"
        return self.unzipdir / "binaries" / platform / f"{cs.attrib['modelIdentifier']}.so"

    @property
    def resources(self) -> str:
        folder = self.unzipdir.resolve() / "resources"
        return folder.as_uri() if self.version == 2 else f"{folder}/"

    def vr(self, name: str) -> int:
        """Value reference of the variable ``name``."""
        for element in self._root.iter():
            if element.attrib.get("name") == name and "valueReference" in element.attrib:
                return int(element.attrib["valueReference"])
        raise KeyError(name)


@dataclass
class Call:
    """One FMI call of a script: command, script line, returned and expected status, values read."""

    call: str
    line: int
    status: str
    expected: str
    ok: bool
    values: list[Any] = field(default_factory=list)


@dataclass
class HarnessResult:
    """What one harness run printed."""

    returncode: int
    calls: list[Call]
    logs: list[dict[str, str]]
    done: bool
    stderr: str
    error: str | None = None

    @property
    def ok(self) -> bool:
        """Every call returned its expected status and the harness ended normally."""
        return self.returncode == 0 and self.done and all(c.ok for c in self.calls)

    def log_text(self) -> str:
        return "\n".join(entry["message"] for entry in self.logs)

    def describe(self) -> str:
        """The whole run, for an assertion message."""
        lines = [f"rc={self.returncode} done={self.done} error={self.error}"]
        lines += [f"  {c.line}: {c.call} -> {c.status} (expected {c.expected}) {c.values[:6]}" for c in self.calls]
        lines += [f"  log {e['status']}: {e['message'][:300]}" for e in self.logs]
        return "\n".join([*lines, self.stderr[-3000:]])


def python_preload() -> Path:
    """The shared library of the running Python (what a tool must load before a pythonfmu FMU)."""
    libdir, name = sysconfig.get_config_var("LIBDIR"), sysconfig.get_config_var("LDLIBRARY")
    path = Path(str(libdir)) / str(name)
    if not name or not str(name).endswith(".so") or not path.is_file():
        raise HarnessError(f"this Python ({sys.executable}) has no shared libpython ({path}); build it --enable-shared")
    return path


def embedded_python_env() -> dict[str, str]:
    """Environment for a Python embedded by an FMU: this interpreter's home and site-packages."""
    import numpy

    site = str(Path(numpy.__file__).resolve().parents[1])
    return {"PYTHONHOME": sys.base_prefix, "PYTHONPATH": site, "PYTHONNOUSERSITE": "1"}


def _parse(stdout: str) -> tuple[list[Call], list[dict[str, str]], bool, str | None]:
    calls: list[Call] = []
    logs: list[dict[str, str]] = []
    done, error = False, None
    for raw in stdout.splitlines():
        if not raw.startswith("{"):
            continue  # the FMU (e.g. an embedded Python) may print to stdout too
        try:
            record = json.loads(raw)
        except json.JSONDecodeError as exc:
            raise HarnessError(f"harness printed a line that is not JSON: {raw[:200]!r}") from exc
        if "call" in record:
            calls.append(Call(**record))
        elif "log" in record:
            logs.append(record["log"])
        elif "done" in record:
            done = True
        elif "error" in record:
            error = f"{record['error']}: {record.get('detail', '')}"
    return calls, logs, done, error


def run_harness(
    harness: Path,
    fmu: ExtractedFmu,
    script: Sequence[str],
    *,
    preload: Path | str | None = "python",
    env: Mapping[str, str] | None = None,
    wrapper: Sequence[str] = (),
    keep_loaded: bool = False,
    timeout: float = 300.0,
) -> HarnessResult:
    """Run ``script`` (one FMI call per item, see ``fmi_harness.c``) on ``fmu`` in a fresh process.

    ``preload="python"`` preloads this Python's libpython and sets :func:`embedded_python_env`
    (pythonfmu FMUs); ``None`` preloads nothing (a native FMU). ``wrapper`` prefixes the command,
    e.g. ``["valgrind", "--error-exitcode=99"]``; ``env`` adds variables.
    """
    full_env = dict(os.environ)
    options: list[str] = []
    if preload == "python":
        full_env.update(embedded_python_env())
        options += ["--preload", str(python_preload())]
    elif preload is not None:
        options += ["--preload", str(preload)]
    if keep_loaded:
        options.append("--keep-loaded")
    full_env.update(env or {})
    binary = windows_path(fmu.binary) if fmu.windows else str(fmu.binary)
    cmd = [*wrapper, str(harness), *options, str(fmu.version), binary, fmu.resources, fmu.token]
    out = subprocess.run(
        cmd, input="\n".join(script) + "\n", capture_output=True, text=True, env=full_env, timeout=timeout
    )
    calls, logs, done, error = _parse(out.stdout)
    return HarnessResult(out.returncode, calls, logs, done, out.stderr, error)
