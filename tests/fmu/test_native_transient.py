"""The native FMU's nonlinear transient (fmu/native/transient.c) against the core's (spec section 15).

The C transient is compiled with the test entry points (fmu/native/test_api.c) and
stepped hold by hold through ctypes, 10 µs per hold as an FMU master steps it; the core runs the
same 25 ms at once (``squeal_model.transient``). The disc displacement must agree within 1e-6 of
the first envelope peak at every output point (the spec's accuracy bound), and the run of columns
in contact must be the same.
"""

from __future__ import annotations

import contextlib
import ctypes
import math
import struct
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.fmi1 import FMICallException

from fmu.native.build import compile_test_library, linux_compiler
from squeal_model import ModelParams, PatchField, make_params
from squeal_model.fields import column_stiffness
from squeal_model.transient import TransientSystem, advance_transient, transient

from .conftest import Driver
from .native_support import NAMES, missing
from .transient_support import check_growth_under_a_friction_ramp, check_state_restarts_exactly

pytestmark = [
    pytest.mark.fmu,
    pytest.mark.skipif(missing(linux_compiler() is None), reason="no C compiler (gcc/cc) to build the native physics"),
]

PAPER = make_params("paper")
STEP_S = 1e-5
STEPS = 2500  # 25 ms
AGREEMENT = 1e-6  # of the first peak (spec section 15)
ROW = 10  # t, z[6], lo, hi, contact force

SQ_OK, SQ_EPARAM, SQ_EOVERFLOW = 0, 1, 6
DISCARD, ERROR = 2, 3


class NativeTransient:
    """The C transient through ctypes."""

    def __init__(self, library: Path) -> None:
        self.lib = ctypes.CDLL(str(library))
        dbl = ctypes.POINTER(ctypes.c_double)
        self.lib.squeal_native_eig6.argtypes = [dbl, dbl, dbl, dbl, dbl]
        self.lib.squeal_native_eig6.restype = ctypes.c_int
        self.lib.squeal_native_transient.argtypes = [
            dbl, dbl, dbl, ctypes.c_double, ctypes.c_double, ctypes.c_double, ctypes.c_int, dbl,
            ctypes.POINTER(ctypes.c_int), ctypes.c_char_p,
        ]  # fmt: skip
        self.lib.squeal_native_transient.restype = ctypes.c_int

    @staticmethod
    def _ptr(a: np.ndarray) -> ctypes._Pointer:  # type: ignore[type-arg]
        return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))

    def eig(self, A: np.ndarray) -> tuple[int, np.ndarray, np.ndarray]:
        a = np.ascontiguousarray(A, dtype=float)
        lr, li, vr, vi = np.zeros(6), np.zeros(6), np.zeros(36), np.zeros(36)
        rc = self.lib.squeal_native_eig6(self._ptr(a), self._ptr(lr), self._ptr(li), self._ptr(vr), self._ptr(vi))
        return int(rc), lr + 1j * li, (vr + 1j * vi).reshape(6, 6)

    def run(
        self,
        params: ModelParams,
        mu: float | np.ndarray,
        steps: int,
        *,
        dt: float = STEP_S,
        perturbation_m: float = 1e-9,
        disc_velocity_m_per_s: float = 0.0,
        field: np.ndarray | None = None,
    ) -> tuple[int, str, np.ndarray]:
        """``(code, message, rows)``: the state after each of ``steps`` holds of ``dt`` (row 0: the start)."""
        values = np.array([float(getattr(params, n)) for n in NAMES])
        mus = np.ascontiguousarray(np.broadcast_to(np.asarray(mu, dtype=float), (max(steps, 1),)))
        out = np.zeros(ROW * (steps + 1))
        done = ctypes.c_int(0)
        msg = ctypes.create_string_buffer(512)
        E = None if field is None else np.ascontiguousarray(field, dtype=float)
        rc = self.lib.squeal_native_transient(
            self._ptr(values), None if E is None else self._ptr(E), self._ptr(mus), perturbation_m,
            disc_velocity_m_per_s, dt, steps, self._ptr(out), ctypes.byref(done), msg,
        )  # fmt: skip
        rows = out.reshape(steps + 1, ROW)[: done.value + 1] if rc == SQ_OK or done.value else out[:0]
        return int(rc), msg.value.decode(), rows


@pytest.fixture(scope="module")
def native(tmp_path_factory: pytest.TempPathFactory) -> Iterator[NativeTransient]:
    yield NativeTransient(compile_test_library(tmp_path_factory.mktemp("native") / "squeal_native_transient.so"))


def test_eigen_decomposition_of_state_matrices_matches_numpy(native: NativeTransient) -> None:
    rng = np.random.default_rng(20261218)
    for trial in range(400):
        if trial % 2:  # general real matrices over six decades
            A = rng.normal(size=(6, 6)) * 10.0 ** rng.uniform(-3, 3, size=(6, 6))
        else:  # state matrices [[0, I], [-M^-1 K, -M^-1 C]] of non-symmetric stiffnesses
            K = rng.normal(size=(3, 3)) * 1e9
            m = rng.uniform(0.05, 1.0, 3)
            A = np.zeros((6, 6))
            A[:3, 3:] = np.eye(3)
            A[3:, :3] = -K / m[:, None]
            A[3:, 3:] = -np.diag(rng.uniform(0.0, 100.0, 3))
        rc, lam, V = native.eig(A)
        assert rc == 0
        scale = np.linalg.norm(A, 2)
        assert np.all(np.linalg.norm(A @ V - V * lam, axis=0) <= 1e-11 * scale), trial
        assert np.allclose(np.linalg.norm(V, axis=0), 1.0)
        ref = np.linalg.eigvals(A)
        assert max(np.abs(ref - s).min() for s in lam) <= 1e-11 * scale, trial
        assert sorted(np.round(lam.imag / scale, 9)) == sorted(np.round(ref.imag / scale, 9))


def _agreement(native: NativeTransient, params: ModelParams, field: np.ndarray | None = None) -> float:
    """Largest ``|y_d(C) - y_d(core)|`` until the first peak, over that peak; also checks the contact runs."""
    ref = transient(params, mu=0.3, duration_s=STEPS * STEP_S, output_rate_hz=1 / STEP_S, modulus_pa=field,
                    name_branch=False)  # fmt: skip
    rc, msg, rows = native.run(params, 0.3, STEPS, field=field)
    assert rc == SQ_OK, msg
    assert rows.shape[0] == STEPS + 1
    n = ref.t_s.size  # the core's series may end one sample before 25 ms (round-off of duration x rate)
    assert n >= STEPS
    rows = rows[:n]
    assert np.allclose(rows[:, 0], ref.t_s, rtol=0, atol=1e-15)
    peak = ref.first_peak_disc_displacement_m
    assert peak > 10 * ref.perturbation_m  # it grew: the test is about a nonlinear response
    until = ref.t_s <= ref.first_peak_time_s
    assert np.array_equal((rows[:, 8] - rows[:, 7])[until], ref.contact_columns[until])
    assert ref.contact_columns.min() < ref.equilibrium_contact_columns  # columns opened and closed
    force = rows[:, 9]
    assert np.allclose(force[until], ref.normal_force_n[until], rtol=1e-6)
    return float(np.abs(rows[until, 1] - ref.q[until, 0]).max() / peak)


def test_undamped_paper_pad_matches_the_core_to_1e_6_of_the_first_peak(native: NativeTransient) -> None:
    assert _agreement(native, PAPER) <= AGREEMENT


def test_damped_pad_matches_the_core(native: NativeTransient) -> None:
    assert _agreement(native, PAPER.replace(disc_damping_ratio=0.01, pad_damping_ratio=0.02)) <= AGREEMENT


def test_patch_field_matches_the_core(native: NativeTransient) -> None:
    field = PatchField(sigma_pa=0.3 * PAPER.young_modulus_pa, patch_m=2e-3, seed=1).modulus(PAPER)  # unstable at 0.3
    assert field is not None
    assert _agreement(native, PAPER, field) <= AGREEMENT


def test_mu_changing_every_hold_matches_the_cores_holds(native: NativeTransient) -> None:
    """mu ramped 0.25 -> 0.32 in 10 µs holds: each hold its own pieces, as advance_transient's."""
    steps = 1500
    mus = np.linspace(0.25, 0.32, steps)
    rc, msg, rows = native.run(PAPER, mus, steps)
    assert rc == SQ_OK, msg
    system = TransientSystem(PAPER, column_stiffness(PAPER, np.full((PAPER.nz, PAPER.nx), PAPER.young_modulus_pa)))
    state = system.initial_state(0.25, PAPER.support_displacement_m, 1e-9)
    ref = [state.z[0]]
    for mu in mus:
        state = advance_transient(
            system, state, STEP_S, mu=float(mu), support_displacement_m=PAPER.support_displacement_m
        )
        ref.append(state.z[0])
    y = np.array(ref)
    y_eq = y[0] - 1e-9
    scale = np.abs(y - y_eq).max()
    assert np.abs(rows[:, 1] - y).max() <= AGREEMENT * scale


def test_a_perturbation_that_opens_every_column_is_refused(native: NativeTransient) -> None:
    rc, msg, _ = native.run(PAPER, 0.3, 1, perturbation_m=-1e-3)
    assert rc == SQ_EPARAM
    assert "perturbation_m" in msg and "opens every column" in msg


@pytest.mark.parametrize("dt", [float("nan"), -1e-5, float("inf")])
def test_a_bad_step_is_refused_with_its_name(native: NativeTransient, dt: float) -> None:
    rc, msg, _ = native.run(PAPER, 0.3, 1, dt=dt)
    assert rc == SQ_EPARAM
    assert "dt_s" in msg


def test_a_state_that_is_not_finite_fails_the_step_and_is_kept(native: NativeTransient) -> None:
    rc, msg, rows = native.run(PAPER, 0.3, 3, disc_velocity_m_per_s=float("nan"))
    assert rc == SQ_EOVERFLOW
    assert "not finite" in msg and "discarded" in msg
    assert rows.shape[0] == 0  # not one step made


@pytest.mark.parametrize(
    ("mu", "message"),
    [
        (math.nan, "mu: friction coefficient must be finite and >= 0 and <= 2, got nan"),
        (2.5, "mu: friction coefficient must be >= 0 and <= 2, got 2.5"),
        (-0.1, "mu: friction coefficient must be >= 0 and <= 2, got -0.1"),
    ],
)
def test_a_friction_outside_the_transients_range_is_refused_in_the_cores_words(
    native: NativeTransient, mu: float, message: str
) -> None:
    rc, msg, rows = native.run(PAPER, np.array([0.3, mu]), 2)
    assert rc == SQ_EPARAM
    assert msg == message
    assert rows.shape[0] == 2  # the first hold was made, the second refused


# -- the nonlinear response of the native FMUs (fmpy), beside the pythonfmu FMUs' ----------------
OUTPUTS = ["disc_displacement_m", "disc_velocity_m_per_s", "contact_columns", "dynamic_contact_length_m"]
OUTPUTS += ["dynamic_normal_force_n"]


@pytest.fixture(scope="module")
def core_run() -> Any:
    """``squeal transient``'s run: paper, mu = 0.3, the default 1e-9 m perturbation, 25 ms at 100 kHz."""
    return transient(PAPER, mu=0.3, duration_s=STEPS * STEP_S, output_rate_hz=1 / STEP_S, name_branch=False)


def test_four_fmus_agree_with_squeal_transient_and_with_each_other(
    fmu_paths: dict[int, Path], native_dirs: dict[int, Path], core_run: Any
) -> None:
    """pythonfmu FMI 2.0/3.0 and native FMI 2.0/3.0, 25 ms at mu = 0.3 in 10 us steps: within 1e-6 of the first peak."""
    fmus = {"py-fmi2": fmu_paths[2], "py-fmi3": fmu_paths[3], "native-fmi2": native_dirs[2]}
    fmus["native-fmi3"] = native_dirs[3]
    n = core_run.t_s.size  # the core's series may stop a sample short of 25 ms
    peak = core_run.first_peak_disc_displacement_m
    assert 1.5e-7 < peak < 2.2e-7  # section 15's reference: 1.858e-7 m at 19.59 ms
    runs = {}
    for name, path in fmus.items():
        result = simulate_fmu(
            str(path),
            stop_time=STEPS * STEP_S,
            step_size=STEP_S,
            output_interval=STEP_S,
            start_values={"mu": 0.3, "initial_disc_displacement_m": core_run.perturbation_m},
            output=OUTPUTS,
        )
        assert result.size >= n >= STEPS - 1, name
        result = result[:n]
        np.testing.assert_allclose(result["time"], core_run.t_s, rtol=0, atol=1e-12)
        error = np.abs(result["disc_displacement_m"] - (core_run.q[:, 0] - core_run.y_d_eq_m))
        assert error.max() <= AGREEMENT * peak, (name, error.max() / peak)
        assert np.array_equal(result["contact_columns"], core_run.contact_columns), name
        np.testing.assert_allclose(result["dynamic_contact_length_m"], core_run.contact_length_m, rtol=1e-12)
        np.testing.assert_allclose(result["dynamic_normal_force_n"], core_run.normal_force_n, rtol=1e-9)
        np.testing.assert_allclose(result["disc_velocity_m_per_s"], core_run.q_dot[:, 0], rtol=0, atol=1e-6 * 5e-3)
        runs[name] = result
    assert runs["native-fmi2"]["contact_columns"].min() < core_run.equilibrium_contact_columns  # columns opened
    names = list(runs)
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            gap = np.abs(runs[a]["disc_displacement_m"] - runs[b]["disc_displacement_m"]).max()
            assert gap <= AGREEMENT * peak, (a, b, gap / peak)
            assert np.array_equal(runs[a]["contact_columns"], runs[b]["contact_columns"]), (a, b)


@pytest.mark.parametrize("version", [2, 3])
def test_native_growth_under_a_friction_ramp_starts_where_the_modes_say(
    native_dirs: dict[int, Path], version: int
) -> None:
    check_growth_under_a_friction_ramp(native_dirs[version], STEP_S)


@pytest.fixture(params=[2, 3], ids=["fmi2", "fmi3"])
def native_fmu(request: pytest.FixtureRequest, native_dirs: dict[int, Path]) -> Iterator[Driver]:
    d = Driver(int(request.param), native_dirs[int(request.param)])
    yield d
    with contextlib.suppress(FMICallException):
        d.close()


def test_native_nonlinear_state_restarts_exactly(native_fmu: Driver) -> None:
    check_state_restarts_exactly(native_fmu, STEP_S)


def _fnv1a(data: bytes) -> int:
    h = 1469598103934665603
    for byte in data:
        h = ((h ^ byte) * 1099511628211) % 2**64
    return h


def test_a_state_whose_transient_is_not_finite_is_refused(native_fmu: Driver) -> None:
    """A serialised state with a NaN in the transient (and a matching checksum) is an Error; the instance goes on."""
    driver = native_fmu
    driver.start(nx=30, nz=20)
    driver.step(0.0, STEP_S)
    fmu, v2 = driver.fmu, driver.version == 2
    state = fmu.getFMUstate() if v2 else fmu.getFMUState()
    blob = bytearray(fmu.serializeFMUstate(state) if v2 else fmu.serializeFMUState(state))
    # the layout ends with the transient's t, z[6], lo, hi and the 64-bit checksum
    z0 = len(blob) - 8 - 8 - 4 - 4 - 6 * 8
    blob[z0 : z0 + 8] = struct.pack("<d", math.nan)
    blob[-8:] = struct.pack("<Q", _fnv1a(bytes(blob[:-8])))
    before = driver.get("disc_displacement_m")
    with pytest.raises(FMICallException) as info:
        bad = fmu.deSerializeFMUstate(bytes(blob)) if v2 else fmu.deserializeFMUState(bytes(blob))
        (fmu.setFMUstate if v2 else fmu.setFMUState)(bad)
    assert info.value.status == ERROR
    assert "not finite" in driver.log_text()
    assert driver.get("disc_displacement_m") == before
    driver.step(STEP_S, STEP_S)
    assert math.isfinite(driver.get("disc_displacement_m"))


def test_native_mu_beyond_the_transients_range_is_discarded(native_fmu: Driver) -> None:
    driver = native_fmu
    driver.start(nx=30, nz=20)
    driver.step(0.0, STEP_S)
    before = {n: driver.get(n) for n in OUTPUTS}
    driver.set("mu", 2.5)
    with pytest.raises(FMICallException) as info:
        driver.step(STEP_S, STEP_S)
    assert info.value.status == DISCARD
    assert "mu" in driver.log_text()
    assert {n: driver.get(n) for n in OUTPUTS} == before
    driver.set("mu", 0.3)
    driver.step(STEP_S, STEP_S)


def test_native_initialisation_checks_the_response_model_and_the_perturbation(native_fmu: Driver) -> None:
    driver = native_fmu
    driver.setup(response_model="quadratic")
    assert "response_model: must be one of 'linear', 'nonlinear', got 'quadratic'" in driver.initialisation_error()
    driver.fmu.reset()
    driver.messages.clear()
    driver.setup(initial_disc_displacement_m=-1e-3)
    assert "opens every column" in driver.initialisation_error()


def test_native_linear_response_keeps_the_equilibriums_contact(native_fmu: Driver) -> None:
    driver = native_fmu
    driver.start(nx=30, nz=20, response_model="linear", initial_disc_displacement_m=1e-9)
    assert driver.get("response_model") in ("linear", b"linear")  # fmpy's FMI 2.0 getString gives bytes
    columns = driver.get("contact_columns")
    for k in range(20):
        driver.step(k * STEP_S, STEP_S)
    assert driver.get("contact_columns") == columns
    assert driver.get("dynamic_contact_length_m") == pytest.approx(driver.get("contact_length_m"), rel=1e-12)
    assert driver.get("disc_velocity_m_per_s") != 0.0
    force, static = driver.get("dynamic_normal_force_n"), driver.get("normal_force_n")
    assert force != static and force == pytest.approx(static, rel=1e-2)
