"""Shared helpers of the native-FMU tests: the C physics through ctypes, and seeded random cases."""

from __future__ import annotations

import ctypes
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from squeal_model import ModelParams, make_params

ANALYSIS_SIZE = 40
PAPER_LENGTH = make_params("paper").pad_length_m
NAMES = ModelParams.names()


def missing(tool_absent: bool) -> bool:
    """Skip for a missing tool only outside CI: ``.ci/run`` installs every tool, so in CI the test runs and fails."""
    return tool_absent and not os.environ.get("CI")


class NativeError(Exception):
    """The C physics returned an error code."""

    def __init__(self, code: int, message: str) -> None:
        super().__init__(f"[{code}] {message}")
        self.code = code
        self.message = message


@dataclass(frozen=True)
class NativeAnalysis:
    """What ``squeal_native_analyse`` returns, unpacked."""

    q: np.ndarray
    start: int
    stop: int
    normal_force_n: float
    contact_length_m: float
    max_pressure_pa: float
    frequency_hz: np.ndarray
    growth_rate_per_s: np.ndarray
    damping_ratio: np.ndarray
    unstable: np.ndarray
    participation: np.ndarray
    stiffness: np.ndarray


class NativePhysics:
    """The C physics of fmu/native/ (model.c, field.c), compiled with its test entry points (test_api.c)."""

    def __init__(self, library: Path) -> None:
        self.lib = ctypes.CDLL(str(library))
        dbl = ctypes.POINTER(ctypes.c_double)
        self.lib.squeal_native_analyse.argtypes = [dbl, dbl, ctypes.c_double, ctypes.c_double, dbl, ctypes.c_char_p]
        self.lib.squeal_native_analyse.restype = ctypes.c_int
        self.lib.squeal_native_transition.argtypes = [dbl, dbl, dbl, ctypes.c_double, dbl]
        self.lib.squeal_native_damping.argtypes = [dbl, dbl]
        self.lib.squeal_native_transition.restype = ctypes.c_int

    @staticmethod
    def _ptr(a: np.ndarray) -> ctypes._Pointer:  # type: ignore[type-arg]
        return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))

    def analyse(
        self, params: ModelParams, mu: float, field: np.ndarray | None = None, tolerance: float = 1e-6
    ) -> NativeAnalysis:
        values = np.array([float(getattr(params, n)) for n in NAMES])
        out = np.zeros(ANALYSIS_SIZE)
        msg = ctypes.create_string_buffer(512)
        E = None if field is None else np.ascontiguousarray(field, dtype=float)
        code = self.lib.squeal_native_analyse(
            self._ptr(values), None if E is None else self._ptr(E), mu, tolerance, self._ptr(out), msg
        )
        if code != 0:
            raise NativeError(code, msg.value.decode())
        return NativeAnalysis(
            q=out[0:3].copy(),
            start=int(out[3]),
            stop=int(out[4]),
            normal_force_n=float(out[5]),
            contact_length_m=float(out[6]),
            max_pressure_pa=float(out[7]),
            frequency_hz=out[8:11].copy(),
            growth_rate_per_s=out[11:14].copy(),
            damping_ratio=out[14:17].copy(),
            unstable=out[17:20] != 0,
            participation=out[20:29].reshape(3, 3).copy(),
            stiffness=out[29:38].reshape(3, 3).copy(),
        )

    def damping(self, params: ModelParams) -> np.ndarray:
        values = np.array([float(getattr(params, n)) for n in NAMES])
        out = np.zeros(3)
        self.lib.squeal_native_damping(self._ptr(values), self._ptr(out))
        return out

    def transition(self, K: np.ndarray, mass: np.ndarray, damping: np.ndarray, dt: float) -> np.ndarray:
        phi = np.zeros(36)
        Kc = np.ascontiguousarray(K, dtype=float)
        m = np.ascontiguousarray(mass, dtype=float)
        c = np.ascontiguousarray(damping, dtype=float)
        code = self.lib.squeal_native_transition(self._ptr(Kc), self._ptr(m), self._ptr(c), dt, self._ptr(phi))
        if code != 0:
            raise NativeError(code, "transition failed")
        return phi.reshape(6, 6)


@dataclass(frozen=True)
class Case:
    """One seeded random configuration: parameters, friction and a field (or None for homogeneous)."""

    index: int
    params: ModelParams
    mu: float
    field: np.ndarray | None


def random_cases(n: int, seed: int) -> list[Case]:
    """``n`` seeded random parameter sets and fields around the paper preset.

    The friction coefficient covers 0 to 1.2 (stable, lock-in and the partial contact of high
    friction), the offsets and supports move the contact run to either edge, fields are
    lognormal with zero columns at random places, some support displacements are
    negative (the pad lifts off: no equilibrium), every fourth case is damped (spec
    section 10: random damping ratios up to 0.05, some DOFs undamped) and every fifth has
    chamfers and a slot (spec section 12).
    """
    rng = np.random.default_rng(seed)
    cases = []
    for i in range(n):
        nx = int(rng.integers(2, 120))
        nz = int(rng.integers(2, 12))
        overrides: dict[str, float] = {
            "nx": nx,
            "nz": nz,
            "friction_arm_m": float(rng.uniform(0.0, 0.04)),
            "pad_offset_m": float(rng.uniform(-0.012, 0.012)),
            "support_stiffness_1_n_per_m": float(rng.uniform(0.0, 5e5)),
            "support_stiffness_2_n_per_m": float(rng.uniform(1e4, 5e5)),
            "support_displacement_m": float(rng.uniform(-0.2e-3, 1e-3)),
            "disc_stiffness_n_per_m": float(rng.uniform(0.5e9, 5e9)),
            "pad_inertia_kg_m2": float(rng.uniform(5e-6, 4e-5)),
            "young_modulus_pa": float(rng.uniform(0.5e9, 6e9)),
        }
        if i % 4 == 3:
            for name in ("disc_damping_ratio", "pad_damping_ratio", "tilt_damping_ratio"):
                overrides[name] = float(rng.uniform(0.0, 0.05)) if rng.random() < 0.7 else 0.0
        if i % 5 == 4:  # pad geometry (spec section 12): chamfers and a slot remove columns
            length = float(PAPER_LENGTH)
            overrides["chamfer_leading_m"] = float(rng.uniform(0.0, 0.25 * length))
            overrides["chamfer_trailing_m"] = float(rng.uniform(0.0, 0.25 * length))
            overrides["slot_width_m"] = float(rng.uniform(0.0, 0.2 * length))
            overrides["slot_position_m"] = float(rng.uniform(-0.3 * length, 0.3 * length))
        params = make_params("paper", overrides)
        mu = float(rng.uniform(0.0, 1.2))
        kind = i % 3
        if kind == 0:
            field = None
        else:
            field = params.young_modulus_pa * rng.lognormal(0.0, 0.5, size=(nz, nx))
            if kind == 2:
                field[:, rng.random(nx) < 0.2] = 0.0
                if not (field > 0).any():
                    field[0, 0] = params.young_modulus_pa
        cases.append(Case(i, params, mu, field))
    return cases
