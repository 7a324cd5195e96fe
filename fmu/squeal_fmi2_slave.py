"""FMI 2.0 co-simulation slave of the squeal pin-on-disc model (pythonfmu; built by ``fmu.build``).

A thin adapter: the variables of :mod:`fmu.variables` are registered with getters and
setters onto one :class:`fmu.adapter.SquealUnit`, which calls :mod:`squeal_model`. The
module imports without numpy and scipy; a missing module fails ``fmi2Instantiate`` with a
message naming the Python searched (:mod:`fmu.slave_support`).

Statuses (docs/fmu.md, "Status codes"), with squeal's wrapper build (:mod:`fmu.wrapper`),
which returns ``fmi2Error`` for an exception raised here:

- a bad parameter: ``fmi2ExitInitializationMode`` returns ``fmi2Error``; every ``fmi2DoStep``
  then returns ``fmi2Error`` with the same reason;
- a parameter set after initialisation: ``fmi2Error``, the value unchanged;
- a step whose inputs have no analysis (``mu < 0``, total lift-off) or whose growth overflows:
  ``fmi2Discard`` with the reason logged, outputs kept, not terminated.

With the stock wrapper (the build warns) every raised exception would be ``fmi2Fatal`` and
crash ``fmi2FreeInstance``, so the slave then only logs those errors.
"""

from __future__ import annotations

from typing import Any
from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real, String
from pythonfmu.enums import Fmi2Initial, Fmi2Status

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
from fmu.variables import VARIABLES, VariableSpec

_TYPES = {"Real": Real, "Integer": Integer, "Boolean": Boolean, "String": String}


class SquealPinOnDisc(SlaveGuards, Fmi2Slave):
    """Pin-on-disc squeal model (Magnier, Brunel & Dufrénoy 2014): complex modes, lock-in, time response.

    The state-machine guards, initialisation, termination and FMU state are :class:`fmu.slave_support.SlaveGuards`.
    """

    FMI_PREFIX = "fmi2"
    ERROR_STATUS = Fmi2Status.error
    SET_STATE_FUNCTION = "fmi2SetFMUstate"

    author = "squeal project"
    description = (
        "Pin-on-disc friction-induced vibration model with heterogeneous contact stiffness (Magnier, Brunel & "
        "Dufrénoy 2014): complex modes, mode lock-in and the linearised time response for mu and u inputs"
    )
    version = model_version()

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.version = model_version(kwargs.get("resources"))  # the build's version, also in an importer's Python
        self.unit = load_unit(fmi3=False, resources=kwargs.get("resources"))  # ImportError (fatal: no instance)
        self.raises_errors = has_squeal_wrapper(kwargs.get("resources"))
        self.lifecycle = Lifecycle()
        for spec in VARIABLES:
            self.register_variable(self._variable(spec), nested=False)

    def _variable(self, spec: VariableSpec) -> Any:
        unit = self.unit

        def getter(name: str = spec.name) -> Any:
            return unit.get(name)

        def setter(value: Any, name: str = spec.name) -> None:
            try:
                unit.set(name, value)
            except Exception as exc:  # every failure must reach the importer as a status, never as a crash
                self._fail(f"cannot set {name}: {describe(exc)}")

        if spec.causality == "output":
            variability = (
                Fmi2Variability.discrete if spec.kind in ("Boolean", "Integer") else Fmi2Variability.continuous
            )
            return _TYPES[spec.kind](
                spec.name,
                causality=Fmi2Causality.output,
                variability=variability,
                initial=Fmi2Initial.calculated,
                description=spec.description,
                getter=getter,
            )
        if spec.causality == "input":
            return _TYPES[spec.kind](
                spec.name,
                causality=Fmi2Causality.input,
                variability=Fmi2Variability.continuous,
                description=spec.description,
                getter=getter,
                setter=setter,
            )
        return _TYPES[spec.kind](
            spec.name,
            causality=Fmi2Causality.parameter,
            variability=Fmi2Variability.fixed,
            initial=Fmi2Initial.exact,
            description=spec.description,
            getter=getter,
            setter=setter,
        )

    def to_xml(self, model_options: dict[str, str] | None = None) -> Element:
        """The model description, with the ``InitialUnknowns`` that pythonfmu leaves out (FMI 2.0 section 2.2.8)."""
        root: Element = super().to_xml(model_options or {})
        structure = root.find("ModelStructure")
        assert structure is not None
        unknowns = SubElement(structure, "InitialUnknowns")
        for index, variable in enumerate(self.vars.values(), start=1):
            if variable.causality == Fmi2Causality.output:
                SubElement(unknowns, "Unknown", attrib={"index": str(index)})
        return root

    def setup_experiment(self, start_time: float) -> None:
        """The start time: the time of the first doStep."""
        if self._allowed("setupExperiment"):
            self.unit.start_at(start_time)

    def do_step(self, current_time: float, step_size: float) -> bool:
        """One communication step; ``False`` (fmi2Discard, reason logged) or fmi2Error when it fails."""
        if not self._allowed("doStep"):
            return False  # stock wrapper: logged as an error, reported as Discard
        try:
            self.unit.step(current_time, step_size)
        except Exception as exc:  # every failure must reach the importer as a status, never as a crash
            kind, message = classify(exc)
            message = f"doStep at t = {current_time:g} s failed: {message}"
            if kind == StepFailure.ERROR:
                self._fail(message)  # squeal's wrapper: fmi2Error; the stock one: logged, reported as Discard
            else:
                self.log(f"{self.instance_name}: {message}", Fmi2Status.discard)
            return False
        return True

    def set_real(self, vrs: list[int], values: list[float]) -> None:
        """Store values, unless the instance is terminated (pythonfmu)."""
        self._guarded_set("fmi2SetReal", lambda: super(SquealPinOnDisc, self).set_real(vrs, values))

    def set_integer(self, vrs: list[int], values: list[int]) -> None:
        """Store values, unless the instance is terminated (pythonfmu)."""
        self._guarded_set("fmi2SetInteger", lambda: super(SquealPinOnDisc, self).set_integer(vrs, values))

    def set_boolean(self, vrs: list[int], values: list[bool]) -> None:
        """Store values, unless the instance is terminated (pythonfmu)."""
        self._guarded_set("fmi2SetBoolean", lambda: super(SquealPinOnDisc, self).set_boolean(vrs, values))

    def set_string(self, vrs: list[int], values: list[str]) -> None:
        """Store values, unless the instance is terminated (pythonfmu)."""
        self._guarded_set("fmi2SetString", lambda: super(SquealPinOnDisc, self).set_string(vrs, values))

    def get_real(self, vrs: list[int]) -> list[float]:
        """pythonfmu's, guarded (:meth:`_guard`)."""
        values: list[float] = self._guard(
            "fmi2GetReal", lambda: super(SquealPinOnDisc, self).get_real(vrs), [0.0] * len(vrs)
        )
        return values

    def get_integer(self, vrs: list[int]) -> list[int]:
        """pythonfmu's, guarded (:meth:`_guard`)."""
        values: list[int] = self._guard(
            "fmi2GetInteger", lambda: super(SquealPinOnDisc, self).get_integer(vrs), [0] * len(vrs)
        )
        return values

    def get_boolean(self, vrs: list[int]) -> list[bool]:
        """pythonfmu's, guarded (:meth:`_guard`)."""
        values: list[bool] = self._guard(
            "fmi2GetBoolean", lambda: super(SquealPinOnDisc, self).get_boolean(vrs), [False] * len(vrs)
        )
        return values

    def get_string(self, vrs: list[int]) -> list[str]:
        """pythonfmu's, guarded (:meth:`_guard`)."""
        values: list[str] = self._guard(
            "fmi2GetString", lambda: super(SquealPinOnDisc, self).get_string(vrs), [""] * len(vrs)
        )
        return values
