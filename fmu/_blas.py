"""Run a block with single-threaded OpenBLAS in the calling thread (best effort).

numpy and scipy wheels each bundle their own OpenBLAS. A step alternates numpy's
(equilibrium, eigenvalues) and scipy's (``expm``), so on a small, busy machine each
library's worker threads spin while the other's wait for a core: a 6 x 6 exponential
then costs tens of milliseconds instead of tens of microseconds. The matrices of a step
are tiny, so one thread is the fastest anyway. ``openblas_set_num_threads_local`` (OpenBLAS
>= 0.3.27) sets the count for the calling thread only and returns the previous one, which
is restored afterwards: the importer's other threads and later calls are unaffected.
Where the libraries are not found (another BLAS, another layout) this does nothing.
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import scipy

__all__ = ["single_threaded_blas"]


def _local_setters() -> list[Callable[[int], int]]:
    setters: list[Callable[[int], int]] = []
    for package in (np, scipy):
        if package.__file__ is None:
            continue
        libs = Path(package.__file__).resolve().parent.parent / f"{package.__name__}.libs"
        for lib in sorted(libs.glob("*openblas*")) if libs.is_dir() else []:
            try:
                setter = ctypes.CDLL(str(lib)).openblas_set_num_threads_local
            except (OSError, AttributeError):
                continue
            setter.argtypes = [ctypes.c_int]
            setter.restype = ctypes.c_int
            setters.append(setter)
    return setters


_SETTERS = _local_setters()


@contextmanager
def single_threaded_blas() -> Iterator[None]:
    """Limit the bundled OpenBLAS libraries to one thread for the calling thread, then restore."""
    previous = [setter(1) for setter in _SETTERS]
    try:
        yield
    finally:
        for setter, count in zip(_SETTERS, previous, strict=True):
            setter(count)
