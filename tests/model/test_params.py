"""Parameters: validation naming the parameter, presets, overrides."""

from __future__ import annotations

import math

import numpy as np
import pytest

from squeal_model import PRESETS, InvalidParameterError, ModelParams, make_params, preset_names

POSITIVE = [
    "disc_mass_kg",
    "disc_stiffness_n_per_m",
    "pad_mass_kg",
    "pad_inertia_kg_m2",
    "support_spacing_m",
    "pad_length_m",
    "pad_width_m",
    "pad_thickness_m",
    "young_modulus_pa",
]
NON_NEGATIVE = ["support_stiffness_1_n_per_m", "support_stiffness_2_n_per_m", "friction_arm_m"]
ALL = ModelParams.names()

# spec section 7, as printed in the paper
PRINTED = {
    "disc_mass_kg": 3.88,
    "disc_stiffness_n_per_m": 4.85e8,
    "pad_mass_kg": 0.07,
    "pad_inertia_kg_m2": 4.43e-6,
    "support_stiffness_1_n_per_m": 256e3,
    "support_stiffness_2_n_per_m": 256e3,
    "support_spacing_m": 0.020,
    "support_displacement_m": 0.5e-3,
    "pad_length_m": 0.030,
    "pad_width_m": 0.020,
    "pad_thickness_m": 0.010,
    "young_modulus_pa": 3000e6,
    "nx": 300,
    "nz": 200,
}
CALIBRATED = ("disc_stiffness_n_per_m", "pad_inertia_kg_m2", "friction_arm_m", "pad_offset_m")


def test_names_are_those_of_spec_section_7() -> None:
    damping = {"disc_damping_ratio", "pad_damping_ratio", "tilt_damping_ratio"}  # section 10, default 0
    geometry = {"chamfer_leading_m", "chamfer_trailing_m", "slot_width_m", "slot_position_m"}  # section 12
    assert set(ALL) == set(PRINTED) | {"friction_arm_m", "pad_offset_m"} | damping | geometry


@pytest.mark.parametrize("name", POSITIVE)
@pytest.mark.parametrize("value", [0.0, -1.0])
def test_non_positive_values_are_rejected(name: str, value: float) -> None:
    with pytest.raises(InvalidParameterError, match=name) as info:
        make_params("paper", {name: value})
    assert info.value.name == name
    assert isinstance(info.value, ValueError)


@pytest.mark.parametrize("name", NON_NEGATIVE)
def test_negative_values_are_rejected(name: str) -> None:
    with pytest.raises(InvalidParameterError, match=name):
        make_params("paper", {name: -1e-3})
    make_params("paper", {name: 0.0})  # zero is allowed for one support, or no friction arm


def test_both_supports_zero_is_rejected() -> None:
    with pytest.raises(InvalidParameterError, match="support_stiffness"):
        make_params("paper", {"support_stiffness_1_n_per_m": 0.0, "support_stiffness_2_n_per_m": 0.0})


@pytest.mark.parametrize("name", [n for n in ALL if n not in ("nx", "nz")])
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, True, "1.0", None, [1.0]])
def test_non_finite_and_non_numbers_are_rejected(name: str, value: object) -> None:
    with pytest.raises(InvalidParameterError, match=name) as info:
        make_params("paper", {name: value})
    assert info.value.name == name


@pytest.mark.parametrize("name", ["nx", "nz"])
@pytest.mark.parametrize("value", [1, 0, -5, 2.0, 30.5, True, math.nan, "30", 10**9])
def test_bad_grid_sizes_are_rejected(name: str, value: object) -> None:
    with pytest.raises(InvalidParameterError, match=name):
        make_params("paper", {name: value})


def test_smallest_grid_and_numpy_scalars_are_accepted() -> None:
    p = make_params("paper", {"nx": np.int64(2), "nz": 2, "disc_mass_kg": np.float32(4.0)})
    assert (p.nx, p.nz) == (2, 2) and type(p.nx) is int and type(p.disc_mass_kg) is float


def test_unknown_names_and_presets() -> None:
    with pytest.raises(InvalidParameterError, match="disc_mass") as info:
        make_params("paper", {"disc_mass": 3.0})
    assert info.value.name == "disc_mass"
    with pytest.raises(InvalidParameterError, match="preset") as info:
        make_params("papr")
    assert "paper" in str(info.value)
    with pytest.raises(InvalidParameterError, match="colour"):
        make_params().replace(colour=1)


def test_params_are_immutable_and_replace_validates(paper) -> None:
    with pytest.raises(AttributeError):
        paper.disc_mass_kg = 1.0  # type: ignore[misc]
    assert paper.replace(disc_mass_kg=5.0).disc_mass_kg == 5.0
    assert paper.disc_mass_kg == PRINTED["disc_mass_kg"]
    with pytest.raises(InvalidParameterError, match="disc_mass_kg"):
        paper.replace(disc_mass_kg=-5.0)


def test_presets_differ_only_where_the_spec_says() -> None:
    assert set(preset_names()) >= {"paper", "paper-as-printed"}
    paper = make_params("paper").to_dict()
    printed = make_params("paper-as-printed").to_dict()
    differ = {n for n in ALL if paper[n] != printed[n]}
    assert differ == {"disc_stiffness_n_per_m", "pad_inertia_kg_m2"}
    for name, value in PRINTED.items():
        assert printed[name] == value, name
        if name not in CALIBRATED:
            assert paper[name] == value, name
    assert paper["friction_arm_m"] == printed["friction_arm_m"] > 0
    assert paper["pad_offset_m"] == printed["pad_offset_m"] != 0
    # the calibrated disc stiffness is far from the printed one (sqrt(Kd/Md) = 1.78 kHz)
    assert math.sqrt(printed["disc_stiffness_n_per_m"] / printed["disc_mass_kg"]) / (2 * math.pi) < 2000
    assert math.sqrt(paper["disc_stiffness_n_per_m"] / paper["disc_mass_kg"]) / (2 * math.pi) > 4000


def test_to_dict_round_trips_through_overrides(paper) -> None:
    d = paper.to_dict()
    assert tuple(d) == ALL
    assert make_params("paper-as-printed", d) == paper
    assert ModelParams(**d) == paper
    assert dict(PRESETS["paper"]) == d


def test_derived_geometry(paper) -> None:
    assert paper.dx_m == pytest.approx(1e-4)
    assert paper.dz_m == pytest.approx(1e-4)
    x = paper.column_x_m
    assert x[0] == pytest.approx(paper.pad_offset_m - 0.015 + 0.5e-4)
    assert x[-1] == pytest.approx(paper.pad_offset_m + 0.015 - 0.5e-4)
    x1, x2 = paper.support_arms_m
    assert x1 == pytest.approx(0.01 - paper.pad_offset_m) and x2 == pytest.approx(0.01 + paper.pad_offset_m)


def test_a_centre_of_mass_no_rig_has_is_rejected() -> None:
    from squeal_model import InvalidParameterError, make_params

    # before: pad_offset_m = 1 on the 30 mm pad was accepted and gave a 530 kHz mode
    with pytest.raises(InvalidParameterError, match=r"pad_offset_m: 1 m puts the pad centre more than one pad length"):
        make_params("paper", {"pad_offset_m": 1.0})
    assert make_params("paper", {"pad_offset_m": -0.03}).pad_offset_m == -0.03
