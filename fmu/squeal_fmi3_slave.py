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
from typing import Any, NamedTuple

from pythonfmu3 import (
    Boolean,
    Dimension,
    Float64,
    Fmi3Causality,
    Fmi3Initial,
    Fmi3Slave,
    Fmi3Status,
    Fmi3Variability,
    Int32,
    String,
    UInt64,
)

from fmu.slave_support import (
    Lifecycle,
    SlaveGuards,
    StepFailure,
    classify,
    describe,
    has_squeal_wrapper,
    load_unit,
    model_version,
)
from fmu.variables import BASE_VARIABLES, FMI3_ARRAYS, TRANSIENT_VARIABLES, VariableSpec

_STRUCTURAL = ("nx", "nz")


class StepResult(NamedTuple):
    """pythonfmu3's ``Fmi3StepResult`` and the FMU's time, which squeal's wrapper reports as ``lastSuccessfulTime``."""

    status: int = Fmi3Status.ok
    eventHandlingNeeded: bool = False  # noqa: N815 (pythonfmu3's attribute names)
    terminateSimulation: bool = False  # noqa: N815 (pythonfmu3's attribute names)
    earlyReturn: bool = False  # noqa: N815 (pythonfmu3's attribute names)
    lastSuccessfulTime: float = 0.0  # noqa: N815 (read by squeal's wrapper)


class _WholeStartFloat64(Float64):
    """A Float64 array variable whose start attribute lists every element (never cut)."""

    def get_start_str(self, value: Any, formatter: Any) -> str:
        if len(self.dimensions) > 0:
            return " ".join(formatter(v) for v in value)
        return str(formatter(value))


class SquealPinOnDisc(SlaveGuards, Fmi3Slave):
    """Pin-on-disc squeal model (Magnier, Brunel & Dufrénoy 2014): complex modes, lock-in, time response.

    The state-machine guards, initialisation, termination and FMU state are :class:`fmu.slave_support.SlaveGuards`.
    """

    FMI_PREFIX = "fmi3"
    ERROR_STATUS = Fmi3Status.error
    SET_STATE_FUNCTION = "fmi3SetFMUState"

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.author = "squeal project"
        self.description = (
            "Pin-on-disc friction-induced vibration model with heterogeneous contact stiffness (Magnier, Brunel & "
            "Dufrénoy 2014): complex modes, mode lock-in and the linearised time response for mu and u inputs"
        )
        self.version = model_version(kwargs.get("resources"))  # the build's version, also in an importer's Python
        self.unit = load_unit(fmi3=True, resources=kwargs.get("resources"))  # ImportError (fatal: no instance)
        self.raises_errors = has_squeal_wrapper(kwargs.get("resources"))
        self.lifecycle = Lifecycle()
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
        for spec in BASE_VARIABLES:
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
        for spec in TRANSIENT_VARIABLES:  # after the arrays: the earlier value references stay
            self.register_variable(self._variable(spec), nested=False)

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
            variability = (
                Fmi3Variability.discrete if spec.kind in ("Boolean", "Integer") else Fmi3Variability.continuous
            )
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
        """Whether values may be set now, one per element of the variables ``vrs`` (fmi3Error otherwise)."""
        if not self._allowed("set"):
            return False
        expected = sum(getattr(self.vars[vr], "size", lambda _: 1)(self.vars) for vr in vrs)
        if len(values) != expected:
            self._fail(f"the variables {list(vrs)} hold {expected} values, but nValues = {len(values)}")
            return False  # stock wrapper: logged, nothing stored
        return True

    def _zeros(self, vrs: Sequence[int], zero: Any) -> list[Any]:
        """As many ``zero`` values as the variables ``vrs`` hold (unknown references count 1)."""
        count = 0
        for vr in vrs:
            variable = self.vars.get(vr)
            count += 1 if variable is None else self._guard("size", lambda v=variable: v.size(self.vars), 1)
        return [zero] * count

    def set_float64(self, vrs: list[int], values: list[float]) -> None:
        """Check the value count, then store (pythonfmu3)."""
        if self._count_matches(vrs, values):
            self._guard("fmi3SetFloat64", lambda: super(SquealPinOnDisc, self).set_float64(vrs, values))

    def set_int32(self, vrs: list[int], values: list[int]) -> None:
        """Check the value count, then store (pythonfmu3)."""
        if self._count_matches(vrs, values):
            self._guard("fmi3SetInt32", lambda: super(SquealPinOnDisc, self).set_int32(vrs, values))

    def set_uint64(self, vrs: list[int], values: list[int]) -> None:
        """Check the value count, then store (pythonfmu3)."""
        if self._count_matches(vrs, values):
            self._guard("fmi3SetUInt64", lambda: super(SquealPinOnDisc, self).set_uint64(vrs, values))

    def set_boolean(self, vrs: list[int], values: list[bool]) -> None:
        """Check the value count, then store (pythonfmu3)."""
        if self._count_matches(vrs, values):
            self._guard("fmi3SetBoolean", lambda: super(SquealPinOnDisc, self).set_boolean(vrs, values))

    def set_string(self, vrs: list[int], values: list[str]) -> None:
        """Check the value count, then store (pythonfmu3)."""
        if self._count_matches(vrs, values):
            self._guard("fmi3SetString", lambda: super(SquealPinOnDisc, self).set_string(vrs, values))

    def get_float64(self, vrs: list[int]) -> list[float]:
        """pythonfmu3's, guarded (:meth:`_guard`)."""
        values: list[float] = self._guard(
            "fmi3GetFloat64", lambda: super(SquealPinOnDisc, self).get_float64(vrs), self._zeros(vrs, 0.0)
        )
        return values

    def get_int32(self, vrs: list[int]) -> list[int]:
        """pythonfmu3's, guarded (:meth:`_guard`)."""
        values: list[int] = self._guard(
            "fmi3GetInt32", lambda: super(SquealPinOnDisc, self).get_int32(vrs), self._zeros(vrs, 0)
        )
        return values

    def get_uint64(self, vrs: list[int]) -> list[int]:
        """pythonfmu3's, guarded (:meth:`_guard`)."""
        values: list[int] = self._guard(
            "fmi3GetUInt64", lambda: super(SquealPinOnDisc, self).get_uint64(vrs), self._zeros(vrs, 0)
        )
        return values

    def get_boolean(self, vrs: list[int]) -> list[bool]:
        """pythonfmu3's, guarded (:meth:`_guard`)."""
        values: list[bool] = self._guard(
            "fmi3GetBoolean", lambda: super(SquealPinOnDisc, self).get_boolean(vrs), self._zeros(vrs, False)
        )
        return values

    def get_string(self, vrs: list[int]) -> list[str]:
        """pythonfmu3's, guarded (:meth:`_guard`)."""
        values: list[str] = self._guard(
            "fmi3GetString", lambda: super(SquealPinOnDisc, self).get_string(vrs), self._zeros(vrs, "")
        )
        return values

    def setup_experiment(self, start_time: float) -> None:
        """The start time (squeal's wrapper passes ``fmi3EnterInitializationMode``'s ``startTime`` just before it).

        Out of order, ``enter_initialization_mode`` reports the error that follows.
        """
        if self.lifecycle.check("setupExperiment") is None:
            self.unit.start_at(start_time)

    def _step_failed(self, status: int, message: str) -> StepResult:
        self.log(f"{self.instance_name}: {message}", status)
        return StepResult(status=status, lastSuccessfulTime=self.unit.time)

    def do_step(self, current_time: float, step_size: float) -> StepResult:
        """One communication step; fmi3Discard or fmi3Error (reason logged) when it fails.

        Never raises: a raised error would leave ``lastSuccessfulTime`` unset in the wrapper.
        """
        problem = self.lifecycle.check("doStep")
        if problem is not None:
            return self._step_failed(Fmi3Status.error, f"fmi3DoStep: {problem}")
        try:
            self.unit.step(current_time, step_size)
        except Exception as exc:  # every failure must reach the importer as a status, never as a crash
            kind, message = classify(exc)
            status = Fmi3Status.error if kind == StepFailure.ERROR else Fmi3Status.discard
            return self._step_failed(status, f"doStep at t = {current_time:g} s failed: {message}")
        return StepResult(lastSuccessfulTime=self.unit.time)
