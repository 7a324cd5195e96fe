"""FMI 3.0 co-simulation slave of the squeal pin-on-disc model (pythonfmu3; built by ``fmu.build``).

The same unit as the FMI 2.0 slave (:class:`fmu.adapter.SquealUnit`), plus arrays: the
cell field ``cell_young_modulus_pa`` (``nz x nx`` Pa, a parameter) and the column stiffness
``column_stiffness_n_per_m`` (``nx`` N/m, a calculated parameter), whose dimensions are the
structural parameters ``nz`` and ``nx``.

Two pythonfmu3 0.3 traps are avoided here: its default array setter calls
``np.reshape(..., newshape=...)``, removed in numpy 2.4 (our arrays have their own
setters), and it cuts an array's start attribute longer than 1000 characters to one
character (our field variable writes its whole start).

Errors: bad parameters are logged (status error) by ``fmi3ExitInitializationMode`` and
every ``fmi3DoStep`` then returns ``fmi3Error`` with the same reason (raising would make
pythonfmu3 report ``fmi3Fatal``); a failed step returns ``fmi3Error`` with the reason logged.
"""

from __future__ import annotations

import sys
from typing import Any


def _missing_module_message(exc: ImportError) -> str:
    """Say which module is missing and what the FMU needs from the importing Python."""
    package = (exc.name or "a module").split(".")[0]
    return (
        f"SquealPinOnDisc FMU: cannot import {package!r} ({exc}). The FMU runs in the "
        f"importer's Python ({sys.executable}, Python {sys.version.split()[0]}), which needs numpy and scipy "
        "(python -m pip install numpy scipy); squeal_model and fmu travel in the FMU's resources folder."
    )


try:
    from pythonfmu3 import (
        Boolean,
        Dimension,
        Float64,
        Fmi3Causality,
        Fmi3Initial,
        Fmi3Slave,
        Fmi3Status,
        Fmi3StepResult,
        Fmi3Variability,
        Int32,
        String,
        UInt64,
    )

    from fmu.adapter import SquealUnit
    from fmu.variables import FMI3_ARRAYS, VARIABLES, VariableSpec
    from squeal_model import SquealError
except ImportError as _exc:
    raise ImportError(_missing_module_message(_exc)) from _exc

_STRUCTURAL = ("nx", "nz")


class _WholeStartFloat64(Float64):
    """A Float64 array variable whose start attribute lists every element (never cut)."""

    def get_start_str(self, value: Any, formatter: Any) -> str:
        if len(self.dimensions) > 0:
            return " ".join(formatter(v) for v in value)
        return str(formatter(value))


def _describe(exc: Exception) -> str:
    """The model's own message for its errors; the type too for anything unexpected."""
    return str(exc) if isinstance(exc, SquealError) else f"internal error {type(exc).__name__}: {exc}"


class SquealPinOnDisc(Fmi3Slave):
    """Pin-on-disc squeal model (Magnier, Brunel & Dufrénoy 2014): complex modes, lock-in, time response."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.author = "squeal project"
        self.description = (
            "Pin-on-disc friction-induced vibration model with heterogeneous contact stiffness (Magnier, Brunel & "
            "Dufrénoy 2014): complex modes, mode lock-in and the linearised time response for mu and u inputs"
        )
        self.version = "0.1.0"
        self.unit = SquealUnit(fmi3=True)
        self.time = 0.0
        self.register_variable(
            Float64(
                "time",
                causality=Fmi3Causality.independent,
                variability=Fmi3Variability.continuous,
                description="simulation time (s)",
                getter=lambda: self.unit.time,
            ),
            nested=False,
        )
        refs: dict[str, int] = {}
        for spec in VARIABLES:
            variable = self._variable(spec)
            self.register_variable(variable, nested=False)
            refs[spec.name] = variable.value_reference
        field, columns = FMI3_ARRAYS
        self.register_variable(
            _WholeStartFloat64(
                field.name,
                causality=Fmi3Causality.parameter,
                variability=Fmi3Variability.fixed,
                initial=Fmi3Initial.exact,
                description=field.description,
                dimensions=[Dimension(valueReference=str(refs["nz"])), Dimension(valueReference=str(refs["nx"]))],
                getter=self.unit.get_field_array,
                setter=self.unit.set_field_array,
            ),
            nested=False,
        )
        self.register_variable(
            Float64(
                columns.name,
                causality=Fmi3Causality.calculatedParameter,
                variability=Fmi3Variability.fixed,
                initial=Fmi3Initial.calculated,
                description=columns.description,
                dimensions=[Dimension(valueReference=str(refs["nx"]))],
                getter=self.unit.get_column_stiffness,
            ),
            nested=False,
        )

    def _variable(self, spec: VariableSpec) -> Any:
        unit = self.unit

        def getter(name: str = spec.name) -> Any:
            return unit.get(name)

        def setter(value: Any, name: str = spec.name) -> None:
            unit.set(name, value)

        def int_getter(name: str = spec.name) -> int:
            return int(unit.get(name))

        def int_setter(value: Any, name: str = spec.name) -> None:
            unit.set(name, int(getattr(value, "value", value)))

        if spec.name in _STRUCTURAL:
            return UInt64(
                spec.name,
                causality=Fmi3Causality.structuralParameter,
                variability=Fmi3Variability.fixed,
                initial=Fmi3Initial.exact,
                description=spec.description,
                getter=int_getter,
                setter=int_setter,
            )
        kind = {"Real": Float64, "Integer": Int32, "Boolean": Boolean, "String": String}[spec.kind]
        if spec.causality == "output":
            variability = Fmi3Variability.discrete if spec.kind == "Boolean" else Fmi3Variability.continuous
            return kind(
                spec.name,
                causality=Fmi3Causality.output,
                variability=variability,
                initial=Fmi3Initial.calculated,
                description=spec.description,
                getter=getter,
            )
        if spec.causality == "input":
            return kind(
                spec.name,
                causality=Fmi3Causality.input,
                variability=Fmi3Variability.continuous,
                description=spec.description,
                getter=getter,
                setter=setter,
            )
        return kind(
            spec.name,
            causality=Fmi3Causality.parameter,
            variability=Fmi3Variability.fixed,
            initial=Fmi3Initial.exact,
            description=spec.description,
            getter=getter,
            setter=setter,
        )

    def exit_initialization_mode(self) -> None:
        """Build the model from the parameters and analyse the initial inputs.

        A bad parameter is logged with status error here and fails every ``doStep``: raising would
        make pythonfmu report fmiFatal, after which its wrapper crashes in ``fmiFreeInstance``.
        """
        try:
            self.unit.initialise()
        except Exception as exc:  # every failure must reach the importer as a status, never as a crash
            self.log(f"{self.instance_name}: initialisation failed: {_describe(exc)}", Fmi3Status.error)

    def do_step(self, current_time: float, step_size: float) -> Fmi3StepResult:
        """One communication step; fmi3Error with a logged reason when it fails."""
        try:
            self.unit.step(current_time, step_size)
        except Exception as exc:  # every failure must reach the importer as a status, never as a crash
            self.log(
                f"{self.instance_name}: doStep at t = {current_time:g} s failed: {_describe(exc)}", Fmi3Status.error
            )
            return Fmi3StepResult(status=Fmi3Status.error)
        return Fmi3StepResult()

    def _get_fmu_state(self) -> dict[str, Any]:
        return self.unit.snapshot()

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        self.unit.restore(state)
