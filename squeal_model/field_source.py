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
  exactly the field a study with that seed analyses as its sample ``i``.

A new kind of field (e.g. a correlated random field) is one more frozen dataclass
deriving from :class:`FieldSpec` with a :meth:`~FieldSpec.modulus` method; every face
that takes a ``FieldSpec`` then accepts it.
"""

from __future__ import annotations

import os
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ._checks import whole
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
    "resolve_field",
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
    """

    sigma_pa: float
    kernel: str
    correlation_m: float
    marginal: str = "truncnormal"
    seed: int = 0
    sample: int = 0

    def modulus(self, params: ModelParams) -> np.ndarray | None:
        """The cell field of :meth:`squeal_model.correlated.CorrelatedSampler.cells` for ``(seed, sample)``."""
        from .correlated import CorrelatedSampler

        seed = whole("seed", self.seed, minimum=0)
        i = whole("sample", self.sample, minimum=0)
        sampler = CorrelatedSampler(params, self.sigma_pa, self.kernel, self.correlation_m, self.marginal)
        field: np.ndarray = sampler.cells(seed, i, i + 1)[0]
        return field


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
