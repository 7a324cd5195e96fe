"""The reference integrator of spec section 15: scipy's DOP853 (rtol 1e-10) on the same equations.

It integrates ``M q'' + C q' + K_sup q + g(q) = f_sup(u)`` with the contact force
``g(q) = sum_j k_j max(delta_j, 0) (1, -1, -(x_j + mu h))`` summed over every column, written
from the specification and sharing nothing with :mod:`squeal_model.transient` but the
parameters, the column stiffnesses and the mass and damping diagonals.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.integrate import solve_ivp

from squeal_model import ModelParams, damping_diagonal, mass_diagonal


def reference_transient(
    params: ModelParams,
    k: np.ndarray,
    q_eq: np.ndarray,
    q0: np.ndarray,
    t_eval: np.ndarray,
    *,
    mu: float | Callable[[float], float],
    u: float | Callable[[float], float] | None = None,
    rtol: float = 1e-10,
) -> np.ndarray:
    """``(n, 6)`` states at ``t_eval`` from ``(q0, 0)`` (k: ``(nx,)`` column stiffnesses, chamfers applied here).

    The unknown is the deviation ``z - (q_eq, 0)`` from a reference point ``q_eq`` (the static
    equilibrium), so that the relative tolerance applies to the motion rather than to the static
    displacements (``y_p`` is 1e5 times the 1e-9 m perturbation); the equations are the same.
    """
    k = np.asarray(k, dtype=float) * params.spring_columns
    x = params.column_x_m
    m = mass_diagonal(params)
    c = damping_diagonal(params)
    k1, k2 = params.support_stiffness_1_n_per_m, params.support_stiffness_2_n_per_m
    x1, x2 = params.support_arms_m
    ks, ksx, ksxx = k1 + k2, k2 * x2 - k1 * x1, k1 * x1**2 + k2 * x2**2
    K_sup = np.array([[params.disc_stiffness_n_per_m, 0.0, 0.0], [0.0, ks, ksx], [0.0, ksx, ksxx]])
    h = params.friction_arm_m
    mu_of = mu if callable(mu) else (lambda _t, v=float(mu): v)
    u0 = params.support_displacement_m
    u_of = u if callable(u) else (lambda _t, v=(u0 if u is None else float(u)): v)

    base = np.asarray(q_eq, dtype=float)

    def rhs(t: float, w: np.ndarray) -> np.ndarray:
        q, v = base + w[:3], w[3:]
        delta = q[0] - q[1] - x * q[2]
        force = k * np.maximum(delta, 0.0)
        s0, s1 = force.sum(), force @ x
        mu_t, u_t = mu_of(t), u_of(t)
        g = np.array([s0, -s0, -(s1 + mu_t * h * s0)])
        f = np.array([0.0, -ks * u_t, -ksx * u_t])
        a = (f - K_sup @ q - g - c * v) / m
        return np.concatenate([v, a])

    w0 = np.concatenate([np.asarray(q0, dtype=float) - base, np.zeros(3)])
    scale = max(float(np.abs(w0[:3]).max()), 1e-30)
    atol = 1e-6 * rtol * scale * np.array([1.0, 1.0, 1.0 / params.pad_length_m, 1e4, 1e4, 1e4 / params.pad_length_m])
    sol = solve_ivp(rhs, (0.0, float(t_eval[-1])), w0, method="DOP853", rtol=rtol, atol=atol, t_eval=t_eval)
    assert sol.success, sol.message
    out: np.ndarray = sol.y.T
    out[:, :3] += base
    return out
