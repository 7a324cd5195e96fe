"""User-supplied stiffness fields: .npy and CSV files, and every way they can be wrong."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from squeal_model import FieldError, FieldFileError, FieldShapeError, FieldValueError, SquealError, analyse
from squeal_model.io import parse_field, read_field


@pytest.fixture
def field(small) -> np.ndarray:
    rng = np.random.default_rng(0)
    return small.young_modulus_pa * rng.uniform(0.5, 1.5, (small.nz, small.nx))


def _csv(E: np.ndarray) -> str:
    return "\n".join(",".join(repr(float(v)) for v in row) for row in E) + "\n"


def test_npy_round_trip_and_same_analysis(tmp_path: Path, small, field) -> None:
    path = tmp_path / "field.npy"
    np.save(path, field)
    E = read_field(path, small)
    np.testing.assert_array_equal(E, field)
    assert analyse(small, mu=0.3, modulus_pa=E).to_dict() == analyse(small, mu=0.3, modulus_pa=field).to_dict()


def test_csv_round_trip(tmp_path: Path, small, field) -> None:
    path = tmp_path / "field.csv"
    path.write_text("# E in Pa, rows along z, column 0 at the leading edge\n" + _csv(field))
    np.testing.assert_array_equal(read_field(path, small), field)


def test_csv_with_semicolons_and_integers(tmp_path: Path, small) -> None:
    path = tmp_path / "field.csv"
    path.write_text("\n".join(";".join(["3000000000"] * small.nx) for _ in range(small.nz)))
    np.testing.assert_array_equal(read_field(path, small), np.full((small.nz, small.nx), 3e9))


def test_integer_npy_is_accepted(tmp_path: Path, small) -> None:
    path = tmp_path / "int.npy"
    np.save(path, np.full((small.nz, small.nx), 3_000_000_000, dtype=np.int64))
    assert read_field(path, small).dtype == float


@pytest.mark.parametrize("shape", [(20, 31), (19, 30), (30, 20), (600,), (2, 20, 30)])
def test_wrong_shape(tmp_path: Path, small, shape) -> None:
    path = tmp_path / "f.npy"
    np.save(path, np.full(shape, 3e9))
    with pytest.raises(FieldShapeError, match=r"shape .*expected \(nz, nx\) = \(20, 30\)"):
        read_field(path, small)


def test_wrong_shape_csv(tmp_path: Path, small) -> None:
    path = tmp_path / "f.csv"
    path.write_text(_csv(np.full((small.nz - 1, small.nx), 3e9)))
    with pytest.raises(FieldShapeError, match="shape"):
        read_field(path, small)


@pytest.mark.parametrize(("value", "words"), [(np.nan, "finite"), (np.inf, "finite"), (-1.0, "negative")])
def test_bad_values(tmp_path: Path, small, field, value: float, words: str) -> None:
    E = field.copy()
    E[3, 7] = value
    for path in (tmp_path / "f.npy", tmp_path / "f.csv"):
        if path.suffix == ".npy":
            np.save(path, E)
        else:
            path.write_text(_csv(E))
        with pytest.raises(FieldValueError, match=words) as info:
            read_field(path, small)
        assert "row 3, column 7" in str(info.value)


def test_all_zero_field(tmp_path: Path, small) -> None:
    path = tmp_path / "zero.npy"
    np.save(path, np.zeros((small.nz, small.nx)))
    with pytest.raises(FieldValueError, match="zero"):
        read_field(path, small)


def test_string_npy(tmp_path: Path, small) -> None:
    path = tmp_path / "s.npy"
    np.save(path, np.full((small.nz, small.nx), "3e9"))
    with pytest.raises(FieldValueError, match="numbers"):
        read_field(path, small)


@pytest.mark.parametrize(
    ("content", "words"),
    [
        (b"", "empty"),
        (b"\n\n  \n# only a comment\n", "empty"),
        (b"a,b,c\n1,2,3\n", "not a number"),
        (b"1,2,3\n4,5\n", "different numbers of values"),
        (b"\xff\xfe\x00garbage\x81", "neither a .npy file nor UTF-8"),
        (b"\x93NUMPY\x01\x00garbage", "not a readable .npy"),
    ],
    ids=["empty", "blank", "header", "ragged", "binary", "corrupt-npy"],
)
def test_unparsable_files(tmp_path: Path, small, content: bytes, words: str) -> None:
    path = tmp_path / "bad.csv"
    path.write_bytes(content)
    with pytest.raises(FieldFileError, match=words) as info:
        read_field(path, small)
    assert str(path) in str(info.value)


def test_pickled_npy_is_refused(tmp_path: Path, small) -> None:
    path = tmp_path / "obj.npy"
    np.save(path, np.array([{"a": 1}], dtype=object), allow_pickle=True)
    with pytest.raises(FieldFileError, match=r"\.npy"):
        read_field(path, small)


def test_missing_file_and_directory(tmp_path: Path, small) -> None:
    with pytest.raises(FieldFileError, match="does not exist"):
        read_field(tmp_path / "nope.npy", small)
    with pytest.raises(FieldFileError, match="not a file"):
        read_field(tmp_path, small)


def test_parse_field_names_its_source(small) -> None:
    with pytest.raises(FieldFileError, match=r"upload\.csv"):
        parse_field(b"x", small, name="upload.csv")


def test_error_classes() -> None:
    for cls in (FieldShapeError, FieldValueError):
        assert issubclass(cls, FieldError) and issubclass(cls, ValueError) and issubclass(cls, SquealError)
    assert issubclass(FieldFileError, ValueError) and issubclass(FieldFileError, SquealError)
