"""FMI 2.0 co-simulation slave of the squeal pin-on-disc model (pythonfmu; built by ``fmu.build``).

A thin adapter: the variables of :mod:`fmu.variables` are registered with getters and
setters onto one :class:`fmu.adapter.SquealUnit`, which calls :mod:`squeal_model`.
Errors of the model become an FMI status and a log message:

- bad parameters are logged (status ``fmi2Error``) by ``fmi2ExitInitializationMode``, and
  every ``fmi2DoStep`` then fails with the same reason. Raising instead would make pythonfmu
  report ``fmi2Fatal``, after which its wrapper crashes the importer in ``fmi2FreeInstance``;
- a step whose inputs have no analysis (``mu < 0``, total lift-off...) logs the reason
  with status ``fmi2Error`` and ends with ``fmi2Discard``, the only non-fatal failure
  status pythonfmu lets ``doStep`` return.
"""

from __future__ import annotations

import sys
from typing import Any
from xml.etree.ElementTree import Element, SubElement


def _missing_module_message(exc: ImportError) -> str:
    """Say which module is missing and what the FMU needs from the importing Python."""
    package = (exc.name or "a module").split(".")[0]
    return (
        f"SquealPinOnDisc FMU: cannot import {package!r} ({exc}). The FMU runs in the "
        f"importer's Python ({sys.executable}, Python {sys.version.split()[0]}), which needs numpy and scipy "
        "(python -m pip install numpy scipy); squeal_model and fmu travel in the FMU's resources folder."
    )


try:
    from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real, String
    from pythonfmu.enums import Fmi2Initial, Fmi2Status

    from fmu.adapter import SquealUnit
    from fmu.variables import VARIABLES, VariableSpec
    from squeal_model import SquealError
except ImportError as _exc:
    raise ImportError(_missing_module_message(_exc)) from _exc

_TYPES = {"Real": Real, "Integer": Integer, "Boolean": Boolean, "String": String}


def _describe(exc: Exception) -> str:
    """The model's own message for its errors; the type too for anything unexpected."""
    return str(exc) if isinstance(exc, SquealError) else f"internal error {type(exc).__name__}: {exc}"


class SquealPinOnDisc(Fmi2Slave):
    """Pin-on-disc squeal model (Magnier, Brunel & Dufrénoy 2014): complex modes, lock-in, time response."""

    author = "squeal project"
    description = (
        "Pin-on-disc friction-induced vibration model with heterogeneous contact stiffness (Magnier, Brunel & "
        "Dufrénoy 2014): complex modes, mode lock-in and the linearised time response for mu and u inputs"
    )
    version = "0.1.0"

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.unit = SquealUnit(fmi3=False)
        for spec in VARIABLES:
            self.register_variable(self._variable(spec), nested=False)

    def _variable(self, spec: VariableSpec) -> Any:
        unit = self.unit

        def getter(name: str = spec.name) -> Any:
            return unit.get(name)

        def setter(value: Any, name: str = spec.name) -> None:
            unit.set(name, value)

        if spec.causality == "output":
            variability = Fmi2Variability.discrete if spec.kind == "Boolean" else Fmi2Variability.continuous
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

    def exit_initialization_mode(self) -> None:
        """Build the model from the parameters and analyse the initial inputs.

        A bad parameter is logged with status error here and fails every ``doStep``: raising would
        make pythonfmu report fmiFatal, after which its wrapper crashes in ``fmiFreeInstance``.
        """
        try:
            self.unit.initialise()
        except Exception as exc:  # every failure must reach the importer as a status, never as a crash
            self.log(f"{self.instance_name}: initialisation failed: {_describe(exc)}", Fmi2Status.error)

    def do_step(self, current_time: float, step_size: float) -> bool:
        """One communication step; ``False`` (fmi2Discard) with a logged reason when it fails."""
        try:
            self.unit.step(current_time, step_size)
        except Exception as exc:  # every failure must reach the importer as a status, never as a crash
            self.log(
                f"{self.instance_name}: doStep at t = {current_time:g} s failed: {_describe(exc)}", Fmi2Status.error
            )
            return False
        return True

    def _get_fmu_state(self) -> dict[str, Any]:
        return self.unit.snapshot()

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        self.unit.restore(state)
