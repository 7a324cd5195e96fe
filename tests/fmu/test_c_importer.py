"""Both FMUs driven from C (``tests/fmu/c_harness``): dlopen, FMI calls, every status checked (marker ``fmu``)."""

from __future__ import annotations

from pathlib import Path

import pytest

from squeal_model import make_params

from .c_harness import ExtractedFmu, run_harness
from .test_fmu import REAL_OUTPUTS, assert_matches, expected_outputs

pytestmark = pytest.mark.fmu

SMALL = make_params("paper", {"nx": 30, "nz": 20})


def _set(fmu: ExtractedFmu, name: str, value: float | int) -> str:
    if name in ("nx", "nz"):
        return f"{'set_int' if fmu.version == 2 else 'set_uint64'} {fmu.vr(name)} {value}"
    return f"{'set_real' if fmu.version == 2 else 'set_float64'} {fmu.vr(name)} {value!r}"


def _get_reals(fmu: ExtractedFmu, names: list[str]) -> str:
    return f"{'get_real' if fmu.version == 2 else 'get_float64'} " + " ".join(str(fmu.vr(n)) for n in names)


def _start(fmu: ExtractedFmu, **values: float | int) -> list[str]:
    return ["instantiate", *(_set(fmu, n, v) for n, v in values.items()), "enter_init", "exit_init"]


def test_outputs_in_a_c_importer_match_the_library(c_harness: Path, unzipped: dict[int, Path], version: int) -> None:
    fmu = ExtractedFmu(unzipped[version])
    script = [
        *_start(fmu, nx=30, nz=20, mu=0.25),
        _get_reals(fmu, REAL_OUTPUTS),
        _set(fmu, "mu", 0.3),
        "do_step 0 1e-4",
        _get_reals(fmu, REAL_OUTPUTS),
        "terminate",
        "free",
    ]
    result = run_harness(c_harness, fmu, script)
    assert result.ok, result.describe()
    gets = [c for c in result.calls if c.call.startswith("get_")]
    for call, mu in zip(gets, (0.25, 0.3), strict=True):
        got = dict(zip(REAL_OUTPUTS, call.values, strict=True))
        want = {k: v for k, v in expected_outputs(SMALL, mu).items() if k in REAL_OUTPUTS}
        assert_matches(got, want, f"C importer, mu = {mu}")
