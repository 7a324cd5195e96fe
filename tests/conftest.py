"""Shared fixtures."""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, settings

from squeal_model import ModelParams, make_params

# One Hypothesis profile for every run, local or CI: the same examples each time (derandomised, no
# example database), so a run passes or fails the same way everywhere. Without this, Hypothesis picks
# its own "ci" profile when CI is set and random examples otherwise. `--hypothesis-profile=explore`
# searches new random examples (more of them) when you want to hunt for counterexamples.
settings.register_profile(
    "squeal",
    max_examples=60,
    deadline=None,
    derandomize=True,
    database=None,
    print_blob=True,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.register_profile("explore", settings.get_profile("squeal"), derandomize=False, max_examples=1000)
settings.load_profile("squeal")


@pytest.fixture(scope="session")
def paper() -> ModelParams:
    """The calibrated ``paper`` preset."""
    return make_params("paper")


@pytest.fixture(scope="session")
def small() -> ModelParams:
    """The paper preset on a coarse 30 x 20 spring grid (fast tests)."""
    return make_params("paper", {"nx": 30, "nz": 20})
