"""The native FMU's nonlinear transient (fmu/native/transient.c) against the core's (spec section 15).

The C transient is compiled with test entry points (tests/fmu/native_transient_harness.c) and
stepped hold by hold through ctypes, 10 µs per hold as an FMU master steps it; the core runs the
same 25 ms at once (``squeal_model.transient``). The disc displacement must agree within 1e-6 of
the first envelope peak at every output point (the spec's accuracy bound), and the run of columns
in contact must be the same.
"""

from __future__ import annotations

import ctypes
import shutil
import subprocess
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from fmu.native import build
from fmu.native.build import linux_compiler
from squeal_model import ModelParams, PatchField, make_params
from squeal_model.fields import column_stiffness
from squeal_model.transient import TransientSystem, advance_transient, transient

from .native_support import NAMES, missing

pytestmark = [
    pytest.mark.fmu,
    pytest.mark.skipif(missing(linux_compiler() is None), reason="no C compiler (gcc/cc) to build the native physics"),
]

HERE = Path(__file__).resolve().parent
NATIVE = Path(build.__file__).resolve().parent
PAPER = make_params("paper")
STEP_S = 1e-5
STEPS = 2500  # 25 ms
AGREEMENT = 1e-6  # of the first peak (spec section 15)
ROW = 10  # t, z[6], lo, hi, contact force

SQ_OK, SQ_EPARAM, SQ_EOVERFLOW = 0, 1, 6


class NativeTransient:
    """The C transient through ctypes."""

    def __init__(self, library: Path) -> None:
        self.lib = ctypes.CDLL(str(library))
        dbl = ctypes.POINTER(ctypes.c_double)
        self.lib.squeal_native_eig6.argtypes = [dbl, dbl, dbl, dbl, dbl]
        self.lib.squeal_native_eig6.restype = ctypes.c_int
        self.lib.squeal_native_transient.argtypes = [
            dbl, dbl, dbl, ctypes.c_double, ctypes.c_double, ctypes.c_int, dbl, ctypes.POINTER(ctypes.c_int),
            ctypes.c_char_p,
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
            self._ptr(values), None if E is None else self._ptr(E), self._ptr(mus), perturbation_m, dt, steps,
            self._ptr(out), ctypes.byref(done), msg,
        )  # fmt: skip
        rows = out.reshape(steps + 1, ROW)[: done.value + 1] if rc == SQ_OK or done.value else out[:0]
        return int(rc), msg.value.decode(), rows


@pytest.fixture(scope="module")
def native(tmp_path_factory: pytest.TempPathFactory) -> Iterator[NativeTransient]:
    cc = linux_compiler()
    assert cc is not None
    folder = tmp_path_factory.mktemp("native_transient")
    sources = folder / "sources"
    build._stage_sources(sources, 2)
    for path in (NATIVE / "transient.c", NATIVE / "transient.h", HERE / "native_transient_harness.c"):
        shutil.copy2(path, sources / path.name)
    library = folder / "squeal_native_transient.so"
    command = [cc, *build._CFLAGS, "-fPIC", "-DSQUEAL_NATIVE_TEST_API", f"-I{sources}"]
    command += [str(sources / "native_transient_harness.c"), "-o", str(library), "-lm"]
    result = subprocess.run(command, capture_output=True, text=True, timeout=300, check=False)
    assert result.returncode == 0, result.stderr
    yield NativeTransient(library)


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


def test_a_non_finite_friction_is_refused(native: NativeTransient) -> None:
    rc, msg, _ = native.run(PAPER, np.array([0.3, np.nan]), 2)
    assert rc == SQ_EPARAM
    assert "mu" in msg
