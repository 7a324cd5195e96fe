"""The native FMUs' field reader reads exactly what the core reads (``squeal_model.io.parse_field``; marker ``fmu``).

The C reader is called through the test entry point ``squeal_native_parse_field`` on the bytes of a
file and compared with the core on the same bytes: the same fields accepted (bit for bit), the same
rejected, with the core's message (for an unreadable ``.npy`` file the core appends numpy's own
exception text, which the C reader replaces by its reason). A bounded, seeded fuzz run mutates
valid files and draws random bytes.
"""

from __future__ import annotations

import ctypes
import io
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from fmu.native.build import compile_test_library, linux_compiler
from squeal_model import ModelParams, SquealError, make_params
from squeal_model.io import parse_field

from .conftest import Driver
from .native_support import NAMES, missing

pytestmark = [
    pytest.mark.fmu,
    pytest.mark.skipif(missing(linux_compiler() is None), reason="no C compiler (gcc/cc) to build the native FMU"),
]

PARAMS = make_params("paper", {"nx": 4, "nz": 3})
UNREADABLE = "field: not a readable .npy array"


class Reader:
    """``squeal_native_parse_field`` through ctypes."""

    def __init__(self, library: Path) -> None:
        self.lib = ctypes.CDLL(str(library))
        dbl = ctypes.POINTER(ctypes.c_double)
        self.lib.squeal_native_parse_field.argtypes = [ctypes.c_char_p, ctypes.c_size_t, dbl, dbl, ctypes.c_char_p]
        self.lib.squeal_native_parse_field.restype = ctypes.c_int

    def parse(self, data: bytes, params: ModelParams = PARAMS) -> np.ndarray | str:
        """The field, or the message of the rejection."""
        values = np.array([float(getattr(params, n)) for n in NAMES])
        out = np.zeros(params.nz * params.nx)
        msg = ctypes.create_string_buffer(512)
        ptr = ctypes.POINTER(ctypes.c_double)
        code = self.lib.squeal_native_parse_field(
            data, len(data), values.ctypes.data_as(ptr), out.ctypes.data_as(ptr), msg
        )
        return out.reshape(params.nz, params.nx) if code == 0 else msg.value.decode("utf-8", "replace")


@pytest.fixture(scope="module")
def reader(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Reader]:
    yield Reader(compile_test_library(tmp_path_factory.mktemp("reader") / "squeal_native_reader.so"))


def core(data: bytes, params: ModelParams = PARAMS) -> np.ndarray | str:
    try:
        return parse_field(data, params, name="field")
    except SquealError as exc:
        return str(exc)


def assert_agrees(reader: Reader, data: bytes, params: ModelParams = PARAMS) -> None:
    want, got = core(data, params), reader.parse(data, params)
    if isinstance(want, str):
        assert isinstance(got, str), f"the core rejects ({want}), the native reader accepts {data[:120]!r}"
        if want.startswith(UNREADABLE):
            assert got.startswith(UNREADABLE), (got, want, data[:120])
        else:
            assert got == want, data[:120]
    else:
        assert not isinstance(got, str), f"the core accepts, the native reader says {got!r} for {data[:120]!r}"
        np.testing.assert_array_equal(got, want)


def npy(array: np.ndarray, version: tuple[int, int] | None = None) -> bytes:
    buffer = io.BytesIO()
    if version is None:
        np.save(buffer, array)
    else:
        np.lib.format.write_array(buffer, array, version=version)
    return buffer.getvalue()


FIELD = 1e9 * (1.0 + np.arange(12.0).reshape(3, 4))


# -- the cases ------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "data",
    [
        npy(np.ones((3, 4, 2))),
        npy(np.ones(12)),
        npy(np.float64(3.0)),
        npy(np.ones((4, 3))),
        npy(np.ones((3, 4)))[:-8],  # one value short
        npy(np.ones((3, 4))).replace(b"(3, 4)", b"(3, 4, 9999999999)", 1),
        npy(np.ones((3, 4))).replace(b"(3, 4)", b"(3, -4)", 1),
        npy(np.ones((3, 4))).replace(b"False", b"0    ", 1),
        npy(np.ones((3, 4))).replace(b"'<f8'", b"'|O' ", 1),
        npy(np.ones((3, 4), dtype=bool)),
        npy(np.ones((3, 4), dtype=complex)),
    ],
    ids=[
        "3d",
        "1d",
        "0d",
        "transposed",
        "short",
        "huge-dim",
        "negative",
        "order-not-bool",
        "object",
        "bool",
        "complex",
    ],
)
def test_npy_files_of_the_wrong_shape_or_kind_are_rejected_as_the_core_does(reader: Reader, data: bytes) -> None:
    assert isinstance(core(data), str)
    assert_agrees(reader, data)


@pytest.mark.parametrize(
    "array",
    [
        FIELD,
        FIELD.astype(np.float32),
        (FIELD / 1e9).astype(np.float16),
        (FIELD / 1e6).astype(np.int64),
        (FIELD / 1e6).astype(np.int32),
        (FIELD / 1e8).astype(np.uint8),
        (FIELD / 1e6).astype(">i4"),
        FIELD.astype(">f8"),
        np.asfortranarray(FIELD),
        FIELD.astype(np.longdouble),
    ],
    ids=["f8", "f4", "f2", "i8", "i4", "u1", ">i4", ">f8", "fortran", "f16"],
)
def test_numeric_npy_files_read_as_the_core_reads_them(reader: Reader, array: np.ndarray) -> None:
    data = npy(array)
    assert not isinstance(core(data), str)
    assert_agrees(reader, data)
    assert_agrees(reader, npy(array, version=(2, 0)))
    assert_agrees(reader, data + b"trailing bytes the core ignores")


@pytest.mark.parametrize(
    "text",
    [
        "0x1p31,1,2,3\n1,2,3,4\n1,2,3,4\n",
        "1e9, 2e9 ,3e9;4e9\n# comment\n\n1_000,2.,.5,+6E2\n1,2,3,inf\n",
        "1,2,3,4\n1,2,3,4\n1,2,3,nan\n",
        "1,2,3,4\n1,2,3,-4\n1,2,3,4\n",
        "1,2,3\n1,2,3,4\n1,2\n",
        "1,2,3,4\n1,,3,4\n1,2,3,4\n",
        "1,2,3,4\r\n1,2,3,4\r\n1,2,3,4\r\n",
        "\ufeff1,2,3,4\n1,2,3,4\n1,2,3,4\n",
        "1,2,3,4\n1,2,3,4\n",
        "# nothing\n\n",
        "1,2,3,1__0\n1,2,3,4\n1,2,3,4\n",
        "1,2,3,1_0\n1,2,3,4\n1,2,3,4\n",
        "1,2,3,4\x0b1,2,3,4\x0c1,2,3,4\n",
        "1,2,3,'4'\n1,2,3,4\n1,2,3,4\n",
        "0,0,0,0\n0,0,0,0\n0,0,0,0\n",
        "1,2,3,Infinity\n1,2,3,4\n1,2,3,4\n",
        "1,2,3,1e\n1,2,3,4\n1,2,3,4\n",
        "1,2,3,4\n1,2,3,4\n1,2,3,4 5\n",
    ],
)
def test_csv_cells_are_python_float_literals(reader: Reader, text: str) -> None:
    assert_agrees(reader, text.encode("utf-8"))


def test_non_utf8_text_is_rejected(reader: Reader) -> None:
    data = "1,2,3,4\n1,2,3,4\n1,2,3,4é\n".encode("latin-1")
    assert core(data) == "field: neither a .npy file nor UTF-8 CSV text"
    assert_agrees(reader, data)


def test_a_directory_as_field_file_is_not_a_file(tmp_path: Path, native_dirs: dict[int, Path]) -> None:
    """fopen succeeds on a Linux directory; the reader used to ask malloc for 2^63 bytes."""
    from fmpy.fmi1 import FMICallException

    for version in (2, 3):
        d = Driver(version, native_dirs[version])
        try:
            d.setup(nx=4, nz=3, field_file=str(tmp_path))
            with pytest.raises(FMICallException):
                d.fmu.exitInitializationMode()
            assert f"field file '{tmp_path}' does not exist or is not a file" in d.log_text()
        finally:
            d.close()


# -- a bounded fuzz run ---------------------------------------------------------------------------
def _bases() -> list[bytes]:
    return [
        npy(FIELD),
        npy(FIELD.astype(np.float32)),
        npy((FIELD / 1e6).astype(">i8")),
        npy(np.asfortranarray(FIELD)),
        npy(FIELD, version=(3, 0)),
    ]


def test_fuzz_mutated_npy_headers_agree_with_the_core(reader: Reader) -> None:
    rng = np.random.default_rng(2026)
    accepted = 0
    for base in _bases():
        header_end = base.index(b"\n") + 1
        for _ in range(80):
            data = bytearray(base)
            for _ in range(int(rng.integers(1, 3))):
                pos = int(rng.integers(0, header_end))
                data[pos] ^= 1 << int(rng.integers(0, 8))
            accepted += not isinstance(core(bytes(data)), str)
            assert_agrees(reader, bytes(data))
    assert accepted > 0  # some flips (padding spaces, quotes) leave a valid file: both must read it


def test_fuzz_random_bytes_and_csv_agree_with_the_core(reader: Reader) -> None:
    rng = np.random.default_rng(7)
    alphabet = list(b"0123456789.eE+-_,;# \t\r\nxainfINF'")
    base = b"1e9,2e9,3e9,4e9\n5e9,6e9,7e9,8e9\n9e9,1e10,1.1e10,1.2e10\n"
    for _ in range(150):
        size = int(rng.integers(0, 120))
        data = bytes(rng.integers(0, 256, size=size, dtype=np.uint8))
        if rng.random() < 0.3:
            data = b"\x93NUMPY" + data
        assert_agrees(reader, data)
    for _ in range(300):
        data = bytearray(base)
        for _ in range(int(rng.integers(1, 4))):
            data[int(rng.integers(0, len(data)))] = alphabet[int(rng.integers(0, len(alphabet)))]
        assert_agrees(reader, bytes(data))
