"""Shared fixtures."""

from __future__ import annotations

import pytest

from squeal_model import ModelParams, make_params


@pytest.fixture(scope="session")
def paper() -> ModelParams:
    """The calibrated ``paper`` preset."""
    return make_params("paper")


@pytest.fixture(scope="session")
def small() -> ModelParams:
    """The paper preset on a coarse 30 x 20 spring grid (fast tests)."""
    return make_params("paper", {"nx": 30, "nz": 20})
