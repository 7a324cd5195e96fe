"""FMI 3.0 co-simulation slave of the squeal pin-on-disc model (pythonfmu3; built by ``fmu.build``).

The same unit as the FMI 2.0 slave (:class:`fmu.adapter.SquealUnit`), plus arrays: the
cell field ``cell_young_modulus_pa`` (``nz x nx`` Pa, a parameter) and the column stiffness
``column_stiffness_n_per_m`` (``nx`` N/m, a calculated parameter), whose dimensions are the
structural parameters ``nz`` and ``nx``.

Two pythonfmu3 0.3 traps are avoided here: its default array setter calls
``np.reshape(..., newshape=...)``, removed in numpy 2.4 (our arrays have their own
setters), and it cuts an array's start attribute longer than 1000 characters to one
character (our field variable writes its whole start).

Statuses as in the FMI 2.0 slave (docs/fmu.md, "Status codes"): with squeal's wrapper build
(:mod:`fmu.wrapper`) a bad parameter makes ``fmi3ExitInitializationMode`` return ``fmi3Error``,
a parameter set after initialisation or a ``Get*``/``Set*`` value count that does not match
returns ``fmi3Error``, and a step whose inputs have no analysis returns ``fmi3Discard``
(outputs kept, ``terminateSimulation`` false). The module imports without numpy and scipy.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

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

from fmu.slave_support import (
    FmuCallError,
    StepFailure,
    classify,
    describe,
    has_squeal_wrapper,
    load_unit,
    model_version,
)
from fmu.variables import FMI3_ARRAYS, VARIABLES, VariableSpec

_STRUCTURAL = ("nx", "nz")


class _WholeStartFloat64(Float64):
    """A Float64 array variable whose start attribute lists every element (never cut)."""

    def get_start_str(self, value: Any, formatter: Any) -> str:
        if len(self.dimensions) > 0:
            return " ".join(formatter(v) for v in value)
        return str(formatter(value))


class SquealPinOnDisc(Fmi3Slave):
    """Pin-on-disc squeal model (Magnier, Brunel & Dufrénoy 2014): complex modes, lock-in, time response."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.author = "squeal project"
        self.description = (
            "Pin-on-disc friction-induced vibration model with heterogeneous contact stiffness (Magnier, Brunel & "
            "Dufrénoy 2014): complex modes, mode lock-in and the linearised time response for mu and u inputs"
        )
        self.version = model_version(kwargs.get("resources"))  # the build's version, also in an importer's Python
        self.unit = load_unit(fmi3=True)  # ImportError (fatal: no instance) naming what is missing
        self.raises_errors = has_squeal_wrapper(kwargs.get("resources"))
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
                setter=self._setter(field.name, self.unit.set_field_array),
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

    def _fail(self, message: str) -> None:
        """Report an error: as fmi3Error (squeal's wrapper), or only in the log (stock wrapper)."""
        if self.raises_errors:
            raise FmuCallError(f"{self.instance_name}: {message}")
        self.log(f"{self.instance_name}: {message}", Fmi3Status.error)

    def _setter(self, name: str, store: Any) -> Any:
        def setter(value: Any) -> None:
            try:
                store(value)
            except Exception as exc:  # every failure must reach the importer as a status, never as a crash
                self._fail(f"cannot set {name}: {describe(exc)}")

        return setter

    def _variable(self, spec: VariableSpec) -> Any:
        unit = self.unit

        def getter(name: str = spec.name) -> Any:
            return unit.get(name)

        def int_getter(name: str = spec.name) -> int:
            return int(unit.get(name))

        setter = self._setter(spec.name, lambda value, name=spec.name: unit.set(name, value))

        def store_int(value: Any, name: str = spec.name) -> None:
            unit.set(name, int(getattr(value, "value", value)))

        int_setter = self._setter(spec.name, store_int)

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

    def _count_matches(self, vrs: Sequence[int], values: Sequence[Any]) -> bool:
        """Whether ``values`` has one value per element of the variables ``vrs`` (fmi3Error otherwise)."""
        expected = sum(getattr(self.vars[vr], "size", lambda _: 1)(self.vars) for vr in vrs)
        if len(values) != expected:
            self._fail(f"the variables {list(vrs)} hold {expected} values, but nValues = {len(values)}")
            return False  # stock wrapper: logged, nothing stored
        return True

    def set_float64(self, vrs: list[int], values: list[float]) -> None:
        """Check the value count, then store (pythonfmu3)."""
        if self._count_matches(vrs, values):
            super().set_float64(vrs, values)

    def set_int32(self, vrs: list[int], values: list[int]) -> None:
        """Check the value count, then store (pythonfmu3)."""
        if self._count_matches(vrs, values):
            super().set_int32(vrs, values)

    def set_uint64(self, vrs: list[int], values: list[int]) -> None:
        """Check the value count, then store (pythonfmu3)."""
        if self._count_matches(vrs, values):
            super().set_uint64(vrs, values)

    def set_boolean(self, vrs: list[int], values: list[bool]) -> None:
        """Check the value count, then store (pythonfmu3)."""
        if self._count_matches(vrs, values):
            super().set_boolean(vrs, values)

    def set_string(self, vrs: list[int], values: list[str]) -> None:
        """Check the value count, then store (pythonfmu3)."""
        if self._count_matches(vrs, values):
            super().set_string(vrs, values)

    def exit_initialization_mode(self) -> None:
        """Build the model from the parameters and analyse the initial inputs; fmi3Error for a bad parameter."""
        try:
            self.unit.initialise()
        except Exception as exc:  # every failure must reach the importer as a status, never as a crash
            self._fail(f"initialisation failed: {describe(exc)}")

    def do_step(self, current_time: float, step_size: float) -> Fmi3StepResult:
        """One communication step; fmi3Discard (reason logged) or fmi3Error when it fails."""
        try:
            self.unit.step(current_time, step_size)
        except Exception as exc:  # every failure must reach the importer as a status, never as a crash
            kind, message = classify(exc)
            message = f"doStep at t = {current_time:g} s failed: {message}"
            if kind == StepFailure.ERROR:
                self._fail(message)
                return Fmi3StepResult(status=Fmi3Status.error)
            self.log(f"{self.instance_name}: {message}", Fmi3Status.discard)
            return Fmi3StepResult(status=Fmi3Status.discard)
        return Fmi3StepResult()

    def _get_fmu_state(self) -> dict[str, Any]:
        state: dict[str, Any] = self.unit.snapshot()
        return state

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        self.unit.restore(state)
