"""Build the FMUs' native wrapper from the C++ sources that pythonfmu / pythonfmu3 ship.

Every pythonfmu FMU carries a small C++ library (``pythonfmu-export``) that embeds CPython
and forwards the FMI calls to the slave class. The stock binaries of pythonfmu 0.6.9 and
pythonfmu3 0.3.x have defects that no slave code can avoid, so ``squeal fmu build`` compiles
the wrapper itself from the sources in the installed packages (``pythonfmu/pythonfmu-export``,
``pythonfmu3/pythonfmu-export``) with these changes:

``state``
    The global ``std::shared_ptr<PyState>`` (and its mutex) live in a heap object that is never
    destroyed. Upstream they are static objects, which the C++ runtime destroys at exit or
    ``dlclose`` *before* the library's ``__attribute__((destructor))`` assigns ``nullptr`` to the
    pointer: a read of freed memory on every run, and heap corruption ("corrupted double-linked
    list") in about 1 exit in 20 (FMI 3.0) under ``MALLOC_PERTURB_``. The symptom is the open
    upstream issue NTNU-IHB/PythonFMU#228.
``finalize``
    When the wrapper itself started the interpreter (a host that is not Python), it no longer
    calls ``Py_Finalize`` when the library is unloaded or the process exits; the interpreter is
    left idle (its thread state saved, the GIL released) and the operating system reclaims it.
    ``Py_Finalize`` with scipy 1.17 loaded reads freed memory (valgrind: scipy's ``_uarray``
    module frees its global state while the interpreter finalises) and crashed 3 of 3 runs of a
    C host once the ``state`` change let it run.
``errors``
    A Python exception raised by the slave in a call on a live instance becomes status **Error**
    with the exception's message, and the instance's Python objects are kept. Upstream every
    exception is **Fatal** and the wrapper releases the instance's objects on the spot, after
    which ``freeInstance`` releases them again and crashes. An exception while the instance is
    created stays Fatal (the instance is not returned).
``discard`` (FMI 2.0)
    ``fmi2DoStep`` returning ``fmi2Discard`` no longer sets ``fmi2Terminated``: the instance may
    repeat the step (upstream, a discarded step ends the simulation for a conforming master).
``time`` (FMI 3.0)
    When ``do_step`` returns an object with ``lastSuccessfulTime`` (the slave's step result),
    ``fmi3DoStep`` reports that as ``lastSuccessfulTime`` of a step that is not OK (upstream: the
    ``currentCommunicationPoint`` passed in, right only when that was the FMU's time).
``counts`` (FMI 3.0)
    ``fmi3Get*`` checks that ``nValues`` equals the number of values of the requested variables
    and returns Error otherwise (upstream it read past the list, left a Python exception pending
    and returned OK).

``token``
    ``fmi2Instantiate`` / ``fmi3InstantiateCoSimulation`` compare the GUID / instantiation token
    with the model description's, which the build writes to ``resources/squeal_token.txt``, and
    return ``NULL`` with an Error message when they differ (upstream any token is accepted).
``config`` (FMI 3.0)
    The wrapper keeps the instance's state: ``fmi3EnterConfigurationMode`` is allowed only in the
    Instantiated state and ``fmi3ExitConfigurationMode`` only in Configuration Mode (Error with a
    message otherwise; upstream both return OK whatever the state), and
    ``fmi3EnterInitializationMode`` passes its ``startTime`` to the slave's ``setup_experiment``
    (upstream the slave never learns the start time).

Each change is an exact text substitution that must match the shipped source exactly once;
when a source is missing, a substitution does not match (another pythonfmu version), or no
C++ compiler or Python headers are present, :func:`build_wrapper` returns ``None`` with the
reason and the build keeps the stock binary (with a warning). A compiled library is cached
in ``$XDG_CACHE_HOME/squeal/fmu-wrapper`` (default ``~/.cache``) under the hash of its patched
sources and compiler command, so a rebuild of the FMUs does not compile again.
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import subprocess
import sysconfig
import tempfile
from dataclasses import dataclass
from importlib.util import find_spec
from pathlib import Path

__all__ = ["PATCHES", "Patch", "WrapperBuild", "build_wrapper"]


@dataclass(frozen=True, slots=True)
class Patch:
    """One substitution: in ``file`` (relative to ``src/``), ``pattern`` (a regex) matches exactly ``count`` times."""

    name: str
    file: str
    pattern: str
    replacement: str
    count: int = 1


_NEVER_DESTROYED = (
    "// squeal: the state lives in a heap object that is never destroyed, so that no static destructor frees it\n"
    "// before finalizePythonInterpreter (run by _dl_fini / dlclose) resets it (upstream NTNU-IHB/PythonFMU#228).\n"
)
_MESSAGE = r"""\1PyErr_Fetch(&pExcType, &pExcValue, &pExcTraceback);
\1// squeal: the exception's own message, for the non-fatal error below
\1std::string squealMessage = "unknown error";
\1if (pExcValue != nullptr) {
\1    PyObject* squealStr = PyObject_Str(pExcValue);
\1    PyObject* squealBytes = squealStr ? PyUnicode_AsEncodedString(squealStr, "utf-8", "replace") : nullptr;
\1    if (squealBytes != nullptr) squealMessage = PyBytes_AsString(squealBytes);
\1    Py_XDECREF(squealBytes);
\1    Py_XDECREF(squealStr);
\1}
"""
_KEEP_OBJECTS = (r"cleanPyObject\(\);\s*\n(\s*)PyObject \*pExcType", r"\1PyObject *pExcType")
_FETCH = r"( *)PyErr_Fetch\(&pExcType, &pExcValue, &pExcTraceback\);\n"

_TOKEN_CHECK = r"""
// squeal: the GUID / instantiation token passed by the importer must be this FMU's; the build writes the
// model description's to resources/squeal_token.txt. Empty when it matches, else the reason.
#include <fstream>
static std::string squealTokenProblem(const std::string& resources, const char* token)
{
    std::ifstream file(resources + "/squeal_token.txt");
    std::string expected;
    if (!file || !std::getline(file, expected)) {
        return "cannot read " + resources + "/squeal_token.txt (the FMU's resources are incomplete)";
    }
    if (token == nullptr || expected != token) {
        return std::string("the ") + SQUEAL_TOKEN_NAME + " '" + (token ? token : "(null)") +
               "' does not match this FMU's '" + expected + "' (modelDescription.xml)";
    }
    return "";
}
"""

_NO_FINALIZE = Patch(
    "finalize",
    "pythonfmu/PyState.hpp",
    r"( *)PyEval_RestoreThread\(mainPyThread\);\n *Py_Finalize\(\);\n",
    r"\1// squeal: no Py_Finalize (it crashes with scipy loaded); the interpreter stays idle until the process ends\n"
    r"\1(void)mainPyThread;\n",
)


def _state_and_errors(state: tuple[str, str], fatal: tuple[str, str]) -> tuple[Patch, ...]:
    """The changes ``state``, ``finalize`` and ``errors``, which differ between the versions only in these texts."""
    source = "pythonfmu/PySlaveInstance.cpp"
    return (
        Patch("state", source, state[0], _NEVER_DESTROYED + state[1]),
        _NO_FINALIZE,
        Patch("errors", source, *_KEEP_OBJECTS),
        Patch("errors", source, _FETCH, _MESSAGE),
        Patch("errors", source, fatal[0], fatal[1]),
    )


#: The changes, per FMI version (see the module docstring).
PATCHES: dict[int, tuple[Patch, ...]] = {
    2: (
        *_state_and_errors(
            (
                r"std::mutex pyStateMutex\{\};\nstd::shared_ptr<PyState> pyState\{\};\n",
                "std::mutex& pyStateMutex = *new std::mutex{};\n"
                "std::shared_ptr<PyState>& pyState = *new std::shared_ptr<PyState>{};\n",
            ),
            (
                r"throw fatal_error\(oss\.str\(\)\);",
                "if (pInstance_ == nullptr) throw fatal_error(oss.str());  // squeal: no instance: fatal\n"
                "            throw std::runtime_error(squealMessage);  // squeal: a live instance: error",
            ),
        ),
        Patch(
            "token",
            "pythonfmu/fmi2.cpp",
            r'(#include "fmu_except\.hpp"\n)',
            r'\1#define SQUEAL_TOKEN_NAME "GUID"\n' + _TOKEN_CHECK.replace("\\", "\\\\"),
        ),
        Patch(
            "token",
            "pythonfmu/fmi2.cpp",
            r"(    auto logger = std::make_unique<Fmi2Logger>\(instanceName, functions\);\n)",
            r"""    {
        const std::string squealProblem = squealTokenProblem(resources, fmuGUID);
        if (!squealProblem.empty()) {  // squeal: a wrong GUID: no instance, an Error message
            if (functions != nullptr && functions->logger != nullptr) {
                functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                    "fmi2Instantiate: %s", squealProblem.c_str());
            }
            return nullptr;
        }
    }
\1""",
        ),
        Patch(
            "discard",
            "pythonfmu/fmi2.cpp",
            r"\n *component->wantsToTerminate = true;\n",
            "\n        // squeal: a discarded step does not terminate the instance\n",
        ),
    ),
    3: (
        *_state_and_errors(
            (
                r"std::mutex pyStateMutex\{\};\n    std::shared_ptr<pythonfmu::PyState> pyState\{\};\n",
                "    std::mutex& pyStateMutex = *new std::mutex{};\n"
                "    std::shared_ptr<pythonfmu::PyState>& pyState = *new std::shared_ptr<pythonfmu::PyState>{};\n",
            ),
            (
                r"throw cppfmu::FatalError\(msg\.c_str\(\)\);",
                "if (pInstance_ == nullptr) throw cppfmu::FatalError(msg.c_str());  // squeal: no instance: fatal\n"
                "        throw std::runtime_error(squealMessage);  // squeal: a live instance: error",
            ),
        ),
        Patch(
            "token",
            "cppfmu/fmi_functions.cpp",
            r"(#include <limits>\n)",
            r'\1#include <string>\n#define SQUEAL_TOKEN_NAME "instantiation token"\n'
            + _TOKEN_CHECK.replace("\\", "\\\\"),
        ),
        Patch(
            "token",
            "cppfmu/fmi_functions.cpp",
            r"(fmi3IntermediateUpdateCallback intermediateUpdate \)\n\{\n)",
            r"""\1    {
        const std::string squealProblem = squealTokenProblem(fmuResourceLocation ? fmuResourceLocation : "",
            instantiationToken);
        if (!squealProblem.empty()) {  // squeal: a wrong token: no instance, an Error message
            if (logMessage) {
                logMessage(environment, fmi3Error, "logStatusError",
                    ("fmi3InstantiateCoSimulation: " + squealProblem).c_str());
            }
            return nullptr;
        }
    }
""",
        ),
        Patch(
            "config",
            "cppfmu/fmi_functions.cpp",
            r"    State state;\n",
            "    State state{State::Instantiated};\n"
            "    bool squealInitialized{false};  // squeal: enterInitializationMode succeeded since instantiation\n",
        ),
        Patch(
            "config",
            "cppfmu/fmi_functions.cpp",
            r"fmi3Status fmi3EnterInitializationMode\(fmi3Instance c, fmi3Boolean, fmi3Float64, fmi3Float64, "
            r"fmi3Boolean, fmi3Float64\)\n\{\n    const auto component = reinterpret_cast<Component\*>\(c\);\n"
            r"    try \{\n        component->slave->EnterInitializationMode\(\);\n",
            """fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean toleranceDefined,
    fmi3Float64 tolerance, fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    const auto component = reinterpret_cast<Component*>(c);
    try {
        // squeal: the slave learns the start time (setup_experiment), then enters initialisation
        component->slave->SetupExperiment(toleranceDefined, tolerance, startTime, stopTimeDefined, stopTime);
        component->slave->EnterInitializationMode();
        component->squealInitialized = true;
""",
        ),
        Patch(
            "config",
            "cppfmu/fmi_functions.cpp",
            r"(fmi3Status fmi3EnterConfigurationMode\(fmi3Instance c\)\n\{\n\s*\n"
            r"    const auto component = reinterpret_cast<Component\*>\(c\);\n)",
            r"""\1    // squeal: only from the Instantiated state (FMI 3.0 section 3.3)
    if (component->squealInitialized || component->state != Component::State::Instantiated) {
        component->logger.Log(fmi3Error, "logStatusError",
            "fmi3EnterConfigurationMode: only allowed in the Instantiated state, before fmi3EnterInitializationMode");
        return fmi3Error;
    }
""",
        ),
        Patch(
            "config",
            "cppfmu/fmi_functions.cpp",
            r"(fmi3Status fmi3ExitConfigurationMode\(fmi3Instance c\)\n\{\n"
            r"    const auto component = reinterpret_cast<Component\*>\(c\);\n)",
            r"""\1    if (component->state != Component::State::ConfigurationMode) {  // squeal: only after enter
        component->logger.Log(fmi3Error, "logStatusError",
            "fmi3ExitConfigurationMode: the instance is not in Configuration Mode (call fmi3EnterConfigurationMode)");
        return fmi3Error;
    }
""",
        ),
        Patch(
            "config",
            "cppfmu/fmi_functions.cpp",
            r"(        component->slave->Reset\(\);\n)",
            r"\1        component->state = Component::State::Instantiated;  // squeal: back to the start\n"
            r"        component->squealInitialized = false;\n",
        ),
        Patch(
            "time",
            "pythonfmu/PySlaveInstance.cpp",
            r"py_safe_run\(\[this, &fmuStatus, currentTime, stepSize, terminateSimulation\]",
            "py_safe_run([this, &fmuStatus, currentTime, stepSize, terminateSimulation, &endOfStep]",
        ),
        Patch(
            "time",
            "pythonfmu/PySlaveInstance.cpp",
            r"(fmuStatus = cppfmu::FMIDiscard;\n\s*\}\n\s*\}\n)(\n(\s*)if \(PyObject_HasAttrString\(f, "
            r"\"terminateSimulation\"\)\) \{\n)",
            r"""\1
\3// squeal: a step that is not OK reports the FMU's time (lastSuccessfulTime) itself
\3if (PyObject_HasAttrString(f, "lastSuccessfulTime")) {
\3    PyObject* squealTime = PyObject_GetAttrString(f, "lastSuccessfulTime");
\3    if (squealTime) {
\3        endOfStep = PyFloat_AsDouble(squealTime);
\3        Py_DECREF(squealTime);
\3    }
\3}\2""",
        ),
        Patch(
            "counts",
            "pythonfmu/PySlaveInstance.cpp",
            r"(\n( *)auto refs = PyObject_CallMethod\(pInstance_, \"(get_\w+)\", \"O\", vrs\);\n"
            r"\s*Py_DECREF\(vrs\);\n\s*if \(refs == nullptr\) \{\n[^\n]*\n\s*\}\n)",
            r"""\1\2// squeal: as many values as the importer asked for, or an error (nothing written)
\2if (static_cast<std::size_t>(PyList_Size(refs)) != nValues) {
\2    std::ostringstream squealOss;
\2    squealOss << "\3: the variables hold " << PyList_Size(refs) << " values, but nValues = " << nValues;
\2    Py_DECREF(refs);
\2    PyGILState_Release(gilState);
\2    throw std::invalid_argument(squealOss.str());
\2}
""",
            count=6,
        ),
    ),
}

_SOURCES = {
    2: ("pythonfmu", ("pythonfmu/fmi2.cpp", "pythonfmu/PySlaveInstance.cpp")),
    3: ("pythonfmu3", ("cppfmu/cppfmu_cs.cpp", "cppfmu/fmi_functions.cpp", "pythonfmu/PySlaveInstance.cpp")),
}


@dataclass(frozen=True, slots=True)
class WrapperBuild:
    """Result of :func:`build_wrapper`: the library, or ``None`` and why the stock binary stays."""

    library: Path | None
    reason: str


def _package_sources(package: str) -> Path | None:
    spec = find_spec(package)
    if spec is None or spec.origin is None:
        return None
    src = Path(spec.origin).resolve().parent / "pythonfmu-export" / "src"
    return src if src.is_dir() else None


def _apply(src: Path, patches: tuple[Patch, ...]) -> str | None:
    """Apply ``patches`` below ``src`` in place; the reason when one does not match."""
    for patch in patches:
        path = src / patch.file
        text = path.read_text(encoding="utf-8")
        new, n = re.subn(patch.pattern, patch.replacement, text)
        if n != patch.count:
            return f"change {patch.name!r} matches {n} times in {patch.file} (expected {patch.count})"
        path.write_text(new, encoding="utf-8")
    return None


def build_wrapper(version: int, out_dir: Path, compiler: str = "g++") -> WrapperBuild:
    """Compile the patched wrapper of FMI ``version`` (2 or 3) into ``out_dir``.

    Returns
    -------
    WrapperBuild
        ``library`` is the shared library (Linux x86-64), or ``None`` with ``reason`` saying why
        (no sources in the installed package, a change that does not apply, no compiler or
        Python headers, a compiler error).
    """
    package, sources = _SOURCES[version]
    shipped = _package_sources(package)
    if shipped is None:
        return WrapperBuild(None, f"the installed {package} ships no pythonfmu-export sources")
    cxx = shutil.which(compiler)
    if cxx is None:
        return WrapperBuild(None, f"no C++ compiler ({compiler} not on PATH)")
    include = Path(sysconfig.get_paths()["include"])
    if not (include / "Python.h").is_file():
        return WrapperBuild(None, f"no Python headers ({include}/Python.h; Debian: python3-dev)")
    with tempfile.TemporaryDirectory(prefix=f"squeal-wrapper{version}-") as tmp:
        src = Path(tmp) / "src"
        shutil.copytree(shipped, src)
        problem = _apply(src, PATCHES[version])
        if problem is not None:
            return WrapperBuild(None, f"{package}'s sources differ from the ones squeal patches: {problem}")
        library = Path(out_dir) / f"pythonfmu-export-fmi{version}.so"
        flags = ["-std=c++17", "-O2", "-fPIC", "-shared", "-pthread"]
        cached = _cache_dir() / f"fmi{version}-{_digest(src, [cxx, *flags, str(include)])}.so"
        if cached.is_file():
            shutil.copy2(cached, library)
            return WrapperBuild(library, f"cached build of the installed {package}'s sources with squeal's changes")
        cmd = [cxx, *flags, f"-I{src}", f"-I{include}", *(str(src / name) for name in sources)]
        out = subprocess.run([*cmd, "-o", str(library)], capture_output=True, text=True)
        if out.returncode != 0:
            return WrapperBuild(None, f"compiling the {package} wrapper failed: {out.stderr.strip()[-2000:]}")
    _store(library, cached)
    return WrapperBuild(library, f"built from the installed {package}'s sources with squeal's changes")


def _cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "squeal" / "fmu-wrapper"


def _digest(src: Path, command: list[str]) -> str:
    h = hashlib.sha256("\0".join(command).encode())
    for path in sorted(p for p in src.rglob("*") if p.is_file()):
        h.update(str(path.relative_to(src)).encode() + b"\0" + path.read_bytes())
    return h.hexdigest()[:24]


def _store(library: Path, cached: Path) -> None:
    """Keep a copy for later builds (best effort: an unwritable cache only costs a compile)."""
    try:
        cached.parent.mkdir(parents=True, exist_ok=True)
        partial = cached.with_suffix(f".{os.getpid()}.part")
        shutil.copy2(library, partial)
        partial.replace(cached)
    except OSError:
        pass
