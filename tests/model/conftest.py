"""Fixtures of the model tests: random and strongly varying stiffness fields."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from squeal_model import ModelParams, homogeneous_field, make_params, sample_cell_modulus


@dataclass(frozen=True)
class FieldCase:
    """A stiffness field with the parameters and friction coefficient to analyse it at."""

    name: str
    params: ModelParams
    modulus_pa: np.ndarray
    mu: float


def gradient_field(params: ModelParams, gradient: float, rng: np.random.Generator | None = None) -> np.ndarray:
    """``E0 exp(gradient (x/L - 1/2))`` along x, optionally with a random factor per row."""
    xs = (np.arange(params.nx) + 0.5) / params.nx
    rows = np.ones((params.nz, 1)) if rng is None else rng.uniform(0.5, 1.5, (params.nz, 1))
    return params.young_modulus_pa * np.exp(gradient * (xs - 0.5))[None, :] * rows


def field_cases() -> list[FieldCase]:
    """Homogeneous, random patch and strongly graded fields on coarse grids."""
    small = make_params("paper", {"nx": 30, "nz": 20})
    odd = make_params("paper", {"nx": 37, "nz": 13})
    cases = [FieldCase(f"homogeneous-mu{mu}", small, homogeneous_field(small), mu) for mu in (0.0, 0.2, 0.3, 0.5)]
    seed = 0
    for sigma_mpa, patch_mm in ((100, 1.5), (500, 0.7), (1000, 1.3), (1000, 4.0), (800, 0.05), (1000, 40.0)):
        for p in (small, odd):
            seed += 1
            rng = np.random.default_rng(np.random.SeedSequence(seed))
            E = sample_cell_modulus(p, sigma_mpa * 1e6, patch_mm * 1e-3, rng)
            cases.append(FieldCase(f"patch-{sigma_mpa}MPa-{patch_mm}mm-{p.nx}x{p.nz}", p, E, 0.3))
    rng = np.random.default_rng(42)
    for gradient in (-8.0, -5.0, 3.0, 8.0):
        for mu in (0.0, 0.3):
            cases.append(FieldCase(f"gradient{gradient:+g}-mu{mu}", small, gradient_field(small, gradient, rng), mu))
    lognormal = small.young_modulus_pa * rng.lognormal(0.0, 1.0, (small.nz, small.nx))
    cases.append(FieldCase("lognormal-cells", small, lognormal, 0.3))
    return cases


FIELD_CASES = field_cases()


@pytest.fixture(params=FIELD_CASES, ids=[c.name for c in FIELD_CASES])
def field_case(request: pytest.FixtureRequest) -> FieldCase:
    """One of :data:`FIELD_CASES`."""
    return request.param
