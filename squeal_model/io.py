"""Reading user-supplied stiffness fields from files (spec section 5).

The one place of the core that touches files besides the CLI; the CLI, the FMU
and the service call it so that every face rejects a bad file with the same words.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from .errors import FieldFileError
from .fields import validate_field
from .params import ModelParams

__all__ = ["parse_field", "read_field"]


def parse_field(data: bytes, params: ModelParams, *, name: str = "field") -> np.ndarray:
    """Parse a field from the bytes of a ``.npy`` file or a CSV text.

    Parameters
    ----------
    data
        File contents: NumPy ``.npy`` (detected by its magic bytes) or CSV with
        ``nz`` rows of ``nx`` values in Pa.
    params
        Model parameters (for the expected shape).
    name
        Name of the source, used in error messages.

    Returns
    -------
    numpy.ndarray
        ``(nz, nx)`` cell moduli (Pa).

    Raises
    ------
    FieldFileError
        The contents cannot be parsed.
    FieldShapeError, FieldValueError
        Wrong shape, non-finite or negative values.
    """
    if data.startswith(b"\x93NUMPY"):
        try:
            E = np.load(io.BytesIO(data), allow_pickle=False)
        except Exception as exc:  # numpy raises several types for corrupt files
            raise FieldFileError(f"{name}: not a readable .npy array ({exc})") from exc
    else:
        try:
            text = data.decode("utf-8-sig")
        except UnicodeDecodeError as exc:
            raise FieldFileError(f"{name}: neither a .npy file nor UTF-8 CSV text") from exc
        rows = [line for line in text.splitlines() if line.strip() and not line.lstrip().startswith("#")]
        if not rows:
            raise FieldFileError(f"{name}: the CSV file is empty; expected {params.nz} rows of {params.nx} values (Pa)")
        values = []
        for number, line in enumerate(rows, start=1):
            try:
                values.append([float(v) for v in line.replace(";", ",").split(",")])
            except ValueError as exc:
                raise FieldFileError(f"{name}: CSV row {number} has a value that is not a number ({exc})") from exc
        widths = {len(r) for r in values}
        if len(widths) != 1:
            raise FieldFileError(
                f"{name}: CSV rows have different numbers of values ({sorted(widths)}); expected {params.nx} each"
            )
        E = np.array(values)
    return validate_field(E, params)


def read_field(path: str | Path, params: ModelParams) -> np.ndarray:
    """Read a ``(nz, nx)`` field in Pa from a ``.npy`` or CSV file.

    Raises
    ------
    FieldFileError
        Missing or unreadable file, or unparsable contents.
    FieldShapeError, FieldValueError
        Wrong shape, non-finite or negative values.
    """
    p = Path(path)
    if not p.is_file():
        raise FieldFileError(f"field file {str(p)!r} does not exist or is not a file")
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise FieldFileError(f"field file {str(p)!r} cannot be read: {exc.strerror}") from exc
    return parse_field(data, params, name=f"field file {str(p)!r}")
