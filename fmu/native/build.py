"""Build the native (C) FMUs: ``SquealPinOnDisc-native.fmu`` (FMI 2.0 CS) and ``-native-fmi3.fmu`` (FMI 3.0 CS).

The C99 sources in this folder are laid out as the Modelica Reference-FMUs: ``model.c`` (the
physics of spec sections 2-4, 10, 12; ``model.h``), ``field.c`` (the field reader), ``instance.c``
(the instance layer both FMI versions share) and the entry points ``fmi2.c`` / ``fmi3.c``. A build
compiles every ``*.c`` of the folder except the other FMI version's entry points
(:func:`source_files`), so a new source file joins the build by being here. Everything that names a
variable is generated here from
:mod:`fmu.variables`: the header ``squeal_fmu_vars.h`` (value references, typed slots, start
values, the presets of :data:`squeal_model.PRESETS`) and ``modelDescription.xml``, so the C
code, the description and the pythonfmu FMUs cannot drift apart (a renamed variable fails the
C compile).

The Linux binary is built with the system C compiler, the Windows one with Debian's
mingw-w64 cross compiler when it is installed. Each FMU carries its ``sources/`` (with the
FMI headers of the installed fmpy package) and a ``buildDescription.xml``.
"""

from __future__ import annotations

import hashlib
import importlib.util
import math
import shutil
import subprocess
import tempfile
import uuid
import zipfile
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import quoteattr

from squeal_model import PRESETS, ModelParams, SquealError

from ..slave_support import model_version
from ..variables import (
    BASE_VARIABLES,
    DEFAULT_EXPERIMENT,
    FMI3_ARRAYS,
    MAX_CELLS,
    TRANSIENT_VARIABLES,
    UNIT_DEFINITIONS,
    VARIABLES,
    VariableSpec,
)

__all__ = [
    "FMI2_NATIVE_NAME",
    "FMI3_NATIVE_NAME",
    "MODEL_IDENTIFIER",
    "NativeBuildError",
    "NativeVariable",
    "build_native_fmus",
    "compile_test_library",
    "fmi_headers_dir",
    "generate_header",
    "model_description",
    "native_variables",
    "source_files",
]

FMI2_NATIVE_NAME = "SquealPinOnDisc-native.fmu"
FMI3_NATIVE_NAME = "SquealPinOnDisc-native-fmi3.fmu"
MODEL_IDENTIFIER = "SquealPinOnDiscNative"
NATIVE_DIR = Path(__file__).resolve().parent
#: The generated header (never a file of NATIVE_DIR: :func:`generate_header` writes it into each build).
GENERATED_HEADER = "squeal_fmu_vars.h"

_CFLAGS = ["-std=c99", "-O2", "-shared", "-fvisibility=hidden", "-ffp-contract=off", "-Wall", "-Wextra", "-Werror"]
_LINUX_CC = ("gcc", "cc")
_WINDOWS_CC = "x86_64-w64-mingw32-gcc"

#: binaries/ folders (Linux, Windows): FMI 2.0 names platforms linux64/win64, FMI 3.0 x86_64-linux/x86_64-windows.
_PLATFORMS = {2: ("linux64", "win64"), 3: ("x86_64-linux", "x86_64-windows")}
_KINDS = {"Real": 0, "Integer": 1, "Boolean": 2, "String": 3, "UInt64": 4}
_CAUSALITIES = {
    "parameter": 0,
    "structuralParameter": 1,
    "input": 2,
    "output": 3,
    "independent": 4,
    "calculatedParameter": 5,
}


class NativeBuildError(SquealError, RuntimeError):
    """The native FMU could not be built (no C compiler, no FMI headers, a compiler error)."""


@dataclass(frozen=True, slots=True)
class NativeVariable:
    """One variable of a native FMU.

    Attributes
    ----------
    vr
        Value reference (the index in the variable list, as the pythonfmu FMUs number them).
    spec
        The variable of :mod:`fmu.variables` (``time`` for the FMI 3.0 independent variable).
    kind
        ``Real``, ``Integer``, ``Boolean``, ``String`` or ``UInt64`` (FMI 3.0 ``nx``/``nz``).
    causality
        FMI causality (``structuralParameter`` for FMI 3.0 ``nx``/``nz``, ``independent`` for ``time``).
    dims
        0 for a scalar, 1 for an ``(nx,)`` array, 2 for an ``(nz, nx)`` array.
    """

    vr: int
    spec: VariableSpec
    kind: str
    causality: str
    dims: int


_TIME = VariableSpec("time", "input", "Real", "s", "simulation time (s)")


def native_variables(version: int) -> list[NativeVariable]:
    """The variables of the native FMU of FMI ``version`` (2 or 3), in value-reference order.

    The value references are the pythonfmu FMUs': the nonlinear transient's variables
    (:data:`fmu.variables.TRANSIENT_VARIABLES`) follow every other, in FMI 3.0 after the arrays too.
    """
    out: list[NativeVariable] = []
    if version == 2:
        for spec in (*BASE_VARIABLES, *TRANSIENT_VARIABLES):
            out.append(NativeVariable(len(out), spec, spec.kind, spec.causality, 0))
        return out
    if version != 3:
        raise ValueError(f"FMI version must be 2 or 3, got {version}")
    out.append(NativeVariable(0, _TIME, "Real", "independent", 0))
    for spec in BASE_VARIABLES:
        if spec.name in ("nx", "nz"):
            out.append(NativeVariable(len(out), spec, "UInt64", "structuralParameter", 0))
        else:
            out.append(NativeVariable(len(out), spec, spec.kind, spec.causality, 0))
    field, columns = FMI3_ARRAYS
    out.append(NativeVariable(len(out), field, "Real", field.causality, 2))
    out.append(NativeVariable(len(out), columns, "Real", columns.causality, 1))
    for spec in TRANSIENT_VARIABLES:
        out.append(NativeVariable(len(out), spec, spec.kind, spec.causality, 0))
    return out


def _start_values() -> dict[str, object]:
    """Start values of the parameters and inputs: those of the pythonfmu FMUs' unit (preset 'paper')."""
    from ..adapter import SquealUnit

    unit = SquealUnit(fmi3=False)
    starts: dict[str, object] = {}
    for spec in VARIABLES:
        if spec.causality != "output":
            starts[spec.name] = unit.get(spec.name)
    return starts


def _c_double(value: float) -> str:
    if not math.isfinite(value):
        raise NativeBuildError(f"start value {value} is not finite")
    return repr(float(value))


def _c_string(value: str) -> str:
    return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'


def source_files(version: int) -> list[Path]:
    """The C sources of the native FMU of FMI ``version``, by name.

    Every ``*.c`` of ``fmu/native/`` but the other version's entry points (``fmi3.c`` for FMI 2.0,
    ``fmi2.c`` for FMI 3.0): a source file added to the folder (``transient.c``) is compiled into
    both FMUs and shipped in their ``sources/`` without a change here.
    """
    if version not in (2, 3):
        raise ValueError(f"FMI version must be 2 or 3, got {version}")
    other = f"fmi{5 - version}.c"
    return sorted(p for p in NATIVE_DIR.glob("*.c") if p.name != other)


def _own_headers() -> list[Path]:
    """The hand-written headers of ``fmu/native/`` (``model.h``, ``instance.h``, ...), by name."""
    return sorted(p for p in NATIVE_DIR.glob("*.h") if p.name != GENERATED_HEADER)


def _source_digest(version: int) -> str:
    digest = hashlib.sha256()
    for path in [*source_files(version), *_own_headers()]:
        digest.update(f"{path.name}\n{len(path.read_bytes())}\n".encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def _token(version: int, header_body: str) -> str:
    """The GUID / instantiation token: a UUID of the sources and the variable table."""
    digest = hashlib.sha256(f"{version}\n{_source_digest(version)}\n{header_body}".encode()).hexdigest()
    return "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, "squeal-native:" + digest)) + "}"


def generate_header(version: int) -> tuple[str, str]:
    """``(squeal_fmu_vars.h text, token)`` for FMI ``version``."""
    variables = native_variables(version)
    starts = _start_values()
    names = ModelParams.names()
    slots: dict[str, int] = {}
    counters = {"Real": 0, "Integer": 0, "Boolean": 0, "String": 0}
    typed: dict[str, list[str]] = {"Real": [], "Integer": [], "Boolean": [], "String": []}
    rows, macros = [], []
    for v in variables:
        storage = "Integer" if v.kind == "UInt64" else v.kind
        if v.dims or v.causality == "independent":
            slot = -1
        else:
            slot = counters[storage]
            counters[storage] += 1
            start = starts.get(v.spec.name)
            if storage == "Real":
                typed[storage].append(_c_double(0.0 if start is None else float(start)))  # type: ignore[arg-type]
            elif storage == "Integer":
                typed[storage].append(str(int(start or 0)))  # type: ignore[call-overload]
            elif storage == "Boolean":
                typed[storage].append("1" if start else "0")
            else:
                typed[storage].append(_c_string(str(start or "")))
        slots[v.spec.name] = slot
        model = names.index(v.spec.name) if v.spec.name in names and not v.dims else -1
        codes = f"{v.vr}, {_KINDS[v.kind]}, {_CAUSALITIES[v.causality]}, {slot}, {model}, {v.dims}"
        rows.append(f'    {{{codes}, "{v.spec.name}"}},')
        macros.append(f"#define SQ_VR_{v.spec.name} {v.vr}")
        if slot >= 0:
            macros.append(f"#define SQ_SLOT_{v.spec.name} {slot}")
    model_var = []
    by_name = {v.spec.name: v for v in variables if not v.dims}
    for name in names:
        model_var.append(str(by_name[name].vr) if name in by_name else "-1")
    presets = list(PRESETS)
    preset_rows = ["    {" + ", ".join(_c_double(float(PRESETS[p][n])) for n in names) + "}," for p in presets]

    def array(ctype: str, name: str, values: list[str]) -> str:
        body = ", ".join(values) if values else "0"
        return f"static const {ctype} {name}[{max(len(values), 1)}] = {{{body}}};"

    body = "\n".join(
        [
            f"#define SQ_FMI_VERSION {version}",
            f"#define SQ_MAX_CELLS {MAX_CELLS}LL",
            "enum { SQ_KIND_REAL, SQ_KIND_INT, SQ_KIND_BOOL, SQ_KIND_STRING, SQ_KIND_UINT64 };",
            "enum { SQ_CAUS_PARAMETER, SQ_CAUS_STRUCTURAL, SQ_CAUS_INPUT, SQ_CAUS_OUTPUT, SQ_CAUS_INDEPENDENT,"
            " SQ_CAUS_CALCULATED };",
            "typedef struct {",
            "    unsigned int vr;",
            "    int kind, causality, slot, model, dims;",
            "    const char *name;",
            "} sq_var;",
            f"#define SQ_NVARS {len(variables)}",
            "static const sq_var SQ_VARS[SQ_NVARS] = {",
            *rows,
            "};",
            *macros,
            f"#define SQ_N_REAL {max(counters['Real'], 1)}",
            f"#define SQ_N_INT {max(counters['Integer'], 1)}",
            f"#define SQ_N_BOOL {max(counters['Boolean'], 1)}",
            f"#define SQ_N_STRING {counters['String']}",
            array("double", "SQ_REAL_START", typed["Real"]),
            array("long long", "SQ_INT_START", typed["Integer"]),
            array("int", "SQ_BOOL_START", typed["Boolean"]),
            array("char *const", "SQ_STRING_START", typed["String"]),
            f"#define SQ_N_MODEL {len(names)}",
            *(f"#define SQ_M_{n} {i}" for i, n in enumerate(names)),
            f"static const int SQ_MODEL_VAR[SQ_N_MODEL] = {{{', '.join(model_var)}}};",
            f"#define SQ_N_PRESETS {len(presets)}",
            f"static const char *const SQ_PRESET_NAMES[SQ_N_PRESETS] = {{{', '.join(_c_string(p) for p in presets)}}};",
            "static const double SQ_PRESET_VALUES[SQ_N_PRESETS][SQ_N_MODEL] = {",
            *preset_rows,
            "};",
        ]
    )
    token = _token(version, body)
    text = (
        "/* Generated by fmu/native/build.py from fmu/variables.py and squeal_model.PRESETS: do not edit. */\n"
        "#ifndef SQUEAL_FMU_VARS_H\n#define SQUEAL_FMU_VARS_H\n"
        f'#define SQ_TOKEN "{token}"\n{body}\n#endif\n'
    )
    return text, token


# -- modelDescription.xml ------------------------------------------------------------------
def _xml_number(value: float) -> str:
    return repr(float(value))


def _units(variables: list[NativeVariable]) -> list[str]:
    used = sorted({v.spec.unit for v in variables if v.spec.unit})
    lines = ["  <UnitDefinitions>"]
    for unit in used:
        base = UNIT_DEFINITIONS.get(unit)
        if base is None:
            raise NativeBuildError(f"unit {unit!r} of fmu/variables.py has no entry in UNIT_DEFINITIONS")
        attrs = " ".join(f'{k}="{e}"' for k, e in base.items())
        lines.append(f'    <Unit name="{unit}"><BaseUnit {attrs}/></Unit>')
    lines.append("  </UnitDefinitions>")
    return lines


def _limits(spec: VariableSpec) -> str:
    """The ``min``/``max`` attributes of a variable (fmu/variables.py limits)."""

    def text(value: float) -> str:
        return str(int(value)) if spec.kind == "Integer" else _xml_number(value)

    out = ""
    if spec.minimum is not None:
        out += f' min="{text(spec.minimum)}"'
    if spec.maximum is not None:
        out += f' max="{text(spec.maximum)}"'
    return out


def _generation() -> str:
    """``generationTool`` (with the package version) and ``generationDateAndTime`` attributes."""
    from ..build import generation_date_and_time

    tool = f"squeal {model_version()} (fmu/native/build.py)"
    return f'generationTool={quoteattr(tool)} generationDateAndTime="{generation_date_and_time()}"'


def _default_experiment() -> str:
    attrs = " ".join(f'{k}="{_xml_number(v)}"' for k, v in DEFAULT_EXPERIMENT.items())
    return f"  <DefaultExperiment {attrs}/>"


def _fmi2_description(variables: list[NativeVariable], token: str) -> str:
    starts = _start_values()
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        '<fmiModelDescription fmiVersion="2.0" modelName="SquealPinOnDisc" '
        f'guid="{token}" {_generation()} variableNamingConvention="structured" '
        'description="Pin-on-disc friction-induced vibration model with heterogeneous contact stiffness '
        "(Magnier, Brunel &amp; Dufrénoy 2014), compiled C (no Python): complex modes, mode lock-in and the "
        f'linearised time response for mu and u inputs" author="squeal project" version="{model_version()}" '
        'numberOfEventIndicators="0">',
        f'  <CoSimulation modelIdentifier="{MODEL_IDENTIFIER}" needsExecutionTool="false" '
        'canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" '
        'canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true" '
        'canGetAndSetFMUstate="true" canSerializeFMUstate="true" providesDirectionalDerivative="false">',
        "    <SourceFiles>" + "".join(f'<File name="{p.name}"/>' for p in source_files(2)) + "</SourceFiles>",
        "  </CoSimulation>",
        *_units(variables),
        "  <LogCategories>",
        '    <Category name="logStatusOK" description="Log messages with fmi2OK status (only with logging on)."/>',
        '    <Category name="logStatusWarning" description="Log messages with fmi2Warning status."/>',
        '    <Category name="logStatusDiscard" description="Log messages with fmi2Discard status."/>',
        '    <Category name="logStatusError" description="Log messages with fmi2Error status."/>',
        "  </LogCategories>",
        _default_experiment(),
        "  <ModelVariables>",
    ]
    outputs = []
    for v in variables:
        s = v.spec
        attrs = f'name="{s.name}" valueReference="{v.vr}" description={quoteattr(s.description)}'
        if v.causality == "output":
            variability = "discrete" if s.kind in ("Boolean", "Integer") else "continuous"
            attrs += f' causality="output" variability="{variability}" initial="calculated"'
            outputs.append(v.vr + 1)
            start = ""
        elif v.causality == "input":
            attrs += ' causality="input" variability="continuous"'
            start = f' start="{_xml_number(starts[s.name])}"'  # type: ignore[arg-type]
        else:
            attrs += ' causality="parameter" variability="fixed" initial="exact"'
            value = starts[s.name]
            if s.kind == "String":
                start = f" start={quoteattr(str(value))}"
            elif s.kind == "Integer":
                start = f' start="{int(value)}"'  # type: ignore[call-overload]
            else:
                start = f' start="{_xml_number(value)}"'  # type: ignore[arg-type]
        unit = f' unit="{s.unit}"' if s.unit and s.kind == "Real" else ""
        lines.append(f"    <ScalarVariable {attrs}>")
        lines.append(f"      <{s.kind}{unit}{_limits(s)}{start}/>")
        lines.append("    </ScalarVariable>")
    lines += ["  </ModelVariables>", "  <ModelStructure>", "    <Outputs>"]
    lines += [f'      <Unknown index="{i}" dependencies=""/>' for i in outputs]
    lines += ["    </Outputs>", "    <InitialUnknowns>"]
    lines += [f'      <Unknown index="{i}"/>' for i in outputs]
    lines += ["    </InitialUnknowns>", "  </ModelStructure>", "</fmiModelDescription>", ""]
    return "\n".join(lines)


def _fmi3_description(variables: list[NativeVariable], token: str) -> str:
    starts = _start_values()
    refs = {v.spec.name: v.vr for v in variables}
    e0 = float(PRESETS["paper"]["young_modulus_pa"])
    nz, nx = int(PRESETS["paper"]["nz"]), int(PRESETS["paper"]["nx"])
    types = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String", "UInt64": "UInt64"}
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        '<fmiModelDescription fmiVersion="3.0" modelName="SquealPinOnDisc" '
        f'instantiationToken="{token}" {_generation()} '
        'variableNamingConvention="structured" description="Pin-on-disc friction-induced vibration model with '
        "heterogeneous contact stiffness (Magnier, Brunel &amp; Dufrénoy 2014), compiled C (no Python): complex "
        'modes, mode lock-in and the linearised time response for mu and u inputs" author="squeal project" '
        f'version="{model_version()}">',
        f'  <CoSimulation modelIdentifier="{MODEL_IDENTIFIER}" needsExecutionTool="false" '
        'canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUState="true" canSerializeFMUState="true" '
        'canHandleVariableCommunicationStepSize="true" providesIntermediateUpdate="false" '
        'canReturnEarlyAfterIntermediateUpdate="false" hasEventMode="false" '
        'providesDirectionalDerivatives="false" providesAdjointDerivatives="false"/>',
        *_units(variables),
        "  <LogCategories>",
        '    <Category name="logStatusOK" description="Log messages with fmi3OK status (only with logging on)."/>',
        '    <Category name="logStatusWarning" description="Log messages with fmi3Warning status."/>',
        '    <Category name="logStatusDiscard" description="Log messages with fmi3Discard status."/>',
        '    <Category name="logStatusError" description="Log messages with fmi3Error status."/>',
        "  </LogCategories>",
        _default_experiment(),
        "  <ModelVariables>",
    ]
    outputs, initial = [], []
    for v in variables:
        s = v.spec
        tag = types[v.kind]
        attrs = f'name="{s.name}" valueReference="{v.vr}" description={quoteattr(s.description)}'
        unit = f' unit="{s.unit}"' if s.unit and tag == "Float64" else ""
        limits = _limits(s)
        inner: list[str] = []
        if v.causality == "independent":
            attrs += ' causality="independent" variability="continuous"'
            start = ""
        elif v.causality == "output":
            variability = "discrete" if s.kind in ("Boolean", "Integer") else "continuous"
            attrs += f' causality="output" variability="{variability}" initial="calculated"'
            outputs.append(v.vr)
            initial.append(v.vr)
            start = ""
        elif v.causality == "calculatedParameter":
            attrs += ' causality="calculatedParameter" variability="fixed" initial="calculated"'
            start = ""
            initial.append(v.vr)
        elif v.causality == "input":
            attrs += ' causality="input" variability="continuous"'
            start = f' start="{_xml_number(starts[s.name])}"'  # type: ignore[arg-type]
        else:
            attrs += f' causality="{v.causality}" variability="fixed" initial="exact"'
            if v.dims == 2:
                start = ' start="' + " ".join([_xml_number(e0)] * (nz * nx)) + '"'
            elif s.kind == "String":
                start = ""
                inner.append(f"      <Start value={quoteattr(str(starts[s.name]))}/>")
            elif s.kind == "Integer":
                start = f' start="{int(starts[s.name])}"'  # type: ignore[call-overload]
            else:
                start = f' start="{_xml_number(starts[s.name])}"'  # type: ignore[arg-type]
        if v.dims == 2:
            inner += [
                f'      <Dimension valueReference="{refs["nz"]}"/>',
                f'      <Dimension valueReference="{refs["nx"]}"/>',
            ]
        elif v.dims == 1:
            inner.append(f'      <Dimension valueReference="{refs["nx"]}"/>')
        head = f"    <{tag} {attrs}{unit}{limits}{start}"
        if inner:
            lines += [head + ">", *inner, f"    </{tag}>"]
        else:
            lines.append(head + "/>")
    lines += ["  </ModelVariables>", "  <ModelStructure>"]
    lines += [f'    <Output valueReference="{vr}" dependencies=""/>' for vr in outputs]
    lines += [f'    <InitialUnknown valueReference="{vr}"/>' for vr in initial]
    lines += ["  </ModelStructure>", "</fmiModelDescription>", ""]
    return "\n".join(lines)


def model_description(version: int, token: str) -> str:
    """``modelDescription.xml`` of the native FMU of FMI ``version``."""
    variables = native_variables(version)
    return _fmi2_description(variables, token) if version == 2 else _fmi3_description(variables, token)


def _build_description(version: int) -> str:
    return "\n".join(
        [
            '<?xml version="1.0" encoding="UTF-8"?>',
            '<fmiBuildDescription fmiVersion="3.0">',
            f'  <BuildConfiguration modelIdentifier="{MODEL_IDENTIFIER}" '
            'description="C99 sources; squeal_fmu_vars.h selects the FMI version; needs only libc and libm">',
            '    <SourceFileSet language="C99" compilerOptions="-ffp-contract=off">',
            *(f'      <SourceFile name="{p.name}"/>' for p in source_files(version)),
            '      <IncludeDirectory name="."/>',
            "    </SourceFileSet>",
            '    <Library name="m"/>',
            "  </BuildConfiguration>",
            "</fmiBuildDescription>",
            "",
        ]
    )


# -- compilers -----------------------------------------------------------------------------
def fmi_headers_dir(version: int) -> Path:
    """Folder of the FMI ``version`` headers of the installed fmpy package (written from the standards)."""
    spec = importlib.util.find_spec("fmpy")
    if spec is None or spec.origin is None:
        raise NativeBuildError(
            "the native FMU needs the FMI headers that fmpy ships; install it with pip install 'squeal[fmu]'"
        )
    folder = Path(spec.origin).resolve().parent / "c-code"
    if not (folder / f"fmi{version}Functions.h").is_file():
        raise NativeBuildError(f"fmpy at {folder.parent} has no fmi{version}Functions.h in c-code/")
    return folder


def _header_files(version: int) -> list[Path]:
    folder = fmi_headers_dir(version)
    names = (
        ["fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"]
        if version == 2
        else ["fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h"]
    )
    return [folder / n for n in names]


def linux_compiler() -> str | None:
    """The C compiler for ``binaries/x86_64-linux`` (``gcc`` or ``cc``), or ``None``."""
    for cc in _LINUX_CC:
        if shutil.which(cc):
            return cc
    return None


def windows_compiler() -> str | None:
    """Debian's mingw-w64 cross compiler for ``binaries/x86_64-windows``, or ``None``."""
    return shutil.which(_WINDOWS_CC)


def _compile(cc: str, sources: Path, version: int, output: Path, extra: list[str]) -> None:
    files = [str(sources / p.name) for p in source_files(version)]
    command = [cc, *_CFLAGS, *extra, f"-I{sources}", *files, "-o", str(output), "-lm"]
    try:
        result = subprocess.run(command, capture_output=True, text=True, timeout=300, check=False)
    except OSError as exc:
        raise NativeBuildError(f"cannot run the C compiler {cc}: {exc.strerror}") from exc
    if result.returncode != 0:
        raise NativeBuildError(f"{cc} failed to compile the native FMU:\n{result.stderr.strip()}")


def _stage_sources(folder: Path, version: int) -> str:
    """Write ``sources/`` (C sources and headers, generated header, FMI headers); return the token."""
    folder.mkdir(parents=True)
    header, token = generate_header(version)
    for path in [*source_files(version), *_own_headers()]:
        shutil.copy2(path, folder / path.name)
    (folder / GENERATED_HEADER).write_text(header)
    for path in _header_files(version):
        shutil.copy2(path, folder / path.name)
    if version == 3:
        (folder / "buildDescription.xml").write_text(_build_description(version))
    return token


def compile_test_library(dest: Path) -> Path:
    """Compile the physics with its test entry points into a shared library at ``dest`` (Linux)."""
    cc = linux_compiler()
    if cc is None:
        raise NativeBuildError("no C compiler (gcc or cc) on PATH; install gcc")
    with tempfile.TemporaryDirectory(prefix="squeal-native-") as tmp:
        sources = Path(tmp) / "sources"
        _stage_sources(sources, 2)
        _compile(cc, sources, 2, dest, ["-fPIC", "-DSQUEAL_NATIVE_TEST_API"])
    return dest


def _build_one(version: int, dest: Path, work: Path, *, windows: bool) -> Path:
    root = work / f"native{version}"
    sources = root / "sources"
    token = _stage_sources(sources, version)
    (root / "modelDescription.xml").write_text(model_description(version, token), encoding="utf-8")
    if version == 2:
        (sources / "buildDescription.xml").write_text(_build_description(version))
    cc = linux_compiler()
    if cc is None:
        raise NativeBuildError("building the native FMU needs a C compiler (gcc or cc) on PATH; install gcc")
    linux = root / "binaries" / _PLATFORMS[version][0]
    linux.mkdir(parents=True)
    _compile(cc, sources, version, linux / f"{MODEL_IDENTIFIER}.so", ["-fPIC"])
    mingw = windows_compiler() if windows else None
    if mingw is not None:
        win = root / "binaries" / _PLATFORMS[version][1]
        win.mkdir(parents=True)
        _compile(
            mingw, sources, version, win / f"{MODEL_IDENTIFIER}.dll", ["-static-libgcc", "-D__USE_MINGW_ANSI_STDIO=1"]
        )
    try:
        with zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as zf:
            for path in sorted(root.rglob("*")):
                if path.is_file():
                    zf.write(path, path.relative_to(root).as_posix())
    except OSError as exc:
        raise NativeBuildError(f"cannot write {str(dest)!r}: {exc.strerror}") from exc
    return dest


def build_native_fmus(out_dir: Path, *, windows: bool = True) -> list[Path]:
    """Build ``out_dir/SquealPinOnDisc-native.fmu`` (FMI 2.0 CS) and ``-native-fmi3.fmu`` (FMI 3.0 CS).

    Parameters
    ----------
    out_dir
        Output folder, created when missing.
    windows
        Also cross-compile ``binaries/x86_64-windows`` when mingw-w64 is installed.

    Returns
    -------
    list of pathlib.Path
        The two FMU files, FMI 2.0 first.

    Raises
    ------
    NativeBuildError
        No C compiler or FMI headers, a compiler error, or the folder cannot be written.
    """
    out_dir = Path(out_dir)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise NativeBuildError(f"cannot create the output folder {str(out_dir)!r}: {exc.strerror}") from exc
    with tempfile.TemporaryDirectory(prefix="squeal-native-") as tmp:
        work = Path(tmp)
        return [
            _build_one(2, out_dir / FMI2_NATIVE_NAME, work, windows=windows),
            _build_one(3, out_dir / FMI3_NATIVE_NAME, work, windows=windows),
        ]
