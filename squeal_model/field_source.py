"""Where a stiffness field comes from: the one field source of the CLI, the service, the FMU and the paper.

A :class:`FieldSpec` says how to obtain the ``(nz, nx)`` cell Young moduli of one
configuration; :func:`resolve_field` turns it into the array the analyses take
(``None`` for the homogeneous pad, which the analyses treat as ``E0`` everywhere):

- :class:`HomogeneousField`: every cell at ``E0`` (spec section 5, ``sigma = 0``);
- :class:`ArrayField`: cell moduli given as an array (Pa);
- :class:`FileField`: a ``.npy`` or CSV file (:func:`squeal_model.io.read_field`);
- :class:`PatchField`: one seeded random patch field (spec section 5),
  ``sample_cell_modulus(params, sigma, patch, default_rng(SeedSequence(seed)))``, the
  field of ``squeal analyse --sigma-mpa S --patch-mm P --seed N``;
- :class:`CorrelatedField`: sample ``i`` of a correlated random field (spec section 11),
  exactly the field a study with that seed analyses as its sample ``i``;
- :class:`StudyPatchField`: sample ``i`` of the patch fields drawn from a study's random
  streams (spec section 6), the maps ``squeal field --patch-mm`` writes.

The two study-stream kinds also give many samples at once (:meth:`CorrelatedField.cells`,
:meth:`StudyPatchField.cells`; :func:`study_fields` picks the kind), which is how
``squeal field`` writes its ``(K, nz, nx)`` array.

A new kind of field (e.g. a correlated random field) is one more frozen dataclass
deriving from :class:`FieldSpec` with a :meth:`~FieldSpec.modulus` method; every face
that takes a ``FieldSpec`` then accepts it.
"""

from __future__ import annotations

import os
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ._checks import whole

if TYPE_CHECKING:
    from .correlated import CorrelatedSampler
from .errors import InvalidParameterError
from .fields import sample_cell_modulus, validate_field
from .io import read_field
from .params import ModelParams

__all__ = [
    "ArrayField",
    "CorrelatedField",
    "FieldSpec",
    "FileField",
    "HomogeneousField",
    "PatchField",
    "StudyPatchField",
    "resolve_field",
    "study_fields",
]


class FieldSpec(ABC):
    """How to obtain the cell Young moduli of one configuration."""

    __slots__ = ()

    @abstractmethod
    def modulus(self, params: ModelParams) -> np.ndarray | None:
        """The ``(nz, nx)`` cell moduli (Pa) for ``params``, or ``None`` for the homogeneous ``E0``.

        Raises
        ------
        InvalidParameterError, FieldError, FieldFileError
            The specification does not give a usable field for ``params``.
        """


@dataclass(frozen=True, slots=True)
class HomogeneousField(FieldSpec):
    """Every cell at the preset's ``E0``."""

    def modulus(self, params: ModelParams) -> np.ndarray | None:
        """``None``: the analyses use ``E0`` everywhere."""
        return None


@dataclass(frozen=True, slots=True, eq=False)
class ArrayField(FieldSpec):
    """Cell moduli given as an ``(nz, nx)`` array (Pa), column 0 at the leading edge."""

    values: np.ndarray = field(repr=False)

    def modulus(self, params: ModelParams) -> np.ndarray | None:
        """The checked array (shape ``(nz, nx)``, finite, non-negative, not all zero)."""
        return validate_field(self.values, params)


@dataclass(frozen=True, slots=True)
class FileField(FieldSpec):
    """Cell moduli read from a ``.npy`` or CSV file of ``nz`` rows of ``nx`` values (Pa)."""

    path: str | os.PathLike[str]

    def modulus(self, params: ModelParams) -> np.ndarray | None:
        """The field read from :attr:`path`."""
        return read_field(Path(self.path), params)


@dataclass(frozen=True, slots=True)
class PatchField(FieldSpec):
    """One seeded random field of square patches (spec section 5).

    Attributes
    ----------
    sigma_pa
        Standard deviation of the patch modulus (Pa).
    patch_m
        Patch edge (m).
    seed
        Seed of ``numpy.random.SeedSequence`` (whole number >= 0).
    """

    sigma_pa: float
    patch_m: float
    seed: int = 0

    def modulus(self, params: ModelParams) -> np.ndarray | None:
        """The cell field drawn from ``default_rng(SeedSequence(seed))``."""
        rng = np.random.default_rng(np.random.SeedSequence(whole("seed", self.seed, minimum=0)))
        return sample_cell_modulus(params, self.sigma_pa, self.patch_m, rng)


@dataclass(frozen=True, slots=True)
class CorrelatedField(FieldSpec):
    """Sample ``sample`` of a seeded correlated random field (spec section 11).

    Attributes
    ----------
    sigma_pa
        Standard deviation of the cell modulus (Pa).
    kernel
        ``"exponential"`` or ``"squared-exponential"``.
    correlation_m
        Correlation length ``l`` (m).
    marginal
        ``"truncnormal"`` or ``"lognormal"``.
    seed
        Seed of the study's streams (whole number >= 0).
    sample
        Index of the sample in the study (whole number >= 0; 0 for ``squeal analyse``).
    field_tolerance
        ``0`` (exact, default) or the error the covariance entries may have (``0 <= t < 1``,
        spec section 11 amendment; :meth:`covariance_error_bound` gives the bound).
    """

    sigma_pa: float
    kernel: str
    correlation_m: float
    marginal: str = "truncnormal"
    seed: int = 0
    sample: int = 0
    field_tolerance: float = 0.0

    def modulus(self, params: ModelParams) -> np.ndarray | None:
        """The cell field of :meth:`squeal_model.correlated.CorrelatedSampler.cells` for ``(seed, sample)``."""
        i = whole("sample", self.sample, minimum=0)
        field: np.ndarray = self.cells(params, i, i + 1)[0]
        return field

    def cells(self, params: ModelParams, start: int, stop: int) -> np.ndarray:
        """Cell moduli ``(stop - start, nz, nx)`` (Pa) of samples ``start <= i < stop`` of the study's seed."""
        seed = whole("seed", self.seed, minimum=0)
        cells: np.ndarray = self.sampler(params).cells(seed, start, stop)
        return cells

    def sampler(self, params: ModelParams) -> CorrelatedSampler:
        """The field's :class:`~squeal_model.correlated.CorrelatedSampler` (``embedding``: how, how exactly)."""
        from .correlated import CorrelatedSampler

        return CorrelatedSampler(
            params, self.sigma_pa, self.kernel, self.correlation_m, self.marginal, field_tolerance=self.field_tolerance
        )

    def modulus_and_report(self, params: ModelParams) -> tuple[np.ndarray, dict[str, float]]:
        """:meth:`modulus` and :meth:`tolerance_report` from one sampler (planned once)."""
        i = whole("sample", self.sample, minimum=0)
        sampler = self.sampler(params)
        field: np.ndarray = sampler.cells(whole("seed", self.seed, minimum=0), i, i + 1)[0]
        return field, self._report(sampler)

    def _report(self, sampler: CorrelatedSampler) -> dict[str, float]:
        if sampler.field_tolerance == 0.0:
            return {}
        return {
            "field_tolerance": sampler.field_tolerance,
            "covariance_error_bound": sampler.embedding.covariance_error,
        }

    def tolerance_report(self, params: ModelParams) -> dict[str, float]:
        """``{"field_tolerance": t, "covariance_error_bound": b}`` for a field drawn with a tolerance, else ``{}``.

        What a result that used this field adds to its JSON (spec section 11 amendment).
        """
        if self.field_tolerance == 0.0:
            return {}
        return self._report(self.sampler(params))


@dataclass(frozen=True, slots=True)
class StudyPatchField(FieldSpec):
    """Sample ``sample`` of the patch fields drawn from a study's random streams (spec sections 5 and 6).

    The maps have the study's law and come from its per-block streams, but a study draws
    column sums directly (spec section 5) with other numbers, so they are not its samples
    (:func:`squeal_model.montecarlo.sample_cells`).

    Attributes
    ----------
    sigma_pa
        Standard deviation of the patch modulus (Pa).
    patch_m
        Patch edge (m).
    seed
        Seed of the study's streams (whole number >= 0).
    sample
        Index of the sample (whole number >= 0).
    """

    sigma_pa: float
    patch_m: float
    seed: int = 0
    sample: int = 0

    def modulus(self, params: ModelParams) -> np.ndarray | None:
        """The cell field of sample :attr:`sample`."""
        i = whole("sample", self.sample, minimum=0)
        field: np.ndarray = self.cells(params, i, i + 1)[0]
        return field

    def cells(self, params: ModelParams, start: int, stop: int) -> np.ndarray:
        """Cell moduli ``(stop - start, nz, nx)`` (Pa) of samples ``start <= i < stop``."""
        from .montecarlo import StudyPoint, sample_cells

        seed = whole("seed", self.seed, minimum=0)
        point = StudyPoint(mu=0.0, sigma_pa=self.sigma_pa, patch_m=self.patch_m, n_samples=max(1, stop), seed=seed)
        return sample_cells(params, point, start, stop)


def study_fields(
    *,
    sigma_pa: float,
    seed: int,
    patch_m: float | None = None,
    kernel: str | None = None,
    correlation_m: float | None = None,
    marginal: str = "truncnormal",
    field_tolerance: float = 0.0,
) -> CorrelatedField | StudyPatchField:
    """The study-stream field source of a random field: correlated with a kernel, else patches."""
    if kernel is not None:
        if correlation_m is None:
            raise InvalidParameterError("correlation_m", f"the {kernel} kernel needs a correlation length")
        return CorrelatedField(sigma_pa, kernel, correlation_m, marginal, seed, field_tolerance=field_tolerance)
    if patch_m is None:
        raise InvalidParameterError("patch_m", "give a patch size, or a kernel and a correlation length")
    return StudyPatchField(sigma_pa, patch_m, seed)


def resolve_field(params: ModelParams, spec: FieldSpec | None) -> np.ndarray | None:
    """The cell moduli of ``spec`` for ``params`` (``None``: the homogeneous pad).

    Parameters
    ----------
    params
        Model parameters (grid, ``E0``).
    spec
        Where the field comes from; ``None`` is :class:`HomogeneousField`.
    """
    return None if spec is None else spec.modulus(params)
