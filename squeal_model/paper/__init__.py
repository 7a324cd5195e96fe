"""The reproduction of the paper (Magnier, Brunel & Dufrénoy 2014): targets, campaign, figures, report, calibration.

The physics lives in :mod:`squeal_model`; this subpackage holds what is about the
paper only:

- :mod:`~squeal_model.paper.targets`: the one table of the validation targets of
  spec section 8 and their evaluation;
- :mod:`~squeal_model.paper.campaign`: the study grids of the figures, the study
  cache and the homogeneous runs;
- :mod:`~squeal_model.paper.calibration`: the fit of the ``paper`` preset to the
  same targets (``squeal calibrate``);
- :mod:`~squeal_model.paper.figures`, :mod:`~squeal_model.paper.tables`,
  :mod:`~squeal_model.paper.report`: figures, CSV data and the Markdown report;
- :func:`reproduce` (:mod:`~squeal_model.paper.run`): the orchestration
  (``squeal reproduce``).

Figures need the ``plots`` extra (matplotlib, tqdm); importing this package or its
targets and calibration does not.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .run import reproduce

__all__ = ["reproduce"]


def __getattr__(name: str) -> Any:
    # reproduce imports matplotlib: load it on first use only
    if name == "reproduce":
        from .run import reproduce

        return reproduce
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
