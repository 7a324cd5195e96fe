"""The co-simulation unit shared by the FMI 2.0 and FMI 3.0 slaves.

:class:`SquealUnit` holds the FMU's variable values, builds the core objects when
initialisation ends and advances one communication step at a time. All physics comes
from :mod:`squeal_model`: the outputs are those of :func:`squeal_model.analyse` for the
current inputs (the same numbers, computed by its parts: the static equilibrium of
:meth:`squeal_model.transient.TransientSystem.static_equilibrium`, warm-started from the last
step's run of columns, and :func:`squeal_model.modes.complex_modes_batch` of its stiffness),
and the time response is the core's linearised response
(:mod:`squeal_model.response`: ``x' = A x`` with ``A = [[0, I], [-M^-1 K, -M^-1 C]]``,
the damping ``C`` of spec section 10 zero unless a damping ratio is set), propagated
exactly over a step by ``expm(A dt)``. ``A`` is re-linearised whenever an input
changes; the transition matrices are cached per ``(mu, u, dt)``. The response is
linear, so its size is arbitrary: when ``|y_d|`` or ``|y_p|`` would exceed
``response_limit_m`` the state is scaled down to that limit and ``response_saturated``
is set (inside lock-in it would otherwise grow without bound and overflow); a step
whose exponential itself overflows fails with :class:`ResponseOverflowError`.

With ``response_model = 'nonlinear'`` (the default) the time response is instead the
core's nonlinear transient (:mod:`squeal_model.transient`, spec section 15): the state
``(q, q')`` and its run of spring columns in contact start at the static equilibrium of the
initial inputs plus ``initial_disc_displacement_m`` and are carried from step to step by
:func:`squeal_model.transient.advance_transient` with the master's ``mu`` and ``u`` held over
the step (exact, kink to kink: no step-size error). The displacement outputs are about the
static equilibrium of the current inputs. A state that is not finite after a step fails
that step (:class:`ResponseOverflowError`); ``response_saturated`` stays false.

The unit never logs nor knows FMI statuses: it raises :class:`squeal_model.SquealError`
subclasses, which the slaves turn into an FMI status and a log message.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections import OrderedDict
from typing import Any

import numpy as np

from squeal_model import (
    PRESETS,
    EquilibriumBatch,
    FieldShapeError,
    InvalidParameterError,
    ModelParams,
    SquealError,
    column_stiffness,
    homogeneous_field,
    make_params,
)
from squeal_model._checks import non_negative_real, real, whole
from squeal_model.field_source import ArrayField, FileField, PatchField
from squeal_model.modes import DEFAULT_INSTABILITY_TOLERANCE, ModesBatch, complex_modes_batch, validate_tolerance
from squeal_model.response import state_matrix, transition_matrix
from squeal_model.transient import TransientState, TransientSystem, advance_transient

from ._blas import single_threaded_blas
from .variables import ALL_OUTPUTS, INPUTS, MAX_CELLS

__all__ = [
    "MAX_CELLS",
    "STATE_FORMAT",
    "TIME_TOLERANCE",
    "FmuStateError",
    "ResponseOverflowError",
    "SquealUnit",
    "check_step",
]

_MODEL_NAMES = ModelParams.names()
_EXPM_CACHE_SIZE = 256
_DEFAULTS: dict[str, Any] = {
    "preset": "paper",
    "field_file": "",
    "field_sigma_pa": 0.0,
    "field_patch_m": 1.5e-3,
    "field_seed": 0,
    "instability_tolerance": DEFAULT_INSTABILITY_TOLERANCE,
    "initial_disc_displacement_m": 1e-6,
    "response_limit_m": 1.0,
    "response_model": "nonlinear",
    "mu": 0.3,
}
#: The values of the parameter ``response_model``.
RESPONSE_MODELS = ("linear", "nonlinear")
_INPUT_NAMES = frozenset(v.name for v in INPUTS)
_ZERO_OUTPUTS: dict[str, float | bool] = {
    v.name: (False if v.kind == "Boolean" else 0 if v.kind == "Integer" else 0.0) for v in ALL_OUTPUTS
}


class FmuStateError(SquealError, RuntimeError):
    """The unit was called in a state where the call is not allowed (e.g. a step before initialisation)."""


class ResponseOverflowError(SquealError, ArithmeticError):
    """One communication step is so long that the growth of the time response overflows a float."""


#: How far (relative) a communication point may be from the FMU's time: the master's round-off.
TIME_TOLERANCE = 1e-9


def check_step(time: float, current_time: float, step_size: float) -> None:
    """Raise :class:`FmuStateError` unless ``step_size`` is finite and > 0 and ``current_time`` is ``time``.

    ``current_time`` may differ from ``time`` by a relative :data:`TIME_TOLERANCE` (the master's
    round-off of a sum of steps). The native FMUs check the same with the same words.
    """
    if not (math.isfinite(step_size) and step_size > 0):
        raise FmuStateError(f"communication step size must be finite and > 0, got {step_size:g} s")
    if not abs(current_time - time) <= TIME_TOLERANCE * max(abs(time), abs(current_time)):
        raise FmuStateError(
            f"currentCommunicationPoint {current_time:.17g} s is not the FMU's current time {time:g} s "
            "(the end of the last successful step; a discarded or failed step does not advance it)"
        )


class SquealUnit:
    """State and behaviour of one FMU instance.

    Parameters
    ----------
    fmi3
        ``True`` for the FMI 3.0 unit, which also takes the ``(nz, nx)`` cell field (Pa)
        as the array ``cell_young_modulus_pa``.

    Notes
    -----
    Values set by the importer are stored as given and checked when
    :meth:`initialise` runs. A model parameter that was never set reads as the value
    of the chosen preset.
    """

    def __init__(self, *, fmi3: bool = False) -> None:
        self.fmi3 = fmi3
        self._values: dict[str, Any] = dict(_DEFAULTS)
        self._explicit: set[str] = set()
        self._field_array: np.ndarray | None = None  # FMI 3.0 cell_young_modulus_pa, flat, when set
        self._outputs: dict[str, float | bool] = dict(_ZERO_OUTPUTS)
        self.time = 0.0
        self._time_known = False  # set by start_at; else the first doStep's communication point is the start
        self._x = np.zeros(6)
        self._initialised = False
        self._fixed = False  # initialisation has ended (well or not): parameters can no longer change
        self.failure: str | None = None
        self._params: ModelParams | None = None
        self._field: np.ndarray | None = None
        self._tolerance = DEFAULT_INSTABILITY_TOLERANCE
        self._limit = float(_DEFAULTS["response_limit_m"])
        self._config: tuple[Any, ...] | None = None
        self._key: tuple[float, float] | None = None
        self._A: np.ndarray | None = None
        self._expm: OrderedDict[tuple[float, float, float], np.ndarray] = OrderedDict()
        self._nonlinear = True
        self._system: TransientSystem | None = None
        self._state: TransientState | None = None  # the nonlinear transient's state (absolute q, q')
        self._q_eq = np.zeros(3)  # static equilibrium of the current inputs
        self._eq: EquilibriumBatch | None = None  # the last analysis's equilibrium (the next one's first guess)
        self._column_max_pa = np.zeros(0)  # (nx,) largest cell modulus of each column (Pa)
        self._column_x = np.zeros(0)  # (nx,) column centres (m)
        self._springs = np.zeros(0, dtype=bool)  # (nx,) columns with springs

    # -- variable access ----------------------------------------------------------------
    @property
    def initialised(self) -> bool:
        """Whether :meth:`initialise` has succeeded."""
        return self._initialised

    def _preset_value(self, name: str) -> Any:
        preset = self._values["preset"]
        return PRESETS.get(preset, PRESETS["paper"])[name]

    def get(self, name: str) -> Any:
        """Value of a scalar variable (parameter, input or output)."""
        if name in self._outputs:
            return self._outputs[name]
        if name == "young_modulus_pa" and self._field_array is not None and self._params is not None:
            return self._params.young_modulus_pa  # E0 of a field given as cell_young_modulus_pa: its mean
        if name in self._explicit or name in self._values:
            return self._values[name]
        if name in _MODEL_NAMES:
            return self._preset_value(name)
        raise KeyError(name)

    def set(self, name: str, value: Any) -> None:
        """Store a parameter or input value as given (checked by :meth:`initialise`/:meth:`step`)."""
        if name in self._outputs:
            raise FmuStateError(f"{name} is an output and cannot be set")
        if name not in self._values and name not in _MODEL_NAMES:
            raise KeyError(name)
        if self._fixed and name not in _INPUT_NAMES:
            raise FmuStateError(
                f"{name} is a parameter (variability fixed) and cannot change after exitInitializationMode; "
                "reset the instance to change it"
            )
        self._values[name] = value
        self._explicit.add(name)

    def start_at(self, start_time: float) -> None:
        """The start time of the simulation (FMI ``setupExperiment`` / ``enterInitializationMode``), s."""
        self.time = float(start_time)
        self._time_known = True

    def field_shape(self) -> tuple[int, int]:
        """``(nz, nx)`` of the current parameter values."""
        return int(self.get("nz")), int(self.get("nx"))

    def get_field_array(self) -> list[float]:
        """FMI 3.0 ``cell_young_modulus_pa``: the flat ``nz * nx`` cell field (Pa), row-major."""
        if self._field is not None and self._initialised:
            return self._field.ravel().tolist()
        if self._field_array is not None:
            values: list[float] = self._field_array.tolist()
            return values
        nz, nx = self.field_shape()
        return [float(self.get("young_modulus_pa"))] * (nz * nx)

    def set_field_array(self, values: Any) -> None:
        """FMI 3.0 ``cell_young_modulus_pa``: store a flat field (Pa); checked by :meth:`initialise`."""
        if self._fixed:
            raise FmuStateError(
                "cell_young_modulus_pa is a parameter (variability fixed) and cannot change after "
                "exitInitializationMode; reset the instance to change it"
            )
        self._field_array = np.array(values, dtype=float).ravel()

    def get_column_stiffness(self) -> list[float]:
        """FMI 3.0 ``column_stiffness_n_per_m``: ``(nx,)`` column stiffness of the field in use (N/m)."""
        if not self._initialised or self._params is None:
            return [0.0] * self.field_shape()[1]
        E = homogeneous_field(self._params) if self._field is None else self._field
        stiffness: list[float] = column_stiffness(self._params, E).tolist()
        return stiffness

    # -- life cycle ---------------------------------------------------------------------
    def _configuration(self) -> tuple[Any, ...]:
        params = tuple(
            (n, self._values[n]) for n in sorted(self._explicit) if n not in ("mu", "support_displacement_m")
        )
        array = None if self._field_array is None else self._field_array.tobytes()
        return (*params, ("preset", self._values["preset"]), ("array", array))

    def _build(self) -> None:
        """Make parameters, field and tolerance from the stored values (raises SquealError)."""
        preset = self._values["preset"]
        if not isinstance(preset, str) or preset not in PRESETS:
            raise InvalidParameterError("preset", f"unknown preset {preset!r}; known: {', '.join(PRESETS)}")
        overrides = {n: self._values[n] for n in self._explicit if n in _MODEL_NAMES}
        overrides.pop("support_displacement_m", None)  # an input, applied at each step
        params = make_params(preset, overrides)
        if params.nx * params.nz > MAX_CELLS:
            raise InvalidParameterError(
                "nx",
                f"nx * nz = {params.nx} * {params.nz} = {params.nx * params.nz} cells exceed the FMUs' maximum of "
                f"{MAX_CELLS} (each cell field must fit in memory); choose a coarser grid",
            )
        tolerance = validate_tolerance(self._values["instability_tolerance"])
        d0 = real("initial_disc_displacement_m", self._values["initial_disc_displacement_m"])
        limit = real("response_limit_m", self._values["response_limit_m"], positive=True)
        if abs(d0) > limit:
            raise InvalidParameterError(
                "initial_disc_displacement_m", f"{d0:g} m exceeds response_limit_m = {limit:g} m"
            )
        model = self._values["response_model"]
        if not isinstance(model, str) or model not in RESPONSE_MODELS:
            raise InvalidParameterError(
                "response_model", f"must be one of {', '.join(map(repr, RESPONSE_MODELS))}, got {model!r}"
            )
        field, params = self._make_field(params)
        self._params, self._field, self._tolerance, self._limit = params, field, tolerance, limit
        self._nonlinear = model == "nonlinear"
        cells = homogeneous_field(params) if field is None else field
        self._system = TransientSystem(params, column_stiffness(params, cells))
        self._column_max_pa = cells.max(axis=0)
        self._column_x, self._springs = params.column_x_m, params.spring_columns
        self._config = self._configuration()
        self._key = None
        self._eq = None
        self._expm.clear()

    def _make_field(self, params: ModelParams) -> tuple[np.ndarray | None, ModelParams]:
        path = self._values["field_file"]
        if not isinstance(path, str):
            raise InvalidParameterError("field_file", f"must be a path (String), got {path!r}")
        path = path.strip()
        sigma = real("field_sigma_pa", self._values["field_sigma_pa"])
        array = self._field_array if self.fmi3 else None
        sources = [name for name, used in (("field_file", bool(path)), ("field_sigma_pa", sigma != 0.0)) if used]
        if array is not None:
            sources.append("cell_young_modulus_pa")
        if (path or array is not None) and "young_modulus_pa" in self._explicit:
            sources.append("young_modulus_pa")  # a field from a file or an array has its own E0: its mean
        if len(sources) > 1:
            raise InvalidParameterError(
                sources[0], f"cannot be combined with {' and '.join(sources[1:])}; give the field one way only"
            )
        if path:
            return FileField(path).modulus(params), params
        if sigma != 0.0:
            field = PatchField(
                sigma_pa=sigma,
                patch_m=real("field_patch_m", self._values["field_patch_m"]),
                seed=whole("field_seed", self._values["field_seed"], minimum=0),
            )
            return field.modulus(params), params
        if array is not None:
            expected = params.nz * params.nx
            if array.size != expected:
                raise FieldShapeError(
                    f"cell_young_modulus_pa has {array.size} values, expected nz * nx = {params.nz} * {params.nx} "
                    f"= {expected} (Pa, row-major: nz rows along z of nx columns along x)"
                )
            cells = ArrayField(array.reshape(params.nz, params.nx)).modulus(params)
            assert cells is not None
            return cells, params.replace(young_modulus_pa=float(cells.mean()))
        return None, params

    def initialise(self) -> None:
        """End of initialisation: build the core objects and evaluate the initial inputs.

        Raises
        ------
        InvalidParameterError, FieldError, FieldFileError, EquilibriumError
            With the core's message, naming the quantity.
        """
        self._initialised = False
        self._fixed = True
        self.failure = None
        try:
            self._build()
            d0 = float(self._values["initial_disc_displacement_m"])
            self._x = np.array([d0, 0.0, 0.0, 0.0, 0.0, 0.0])
            self._outputs["response_saturated"] = False
            with single_threaded_blas():
                self._relinearise()
                self._state = None
                if self._nonlinear:
                    assert self._system is not None
                    mu, u = self._inputs()
                    self._state = self._system.initial_state(float(mu), float(u), d0, self._q_eq)
        except Exception as exc:
            self.failure = str(exc) if isinstance(exc, SquealError) else f"{type(exc).__name__}: {exc}"
            raise
        self._initialised = True
        self._write_response()

    def _inputs(self) -> tuple[float, float]:
        mu = self._values["mu"]
        u = self.get("support_displacement_m")
        return mu, u

    def _relinearise(self) -> None:
        """Analyse the current inputs when they changed since the last analysis.

        The numbers of :func:`squeal_model.analyse` (equilibrium, modes, pressure), without its
        pressure map, eigenvectors and per-mode objects, and with the equilibrium's active-set
        iteration started from the last analysis's run (the same consistent run, so the same
        numbers): a master that moves ``mu`` every step pays a 3 x 3 solve, not a cold solve.
        """
        assert self._params is not None and self._system is not None
        mu, u = self._inputs()
        key = (mu, u)
        if key == self._key:
            return
        u_value = real("support_displacement_m", u)
        mu_value = non_negative_real("mu", mu, what="friction coefficient")
        eq = self._system.static_equilibrium(mu_value, u_value, near=self._eq)
        params = self._params
        # without vectors: LAPACK's eigenvalues are the same with or without them (the QR iteration on the
        # active block is the same; tested against analyse, which asks for them, in the FMU tests)
        modes = complex_modes_batch(params, eq.stiffness, tolerance=self._tolerance, vectors=False)
        if not self._nonlinear:
            self._A = state_matrix(params, eq.stiffness[0])
        self._key, self._eq = key, eq
        self._q_eq = np.array(eq.q[0], dtype=float)
        self._write_analysis(eq, modes)

    def _write_analysis(self, eq: EquilibriumBatch, modes: ModesBatch) -> None:
        out = self._outputs
        params = self._params
        assert params is not None
        frequency = modes.frequency_hz[0].tolist()
        growth = modes.growth_rate_per_s[0].tolist()
        damping = modes.damping_ratio[0].tolist()
        unstable = modes.unstable[0].tolist()
        for k in range(3):
            out[f"mode{k + 1}_frequency_hz"] = frequency[k]
            out[f"mode{k + 1}_growth_rate_per_s"] = growth[k]
            out[f"mode{k + 1}_damping_ratio"] = damping[k]
        fastest = [k for k in range(3) if unstable[k]]
        out["unstable"] = bool(fastest)
        out["max_growth_rate_per_s"] = max(growth)
        out["unstable_frequency_hz"] = frequency[max(fastest, key=lambda k: growth[k])] if fastest else 0.0
        out["normal_force_n"] = float(eq.normal_force_n[0])
        out["contact_length_m"] = float(eq.contact_columns(params)[0] * params.dx_m)
        # analyse's max of E delta / t over the cells in contact, from each column's largest modulus
        # (rounding is monotone: the same number without the nz x nx map)
        q = eq.q[0]
        start, stop = int(eq.start[0]), int(eq.stop[0])
        delta = q[0] - q[1] - self._column_x[start:stop] * q[2]
        closed = self._springs[start:stop]
        loads = self._column_max_pa[start:stop][closed] * delta[closed]
        largest = float(loads.max()) if loads.size else 0.0
        if stop - start < params.nx or not closed.all():
            largest = max(largest, 0.0)  # an open cell's pressure is 0
        out["max_pressure_pa"] = largest / params.pad_thickness_m

    def _write_response(self) -> None:
        system = self._system
        assert system is not None
        if self._state is not None:  # nonlinear: the absolute state, shown about the current equilibrium
            z, lo, hi = self._state.z, self._state.lo, self._state.hi
            x = np.concatenate([z[:3] - self._q_eq, z[3:]])
            q = z[:3]
        else:  # linear: about the equilibrium, whose active set it keeps
            x = self._x
            q = self._q_eq + x[:3]
            closed = np.flatnonzero(system.compression(self._q_eq) > 0)
            lo, hi = (0, 0) if closed.size == 0 else (int(closed[0]), int(closed[-1]) + 1)
        s0, s1, _ = system.sums(lo, hi)
        out = self._outputs
        out["disc_displacement_m"] = float(x[0])
        out["pad_displacement_m"] = float(x[1])
        out["pad_rotation_rad"] = float(x[2])
        out["disc_velocity_m_per_s"] = float(x[3])
        out["dynamic_normal_force_n"] = float(s0 * (q[0] - q[1]) - s1 * q[2])
        out["contact_columns"] = hi - lo
        out["dynamic_contact_length_m"] = (hi - lo) * system.params.dx_m

    def step(self, current_time: float, step_size: float) -> None:
        """Advance the time response from ``current_time`` by ``step_size`` (s).

        Raises
        ------
        FmuStateError
            Not initialised, a step size that is not finite and > 0, or a ``current_time`` that is
            not the unit's time (:func:`check_step`).
        InvalidParameterError, EquilibriumError
            The current inputs have no analysis (e.g. ``mu < 0``, total lift-off).
        ResponseOverflowError
            The step is so long that ``expm(A dt)`` overflows, or the nonlinear state is not finite
            after it.
        SingularSystemError
            A linear piece of the nonlinear transient is singular (a pad free on a support of zero
            stiffness) or a column cannot settle.

        A failed step changes nothing: outputs, time and response keep their values.
        """
        if self.failure is not None:
            raise FmuStateError(f"the instance did not initialise: {self.failure}")
        if not self._initialised:
            raise FmuStateError("doStep before initialisation ended (call exitInitializationMode first)")
        if not self._time_known and math.isfinite(current_time):
            self.time, self._time_known = float(current_time), True  # no start time given: the first point is it
        check_step(self.time, current_time, step_size)
        outputs = dict(self._outputs)
        if self._state is not None:
            self._step_nonlinear(current_time, step_size, outputs)
            return
        with single_threaded_blas():
            self._relinearise()
            assert self._key is not None and self._A is not None
            key = (*self._key, float(step_size))
            phi = self._expm.get(key)
            if phi is None:
                with np.errstate(over="ignore", invalid="ignore"):  # an overflow is reported below
                    phi = transition_matrix(self._A, step_size)
                self._expm[key] = phi
                if len(self._expm) > _EXPM_CACHE_SIZE:
                    self._expm.popitem(last=False)
            else:
                self._expm.move_to_end(key)
            with np.errstate(over="ignore", invalid="ignore"):
                x = phi @ self._x
        if not np.all(np.isfinite(x)):
            growth = self._outputs["max_growth_rate_per_s"]
            self._outputs = outputs  # the step failed: the last good outputs remain
            raise ResponseOverflowError(
                f"the time response overflows within one step of {step_size:g} s (growth rate {growth:g} 1/s, "
                f"factor exp({float(growth) * step_size:.4g})): use shorter communication steps"
            )
        amplitude = max(abs(float(x[0])), abs(float(x[1])))
        if amplitude > self._limit:
            x = x * (self._limit / amplitude)  # the linear response scaled down: same shape and phase
            self._outputs["response_saturated"] = True
        self._x = x
        self.time = current_time + step_size
        self._write_response()

    def _step_nonlinear(self, current_time: float, step_size: float, outputs: dict[str, float | bool]) -> None:
        """One step of the nonlinear transient with the current inputs held (spec section 15)."""
        assert self._system is not None and self._state is not None
        try:
            with single_threaded_blas():
                self._relinearise()
                mu, u = self._inputs()
                with np.errstate(over="ignore", invalid="ignore"):  # a non-finite state is reported below
                    state = advance_transient(self._system, self._state, step_size, mu=mu, support_displacement_m=u)
        except Exception:
            self._outputs = outputs  # the step failed: the last good outputs remain
            raise
        if not (np.all(np.isfinite(state.z)) and math.isfinite(state.t_s)):
            self._outputs = outputs
            raise ResponseOverflowError(
                f"the nonlinear transient is not finite after a step of {step_size:g} s from t = {current_time:g} s "
                f"(mu = {mu:g}): the step was discarded, the state is the one before it"
            )
        self._state = state
        self.time = current_time + step_size
        self._write_response()

    # -- FMU state ----------------------------------------------------------------------
    def snapshot(self, extra: dict[str, Any] | None = None) -> dict[str, Any]:
        """Everything needed to resume this instance, as a JSON-ready mapping with a format, version and checksum.

        ``extra`` (JSON-ready) travels with it under the same checksum; :meth:`restore` returns it.
        """
        payload = {
            "values": dict(self._values),
            "explicit": sorted(self._explicit),
            "field_array": None if self._field_array is None else self._field_array.tolist(),
            "outputs": dict(self._outputs),
            "time": self.time,
            "x": self._x.tolist(),
            "transient": None
            if self._state is None
            else {"t": self._state.t_s, "z": self._state.z.tolist(), "lo": self._state.lo, "hi": self._state.hi},
            "initialised": self._initialised,
            "failure": self.failure,
            "fmi3": self.fmi3,
            "extra": extra or {},
        }
        return {"format": STATE_FORMAT, "version": STATE_VERSION, "checksum": _checksum(payload), "payload": payload}

    def restore(self, state: Any) -> dict[str, Any]:
        """Resume the state of :meth:`snapshot` (rebuilds the core objects only if parameters differ).

        Returns the ``extra`` mapping given to :meth:`snapshot`.

        Raises
        ------
        FmuStateError
            Not a state of this FMU (format, version, FMI version), or corrupted (checksum); the
            instance is unchanged.
        """
        if not isinstance(state, dict) or state.get("format") != STATE_FORMAT:
            raise FmuStateError("not a state of this FMU (unknown format)")
        if state.get("version") != STATE_VERSION:
            raise FmuStateError(
                f"the state has format version {state.get('version')!r}; this FMU reads version {STATE_VERSION}"
            )
        payload = state.get("payload")
        if not isinstance(payload, dict) or state.get("checksum") != _checksum(payload):
            raise FmuStateError("the state is corrupted (its checksum does not match its contents)")
        if payload.get("fmi3") is not self.fmi3:
            raise FmuStateError("the state is one of the other FMI version's FMU")
        try:
            values, explicit = dict(payload["values"]), set(payload["explicit"])
            array = payload["field_array"]
            field_array = None if array is None else np.asarray(array, dtype=float)
            outputs, time = dict(payload["outputs"]), float(payload["time"])
            x = np.asarray(payload["x"], dtype=float)
            initialised, failure = bool(payload["initialised"]), payload["failure"]
            extra = dict(payload["extra"])
            tr = payload["transient"]
            transient = (
                None
                if tr is None
                else TransientState(float(tr["t"]), np.asarray(tr["z"], dtype=float), int(tr["lo"]), int(tr["hi"]))
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise FmuStateError(f"the state is incomplete ({type(exc).__name__}: {exc})") from exc
        if x.shape != (6,) or set(outputs) != set(self._outputs):
            raise FmuStateError("the state is incomplete (response or outputs missing)")
        if transient is not None and transient.z.shape != (6,):
            raise FmuStateError("the state is incomplete (the nonlinear transient's state has not 6 values)")
        self._values, self._explicit, self._field_array = values, explicit, field_array
        self._outputs, self.time, self._x = outputs, time, x
        self._time_known = True
        self._initialised, self.failure = initialised, failure
        self._fixed = initialised or failure is not None
        if self._initialised and self._configuration() != self._config:
            self._build()
        self._state = transient
        self._key = None  # re-linearise at the next step
        return extra


#: ``format`` and ``version`` of the states of :meth:`SquealUnit.snapshot`.
STATE_FORMAT = "squeal-fmu-state"
#: Version 2: the nonlinear transient's state (``transient``: time, ``(q, q')``, run of columns in contact).
STATE_VERSION = 2


def _checksum(payload: dict[str, Any]) -> str:
    """SHA-256 of the canonical JSON of a state's payload (a JSON round trip keeps it: floats print exactly)."""
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"), allow_nan=True)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()
