"""What both slaves share, importable without numpy or scipy.

The slave modules import only pythonfmu/pythonfmu3, the standard library, this module and
:mod:`fmu.variables`; numpy, scipy and the core are imported when an instance is created
(:func:`load_unit`). A missing module then fails ``Instantiate`` with a message instead of
failing the import of the slave module, which pythonfmu3's wrapper does not survive (it
clears the Python error and then uses the missing module: a segmentation fault).

Before it imports the core, :func:`load_unit` makes the bundled ``squeal_model`` importable from
a per-user folder named by the sources' digest (:func:`use_cached_core`): importers extract an
FMU into a new temporary folder each time, and numba's on-disk cache of the nonlinear
response's compiled kernel (``__pycache__`` next to the kernel's source, keyed by that
source's path) would otherwise never be found again.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

__all__ = [
    "CORE_PACKAGE",
    "STOCK_WINDOWS_REASON",
    "TOKEN_FILE",
    "VERSION_FILE",
    "WRAPPER_MARKER",
    "FmuCallError",
    "Lifecycle",
    "SlaveGuards",
    "StepFailure",
    "cached_core",
    "classify",
    "core_cache_root",
    "core_digest",
    "describe",
    "has_squeal_wrapper",
    "load_unit",
    "model_version",
    "running_platform",
    "state_from_bytes",
    "use_cached_core",
]

#: File in the FMU's resources naming the wrapper binary inside, one line per platform:
#: ``linux: squeal`` (or ``linux: stock: <reason>``) and ``windows: stock: <reason>``.
WRAPPER_MARKER = "squeal_wrapper.txt"
#: File in the FMU's resources holding the model description's GUID / instantiation token (squeal's wrapper checks it).
TOKEN_FILE = "squeal_token.txt"
#: Why the Windows DLL of a pythonfmu FMU is pythonfmu's stock one.
STOCK_WINDOWS_REASON = (
    "the win64 DLL is pythonfmu's own build (squeal rebuilds only the Linux wrapper); the slaves never raise "
    "into it and report errors in the log only"
)
#: File in the FMU's resources holding the squeal version the FMU was built from.
VERSION_FILE = "squeal_version.txt"


class FmuCallError(Exception):
    """Raised to the wrapper: squeal's wrapper returns status Error with this message."""


class StepFailure:
    """How a failed ``doStep`` is reported: ``discard`` (inputs without equilibrium, overflow) or ``error``."""

    DISCARD = "discard"
    ERROR = "error"


class Lifecycle:
    """The FMI state of one slave instance, as far as the slave sees the calls (FMI 2.0 section 4.2.4, FMI 3.0 4.2).

    ``phase`` is ``instantiated``, ``initialisation``, ``step`` or ``terminated``; :meth:`check`
    says why a call is not allowed in the current phase (``None`` when it is). A reset creates a
    new slave object (pythonfmu's wrapper), which starts ``instantiated`` again. FMI 3.0's
    Configuration Mode is kept by squeal's wrapper (:mod:`fmu.wrapper`, change ``config``).
    """

    #: The phases in which each call is allowed.
    ALLOWED: ClassVar[dict[str, tuple[str, ...]]] = {
        "setupExperiment": ("instantiated",),
        "enterInitializationMode": ("instantiated",),
        "exitInitializationMode": ("initialisation",),
        "doStep": ("step",),
        "terminate": ("step",),
        "set": ("instantiated", "initialisation", "step"),
        "setFMUState": ("instantiated", "initialisation", "step", "terminated"),
    }
    _NEXT: ClassVar[dict[str, str]] = {
        "enterInitializationMode": "initialisation",
        "exitInitializationMode": "step",
        "terminate": "terminated",
    }
    _HINT: ClassVar[dict[str, str]] = {
        "instantiated": "call enterInitializationMode first",
        "initialisation": "call exitInitializationMode first",
        "step": "initialisation has ended",
        "terminated": "the instance is terminated; reset it to start again",
    }

    def __init__(self) -> None:
        self.phase = "instantiated"

    def check(self, call: str) -> str | None:
        """Why ``call`` is not allowed now, or ``None``."""
        if self.phase in self.ALLOWED[call]:
            return None
        return f"{call} is not allowed in the {self.phase} state ({self._HINT[self.phase]})"

    def advance(self, call: str) -> None:
        """Move to the phase after a successful ``call``."""
        self.phase = self._NEXT.get(call, self.phase)


class SlaveGuards:
    """The FMI state machine and error reporting both slaves share (mixed in before ``Fmi2Slave``/``Fmi3Slave``).

    A slave sets :attr:`FMI_PREFIX`, :attr:`ERROR_STATUS` and :attr:`SET_STATE_FUNCTION` and, in
    ``__init__``, the attributes ``unit`` (:class:`fmu.adapter.SquealUnit`), ``raises_errors``
    (:func:`has_squeal_wrapper`) and ``lifecycle`` (:class:`Lifecycle`). This class gives the
    call guards (:meth:`_fail`, :meth:`_allowed`, :meth:`_guard`, :meth:`_guarded_set`), the
    initialisation and termination calls, and the FMU state get/set of both versions; the
    version's own calls (``setupExperiment``, ``doStep``, the typed getters and setters) stay in
    the slave.
    """

    #: ``fmi2`` or ``fmi3``: the prefix of the FMI function names in messages.
    FMI_PREFIX: ClassVar[str]
    #: The version's Error status (``Fmi2Status.error`` or ``Fmi3Status.error``), for the log.
    ERROR_STATUS: ClassVar[Any]
    #: The version's name of the function that restores a state (``fmi2SetFMUstate``, ``fmi3SetFMUState``).
    SET_STATE_FUNCTION: ClassVar[str]

    unit: Any
    raises_errors: bool
    lifecycle: Lifecycle

    if TYPE_CHECKING:  # pythonfmu's Fmi2Slave / pythonfmu3's Fmi3Slave provide these
        instance_name: str

        def log(self, msg: str, status: Any = ..., category: str | None = None, debug: bool = False) -> None:
            """Log ``msg`` with ``status`` through the importer's callback."""

    def _fail(self, message: str) -> None:
        """Report an error: as the Error status (squeal's wrapper), or only in the log (stock wrapper)."""
        if self.raises_errors:
            raise FmuCallError(f"{self.instance_name}: {message}")
        self.log(f"{self.instance_name}: {message}", self.ERROR_STATUS)

    def _allowed(self, call: str) -> bool:
        """Whether ``call`` is allowed in the instance's FMI state; the Error status with the reason when not."""
        problem = self.lifecycle.check(call)
        if problem is not None:
            self._fail(f"{self.FMI_PREFIX}{call[0].upper()}{call[1:]}: {problem}")
            return False
        return True

    def _guard(self, function: str, call: Callable[..., Any], default: Any = None) -> Any:
        """``call()``, with an exception (unknown value reference, wrong type) as the Error status.

        Never a raise into the stock wrapper (which would make it Fatal): there it is logged and
        ``default`` returned.
        """
        try:
            return call()
        except FmuCallError:
            raise
        except Exception as exc:  # every failure must reach the importer as a status, never as a crash
            self._fail(f"{function}: {describe(exc)}")
            return default

    def _guarded_set(self, function: str, store: Callable[[], Any]) -> None:
        """``store()`` (pythonfmu's setter) guarded by :meth:`_guard`, unless values may not be set now."""
        if self._allowed("set"):
            self._guard(function, store)

    def enter_initialization_mode(self) -> None:
        """Only once, after instantiation (or reset)."""
        if self._allowed("enterInitializationMode"):
            self.lifecycle.advance("enterInitializationMode")

    def exit_initialization_mode(self) -> None:
        """Build the model from the parameters and analyse the initial inputs; the Error status for a bad parameter."""
        if not self._allowed("exitInitializationMode"):
            return
        self.lifecycle.advance("exitInitializationMode")  # a failed initialisation leaves every doStep an Error
        try:
            self.unit.initialise()
        except Exception as exc:  # every failure must reach the importer as a status, never as a crash
            self._fail(f"initialisation failed: {describe(exc)}")

    def terminate(self) -> None:
        """End of the simulation: only from step mode; nothing may be set or stepped afterwards."""
        if self._allowed("terminate"):
            self.lifecycle.advance("terminate")

    def _get_fmu_state(self) -> dict[str, Any]:
        state: dict[str, Any] = self.unit.snapshot({"phase": self.lifecycle.phase})
        return state

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        """Restore a state of :meth:`_get_fmu_state`; Error (instance unchanged) for a corrupted or foreign one."""
        if "squeal_unreadable" in state:
            self._fail(f"{self.SET_STATE_FUNCTION}: {state['squeal_unreadable']}")
            return
        try:
            extra = self.unit.restore(state)
        except Exception as exc:  # every failure must reach the importer as a status, never as a crash
            self._fail(f"{self.SET_STATE_FUNCTION}: {describe(exc)}")
            return
        self.lifecycle.phase = str(extra.get("phase", "step"))

    @staticmethod
    def _fmu_state_from_bytes(data: bytes) -> dict[str, Any]:
        return state_from_bytes(data)


def state_from_bytes(data: bytes) -> dict[str, Any]:
    """A serialised FMU state's mapping, or one that the slave's ``_set_fmu_state`` rejects with the reason.

    Never raises: pythonfmu's stock wrapper turns an exception here into Fatal.
    """
    import json

    try:
        state = json.loads(bytes(data).decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        return {"squeal_unreadable": f"not a serialised state of this FMU ({type(exc).__name__}: {exc})"}
    return state if isinstance(state, dict) else {"squeal_unreadable": "not a serialised state of this FMU"}


def missing_module_message(exc: ImportError) -> str:
    """Say which module is missing and which Python was searched.

    ``sys.executable`` is not named: inside an embedded interpreter it is the host program or a guess.
    """
    package = (exc.name or "a module").split(".")[0]
    return (
        f"SquealPinOnDisc FMU: cannot import {package!r} ({exc}). The FMU runs in the importer's Python: "
        f"Python {sys.version.split()[0]} with prefix {sys.prefix}, searching sys.path = {sys.path}. "
        "That Python needs numpy and scipy (python -m pip install numpy scipy, or add their site-packages "
        "to PYTHONPATH); squeal_model and fmu travel in the FMU's resources folder."
    )


def model_version(resources: str | None = None) -> str:
    """The squeal version of the FMU.

    Inside an importer's Python the FMU's packages are not an installed distribution, so the
    version is read from :data:`VERSION_FILE` in the FMU's ``resources`` (written by the
    build); without it (at build time), the installed distribution's version
    (``importlib.metadata``), else ``"unknown"``.
    """
    if resources:
        try:
            built = (Path(resources) / VERSION_FILE).read_text(encoding="utf-8").strip()
        except OSError:
            built = ""
        if built:
            return built
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("squeal")
    except PackageNotFoundError:
        return "unknown"


#: The package copied into the per-user cache (the one whose numba kernel is cached next to its source).
CORE_PACKAGE = "squeal_model"


def core_cache_root() -> Path | None:
    """The folder holding the cached copies: ``$XDG_CACHE_HOME/squeal``, else ``~/.cache/squeal``.

    A relative ``XDG_CACHE_HOME`` is ignored, as the XDG base directory specification says;
    ``None`` when there is no absolute home folder either.
    """
    xdg = os.environ.get("XDG_CACHE_HOME", "")
    if xdg and Path(xdg).is_absolute():
        return Path(xdg) / "squeal"
    try:
        home = Path.home()
    except (RuntimeError, KeyError):  # no HOME and no password entry
        return None
    return home / ".cache" / "squeal" if home.is_absolute() else None


def _source_files(package: Path) -> list[Path]:
    """The package's files, sorted, without the caches Python and numba write (``__pycache__``, ``*.pyc``)."""
    return sorted(
        f
        for f in package.rglob("*")
        if f.is_file() and "__pycache__" not in f.relative_to(package).parts and f.suffix != ".pyc"
    )


def core_digest(package: Path) -> str:
    """The sha256 of the package's sources: their paths relative to it and their contents."""
    digest = hashlib.sha256()
    for f in _source_files(package):
        name = f.relative_to(package).as_posix().encode()
        data = f.read_bytes()
        digest.update(b"%d:%s%d:" % (len(name), name, len(data)))
        digest.update(data)
    return digest.hexdigest()


def cached_core(resources: str | None) -> Path | None:
    """The cache folder ``core_cache_root()/fmu-<digest>`` holding a copy of the FMU's ``squeal_model``, or ``None``.

    The copy is made once per content: into a temporary folder beside it, then renamed into place
    (atomic), so concurrent instantiations each see either no folder or a complete one; the one
    that loses the race drops its copy. A folder whose sources no longer match its name (edited
    by hand) is not used. ``None``, and nothing raised, when the FMU has no bundled core or the
    cache cannot be written or read: the bundled copy is then imported as it is.
    """
    if not resources:
        return None
    bundled = Path(resources) / CORE_PACKAGE
    try:
        if not bundled.is_dir():
            return None
        digest = core_digest(bundled)
        root = core_cache_root()
        if root is None:
            return None
        final = root / f"fmu-{digest}"
        if not final.is_dir():
            root.mkdir(parents=True, exist_ok=True)
            staging = Path(tempfile.mkdtemp(prefix=f".fmu-{digest[:16]}-", dir=root))
            try:
                caches = shutil.ignore_patterns("__pycache__", "*.pyc")
                shutil.copytree(bundled, staging / CORE_PACKAGE, ignore=caches)
                os.rename(staging, final)
            except OSError:
                if not final.is_dir():  # not a lost race: the cache is not writable
                    raise
            finally:
                shutil.rmtree(staging, ignore_errors=True)
        if core_digest(final / CORE_PACKAGE) != digest:
            return None
    except OSError:
        return None
    return final


def use_cached_core(resources: str | None) -> Path | None:
    """Put :func:`cached_core`'s folder first on ``sys.path``, unless a ``squeal_model`` is already imported.

    An importer that has imported squeal itself (fmpy in a Python with squeal installed) keeps
    its own core, as does a second instance in the same process. Returns the folder put on the
    path, or ``None``.
    """
    if CORE_PACKAGE in sys.modules:
        return None
    folder = cached_core(resources)
    if folder is not None:
        sys.path.insert(0, str(folder))
    return folder


def load_unit(*, fmi3: bool, resources: str | None = None) -> Any:
    """A new :class:`fmu.adapter.SquealUnit`; ``ImportError`` (:func:`missing_module_message`) when it cannot load.

    The core is imported from the per-user cache of the FMU's ``resources`` (:func:`use_cached_core`)
    when that can be written, else from ``resources`` itself.
    """
    use_cached_core(resources)
    try:
        from fmu.adapter import SquealUnit
    except ImportError as exc:
        raise ImportError(missing_module_message(exc)) from exc
    return SquealUnit(fmi3=fmi3)


def running_platform() -> str:
    """The key of :data:`WRAPPER_MARKER` for the platform this process runs on."""
    if sys.platform == "win32":
        return "windows"
    return "linux" if sys.platform.startswith("linux") else sys.platform


def has_squeal_wrapper(resources: str | None, platform: str | None = None) -> bool:
    """Whether the FMU's binary for ``platform`` (default: this one) is squeal's wrapper build.

    Only squeal's wrapper turns a raised exception into status Error; the stock wrapper makes it
    Fatal and crashes in ``freeInstance``, so without a ``squeal`` line for the platform the
    slaves never raise into the wrapper.
    """
    if not resources:
        return False
    try:
        text = (Path(resources) / WRAPPER_MARKER).read_text(encoding="utf-8")
    except OSError:
        return False
    key = f"{platform or running_platform()}: "
    return any(line.startswith(key) and line[len(key) :].startswith("squeal") for line in text.splitlines())


def classify(exc: Exception) -> tuple[str, str]:
    """``(StepFailure kind, message)`` of an exception raised by a step of the unit."""
    from fmu.adapter import FmuStateError, ResponseOverflowError
    from squeal_model import SquealError

    if isinstance(exc, FmuStateError):
        return StepFailure.ERROR, str(exc)
    if isinstance(exc, ResponseOverflowError | SquealError):
        return StepFailure.DISCARD, str(exc)  # the inputs have no analysis, or the step is too long
    return StepFailure.ERROR, f"internal error {type(exc).__name__}: {exc}"


def describe(exc: Exception) -> str:
    """The model's own message for its errors; the type too for anything unexpected."""
    from squeal_model import SquealError

    return str(exc) if isinstance(exc, SquealError) else f"internal error {type(exc).__name__}: {exc}"
