"""The linearised time response about an equilibrium (spec section 4).

With ``x = (q, q')`` the free motion of ``M q'' + C q' + K q = 0`` is ``x' = A x`` with
the state matrix

    A = [[0, I], [-M^-1 K, -M^-1 C]],

``K`` the stiffness matrix of the equilibrium's active set
(``Analysis.equilibrium.stiffness``), ``M = diag(mass_diagonal(params))`` and the
damping ``C`` of spec section 10 (zero unless a damping ratio is set). Over a step
``dt`` the motion is propagated exactly, ``x(t + dt) = expm(A dt) x(t)``: it grows
where a mode is locked in and, undamped, oscillates without decay elsewhere. The FMUs
show this response; they only plumb its inputs and outputs.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm

from ._checks import real
from .errors import InvalidParameterError
from .modes import state_matrices
from .params import ModelParams

__all__ = ["propagate", "state_matrix", "transition_matrix"]


def state_matrix(params: ModelParams, stiffness: np.ndarray) -> np.ndarray:
    """The ``(6, 6)`` state matrix ``A`` of ``x = (y_d, y_p, phi, y_d', y_p', phi')``, damping included.

    Parameters
    ----------
    params
        Model parameters (for the masses and the pad inertia).
    stiffness
        ``(3, 3)`` stiffness matrix ``K`` of an equilibrium.
    """
    K = np.asarray(stiffness, dtype=float)
    if K.shape != (3, 3):
        raise InvalidParameterError("stiffness", f"must be a (3, 3) matrix, got shape {K.shape}")
    return np.asarray(state_matrices(params, K[None])[0])


def transition_matrix(state: np.ndarray, dt_s: float) -> np.ndarray:
    """``expm(A dt)``, which maps the state at ``t`` to the state at ``t + dt`` (``dt >= 0`` s)."""
    dt = real("dt_s", dt_s, minimum=0.0, what="time step")
    return np.asarray(expm(np.asarray(state, dtype=float) * dt))


def propagate(state: np.ndarray, x: np.ndarray, dt_s: float) -> np.ndarray:
    """The state ``dt`` seconds after ``x`` (``(6,)``: displacements then velocities, SI units)."""
    moved: np.ndarray = transition_matrix(state, dt_s) @ np.asarray(x, dtype=float)
    return moved
