"""The package layout of issue 9: what the core imports, and what it does not."""

from __future__ import annotations

import ast
import subprocess
import sys
from importlib.metadata import entry_points
from pathlib import Path

import numpy as np
import pytest

import squeal_model
from squeal_model import (
    ArrayField,
    FieldShapeError,
    FileField,
    HomogeneousField,
    InvalidParameterError,
    OutputError,
    PatchField,
    SquealError,
    analyse,
    make_params,
    propagate,
    resolve_field,
    sample_cell_modulus,
    state_matrix,
    transition_matrix,
)
from squeal_model._checks import real, whole
from squeal_model.cli import COMMAND_GROUP
from squeal_model.contact import solve_equilibrium_batch
from squeal_model.fields import PatchSampler

CORE = Path(squeal_model.__file__).resolve().parent


def _run(code: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False)


def test_importing_the_core_loads_neither_matplotlib_nor_tqdm() -> None:
    proc = _run(
        "import sys, squeal_model, squeal_model.cli, squeal_model.paper.targets, squeal_model.paper.calibration\n"
        "print(sorted(m for m in ('matplotlib', 'tqdm') if m in sys.modules))"
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"


def _imported_top_levels(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names


def test_the_core_never_imports_fmu_or_service() -> None:
    offenders = {
        str(p.relative_to(CORE)): sorted(_imported_top_levels(p) & {"fmu", "service"}) for p in CORE.rglob("*.py")
    }
    assert {k: v for k, v in offenders.items() if v} == {}


def test_the_cli_works_with_fmu_blocked() -> None:
    # with the fmu package unimportable the core's commands still run; `fmu` is simply absent
    proc = _run(
        "import sys; sys.modules['fmu'] = None\n"
        "from squeal_model.cli import main\n"
        "assert main(['analyse', '--json']) == 0\n"
        "sys.exit(main(['fmu', 'build', '--out', 'x']))"
    )
    assert proc.returncode == 2, proc.stderr
    assert "invalid choice: 'fmu'" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_fmu_registers_its_command_through_the_entry_point_group() -> None:
    names = {ep.name: ep.value for ep in entry_points(group=COMMAND_GROUP)}
    assert names.get("fmu") == "fmu.cli:register"
    proc = _run("from squeal_model.cli import main; main(['fmu', 'build', '--help'])")
    assert "--out DIR" in proc.stdout


# -- one field source -------------------------------------------------------------------


def test_field_sources(tmp_path: Path) -> None:
    p = make_params("paper", {"nx": 40, "nz": 30})
    assert resolve_field(p, None) is None
    assert resolve_field(p, HomogeneousField()) is None
    drawn = resolve_field(p, PatchField(sigma_pa=500e6, patch_m=2e-3, seed=3))
    expected = sample_cell_modulus(p, 500e6, 2e-3, np.random.default_rng(np.random.SeedSequence(3)))
    assert drawn is not None
    np.testing.assert_array_equal(drawn, expected)
    np.testing.assert_array_equal(resolve_field(p, ArrayField(expected)), expected)
    np.save(tmp_path / "e.npy", expected)
    np.testing.assert_array_equal(resolve_field(p, FileField(tmp_path / "e.npy")), expected)
    with pytest.raises(FieldShapeError):
        resolve_field(p, ArrayField(expected[:, :-1]))
    with pytest.raises(InvalidParameterError, match="seed: must be a whole number >= 0, got -1"):
        resolve_field(p, PatchField(sigma_pa=500e6, patch_m=2e-3, seed=-1))


# -- the linearised time response -----------------------------------------------------------


def test_state_matrix_eigenvalues_are_the_modes() -> None:
    p = make_params("paper")
    a = analyse(p, mu=0.3)
    A = state_matrix(p, a.equilibrium.stiffness)
    s = np.linalg.eigvals(A)
    upper = sorted(s[s.imag > 0], key=lambda z: (z.imag, z.real))
    assert [z.imag / (2 * np.pi) for z in upper] == pytest.approx([m.frequency_hz for m in a.modes], rel=1e-9)
    assert max(z.real for z in s) == pytest.approx(max(m.growth_rate_per_s for m in a.modes), rel=1e-6)


def test_propagation_composes_and_starts_at_identity() -> None:
    p = make_params("paper")
    A = state_matrix(p, analyse(p, mu=0.2).equilibrium.stiffness)
    x = np.array([1e-6, 0, 0, 0, 0, 0])
    np.testing.assert_allclose(transition_matrix(A, 0.0), np.eye(6), atol=0)
    np.testing.assert_allclose(propagate(A, propagate(A, x, 1e-4), 2e-4), propagate(A, x, 3e-4), rtol=1e-9, atol=1e-18)
    with pytest.raises(InvalidParameterError, match="dt_s: time step must be finite and >= 0"):
        transition_matrix(A, -1.0)
    with pytest.raises(InvalidParameterError, match="stiffness"):
        state_matrix(p, np.eye(2))


# -- one validation helper, errors in the tree ------------------------------------------


def test_scalar_validation_messages() -> None:
    assert real("x", np.float32(2.5), positive=True) == 2.5
    assert whole("n", np.int64(3), minimum=1) == 3
    for call, message in [
        (lambda: real("x", "1"), "x: must be a number, got '1'"),
        (lambda: real("x", True), "x: must be a number, got True"),
        (lambda: real("x", float("nan")), "x: must be finite, got nan"),
        (lambda: real("k", -1.0, positive=True), "k: must be positive, got -1"),
        (lambda: real("mu", -0.5, minimum=0.0, what="friction coefficient"), "mu: friction coefficient must be"),
        (lambda: whole("n", 2.0, minimum=1), "n: must be a whole number >= 1, got 2.0"),
        (lambda: whole("n", 11, minimum=1, maximum=10), "n: must be a whole number >= 1 and <= 10, got 11"),
    ]:
        with pytest.raises(InvalidParameterError) as info:
            call()
        assert str(info.value).startswith(message)


def test_former_bare_value_errors_are_squeal_errors() -> None:
    p = make_params("paper", {"nx": 10, "nz": 4})
    with pytest.raises(FieldShapeError, match="column_stiffness has 9 columns"):
        solve_equilibrium_batch(p, np.ones((1, 9)), np.array([0.3]))
    with pytest.raises(InvalidParameterError, match="cells: must be 'columns' or 'cells'"):
        PatchSampler(p, 1e8, 1e-3, cells="rows")


def test_output_error_is_a_squeal_error_and_an_os_error() -> None:
    assert issubclass(OutputError, SquealError) and issubclass(OutputError, OSError)


def test_version_comes_from_the_distribution() -> None:
    from importlib.metadata import version

    assert squeal_model.__version__ == version("squeal")
