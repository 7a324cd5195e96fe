"""The nonlinear transient response of the piecewise-linear system (spec section 15).

The equations are those of spec sections 2, 3 and 10 integrated in time with the contact
springs free to open::

    M q'' + C q' + K_sup q + g(q) = f_sup(u),
    g(q) = sum_j k_j max(delta_j, 0) (1, -1, -(x_j + mu h)),   delta_j = y_d - y_p - x_j phi.

Between two kinks (a ``delta_j`` changing sign) the system is linear with the stiffness
``K(A, mu)`` of spec section 3 for the active set ``A``, and since ``delta`` is linear in
``x`` the active set is always a run of spring columns from one edge (or all, or none).
With ``mu`` and ``u`` held, each active set therefore has one first-order system
``z' = F z + b`` (``z = (q, q')``, ``F`` the 6 x 6 state matrix of spec section 10) whose
solution is exact in its modes::

    z(t0 + tau) = z_p + V (exp(lambda tau) * c),   c = V^-1 (z(t0) - z_p),   F z_p + b = 0.

The propagation goes from kink to kink: the only columns that can change state next are
the two at the ends of the run (the innermost closed and the outermost open one), and
their compressions are sums of six exponentials, so each kink is located exactly (a
bracketing Newton iteration on the closed form) and the run grows or shrinks by one
column there. The modes of each (active set, ``mu``, ``u``) are computed once and cached.
There is no time step in the solution: its error is that of the eigendecomposition and
of the kink times (round-off). Extrema of the disc displacement and of the disc velocity
are located the same way, so the envelope and the peak velocity do not depend on the
output rate.

Friction and support displacement may follow piecewise-linear tables in time; where they
change they are held at their midpoint value over intervals of at most ``ramp_step_s``
(the exponential midpoint rule: second order in that interval). :func:`advance_transient` moves a
:class:`TransientState` by a time interval with ``mu`` and ``u`` held: the step an FMU
master's ``doStep`` needs.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from types import ModuleType
from typing import Any

import numpy as np

from ._checks import real
from .analysis import sweep
from .contact import (
    EquilibriumBatch,
    _active_runs,
    _consistent,
    _RunSums,
    _solve,
    assemble_stiffness,
    load_vector,
    solve_equilibrium_batch,
)
from .errors import InvalidParameterError, SingularSystemError, SquealError
from .fields import column_stiffness as _column_stiffness
from .fields import homogeneous_field, validate_field
from .modes import DEFAULT_INSTABILITY_TOLERANCE, complex_modes_batch, damping_diagonal, mass_diagonal
from .params import ModelParams

__all__ = [
    "DEFAULT_OUTPUT_RATE_HZ",
    "DEFAULT_PERTURBATION_M",
    "DEFAULT_RAMP_STEP_S",
    "MAX_DURATION_S",
    "MAX_OUTPUT_SAMPLES",
    "PiecewiseLinear",
    "Saturation",
    "TransientResult",
    "TransientState",
    "TransientSystem",
    "advance_transient",
    "saturation",
    "transient",
]

#: Default disc displacement added to the static equilibrium at t = 0 (m, spec section 15).
DEFAULT_PERTURBATION_M = 1e-9
#: Default rate of the output series (Hz): about 23 samples per period at the paper's 4.3 kHz.
DEFAULT_OUTPUT_RATE_HZ = 100_000.0
#: Longest transient (s): 10 s is 4e4 periods of the paper's lock-in mode.
MAX_DURATION_S = 10.0
#: Most samples of the output series (duration times output rate).
MAX_OUTPUT_SAMPLES = 10_000_000
#: Longest interval over which a ramped ``mu`` or ``u`` is held at its midpoint value (s).
DEFAULT_RAMP_STEP_S = 2e-6
#: Largest friction coefficient of a transient (the lock-in windows of the presets lie below 0.5).
MAX_MU = 2.0
#: Active-set iterations of a warm-started equilibrium before it falls back to the cold solve.
_NEAR_ITERATIONS = 4
#: Holds whose equilibria one batch solves (a ramped run stopped at its first peak).
_EQUILIBRIUM_CHUNK = 512


# --------------------------------------------------------------------------------------
# piecewise-linear tables
# --------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True, eq=False)
class PiecewiseLinear:
    """A function of time given by points ``(t_i, v_i)``, linear between them, constant outside.

    Attributes
    ----------
    times_s
        ``(n,)`` strictly increasing times (s), ``n >= 1``.
    values
        ``(n,)`` values at those times.
    """

    times_s: np.ndarray
    values: np.ndarray

    @classmethod
    def make(
        cls,
        name: str,
        start_value: float,
        points: Sequence[tuple[float, float]] | None,
        *,
        minimum: float | None = None,
        maximum: float | None = None,
        what: str = "",
    ) -> PiecewiseLinear:
        """The table ``(0, start_value)`` followed by ``points`` (``(t_s, value)`` with ``t_s > 0``).

        A first point at ``t = 0`` is accepted when its value equals ``start_value``.

        Raises
        ------
        InvalidParameterError
            Non-finite entries, times that do not increase strictly, negative times, or values
            outside ``[minimum, maximum]``.
        """
        v0 = real(name, start_value, minimum=minimum, maximum=maximum, what=what)
        times = [0.0]
        values = [v0]
        for i, point in enumerate(points or ()):
            try:
                t_raw, v_raw = point
            except (TypeError, ValueError):
                raise InvalidParameterError(name, f"point {i} must be a (time, value) pair, got {point!r}") from None
            t = real(f"{name}[{i}].time", t_raw, minimum=0.0, what="time")
            v = real(f"{name}[{i}].value", v_raw, minimum=minimum, maximum=maximum, what=what)
            if i == 0 and t == 0.0:
                if v != v0:
                    raise InvalidParameterError(
                        name, f"the ramp starts at t = 0 with {v:g}, but the value at t = 0 is {v0:g}"
                    )
                continue
            if t <= times[-1]:
                raise InvalidParameterError(
                    name, f"times must increase strictly: point {i} at {t:g} s follows {times[-1]:g} s"
                )
            times.append(t)
            values.append(v)
        return cls(np.array(times), np.array(values))

    @property
    def constant(self) -> bool:
        """Whether the table never changes its value."""
        return bool(np.all(self.values == self.values[0]))

    def __call__(self, t_s: float) -> float:
        """The value at ``t_s``."""
        return float(np.interp(t_s, self.times_s, self.values))


def _holds(tables: Sequence[PiecewiseLinear], duration: float, step: float) -> list[tuple[float, float, list[float]]]:
    """Intervals ``(t0, t1, values)`` over which every table is held at its midpoint value."""
    cuts = {0.0, duration}
    for table in tables:
        cuts.update(float(t) for t in table.times_s if 0.0 < t < duration)
    edges = sorted(cuts)
    out = []
    for a, b in itertools.pairwise(edges):
        varies = any(table(a) != table(b) for table in tables)
        n = max(1, math.ceil((b - a) / step)) if varies else 1
        for k in range(n):
            t0 = a + (b - a) * k / n
            t1 = b if k == n - 1 else a + (b - a) * (k + 1) / n
            out.append((t0, t1, [table(0.5 * (t0 + t1)) for table in tables]))
    return out


# --------------------------------------------------------------------------------------
# the system and its linear pieces
# --------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class TransientState:
    """The state of a transient at one time.

    Attributes
    ----------
    t_s
        Time (s).
    z
        ``(6,)`` ``(y_d, y_p, phi, y_d', y_p', phi')`` (m, m, rad, m/s, m/s, rad/s).
    lo, hi
        The spring columns ``lo <= j < hi`` (indices into the columns that carry springs,
        leading edge first) are in contact; ``lo == hi == 0`` when none is.
    """

    t_s: float
    z: np.ndarray
    lo: int
    hi: int


def _kernel() -> ModuleType:
    """The compiled loop, imported on first use (numba's import costs about 0.5 s; most commands never need it)."""
    from . import _transient_kernel

    return _transient_kernel


class _Tables:
    """The linear pieces of one hold (``mu``, ``u``), filled by the kernel as the run meets them."""

    def __init__(self, m: int) -> None:
        n = 2 * m
        self.have = np.zeros(n, dtype=np.bool_)
        self.lam = np.empty((n, 6), dtype=np.complex128)
        self.V = np.empty((n, 6, 6), dtype=np.complex128)
        self.Vinv = np.empty((n, 6, 6), dtype=np.complex128)
        self.zp = np.empty((n, 6))
        self.s = np.empty((n, 3))


class _Buffers:
    """What a recorded run writes: the output series, the extrema of ``y_d`` and the run's statistics."""

    def __init__(self, times: np.ndarray, capacity: int, m: int) -> None:
        n = times.size
        self.t = times
        self.z = np.empty((n, 6))
        self.force = np.empty(n)
        self.cols = np.empty(n, dtype=np.int64)
        self.next = np.zeros(1, dtype=np.int64)
        self.ext_t = np.empty(capacity)
        self.ext_y = np.empty(capacity)
        self.ext_n = np.zeros(1, dtype=np.int64)
        self.stats = np.zeros(_kernel().N_STATS)
        self.stats[_kernel().S_MIN_COLS] = m
        self.stats[_kernel().S_FIRST_KINK_T] = math.inf

    def grow(self) -> None:
        n = self.ext_t.size
        self.ext_t = np.concatenate([self.ext_t, np.empty(n)])
        self.ext_y = np.concatenate([self.ext_y, np.empty(n)])

    def extremum(self, t: float, y: float, y_eq: float) -> None:
        if self.ext_n[0] >= self.ext_t.size:
            self.grow()
        i = int(self.ext_n[0])
        self.ext_t[i], self.ext_y[i] = t, y
        self.ext_n[0] = i + 1
        env = abs(y - y_eq)
        if env > self.stats[_kernel().S_RUN_MAX]:
            self.stats[_kernel().S_RUN_MAX], self.stats[_kernel().S_RUN_MAX_T] = env, t


_NO_TIMES = np.empty(0)
_NO_Z = np.empty((0, 6))
_NO_INT = np.zeros(1, dtype=np.int64)


class TransientSystem:
    """One pad (parameters and column stiffnesses) ready for transients.

    Parameters
    ----------
    params
        Model parameters (masses, supports, damping, geometry).
    column_stiffness
        ``(nx,)`` column stiffnesses ``k_j`` (N/m); the homogeneous pad when ``None``.
    """

    def __init__(self, params: ModelParams, column_stiffness: np.ndarray | None = None) -> None:
        if column_stiffness is None:
            k = _column_stiffness(params, homogeneous_field(params))
        else:
            k = np.asarray(column_stiffness, dtype=float)
            if k.shape != (params.nx,) or not np.all(np.isfinite(k)) or np.any(k < 0):
                raise InvalidParameterError(
                    "column_stiffness", f"must be {params.nx} finite non-negative stiffnesses (N/m)"
                )
        self.params = params
        self.k_full = k
        springs = params.spring_columns & (k > 0)
        self.columns = np.flatnonzero(springs)  # spring columns, leading edge first
        if self.columns.size == 0:
            raise InvalidParameterError("column_stiffness", "no column carries a spring")
        self._x_all = params.column_x_m  # every column's x (the equilibrium's)
        self.x = self._x_all[self.columns]
        self.k = k[self.columns]
        self.m = int(self.columns.size)
        zero = np.zeros(1)
        self._c0 = np.concatenate([zero, np.cumsum(self.k)])
        self._c1 = np.concatenate([zero, np.cumsum(self.k * self.x)])
        self._c2 = np.concatenate([zero, np.cumsum(self.k * self.x**2)])
        self.mass = mass_diagonal(params)
        self.damping = damping_diagonal(params)
        k1, k2 = params.support_stiffness_1_n_per_m, params.support_stiffness_2_n_per_m
        x1, x2 = params.support_arms_m
        self._load = np.array([0.0, -(k1 + k2), -(k2 * x2 - k1 * x1)])  # f_sup per unit u
        ks, ksx, ksxx = k1 + k2, k2 * x2 - k1 * x1, k1 * x1**2 + k2 * x2**2
        self._sysv = np.array(
            [
                params.disc_stiffness_n_per_m,
                ks,
                ksx,
                ksxx,
                params.friction_arm_m,
                *self.mass,
                *self.damping,
                -ks,
                -ksx,
            ]
        )
        self._tables: dict[tuple[float, float], _Tables] = {}
        self._run_sums: _RunSums | None = None  # the equilibrium's run sums, made on first use
        self._run_sum_cache: dict[tuple[int, int], np.ndarray] = {}  # (1, 3) sums of the runs met
        self._params_u: ModelParams = params  # the parameters at the last support displacement asked

    # -- active sets ---------------------------------------------------------------------
    def sums(self, lo: int, hi: int) -> tuple[float, float, float]:
        """``(S0, S1, S2)`` of the spring columns ``lo <= j < hi``."""
        return (
            float(self._c0[hi] - self._c0[lo]),
            float(self._c1[hi] - self._c1[lo]),
            float(self._c2[hi] - self._c2[lo]),
        )

    def stiffness(self, lo: int, hi: int, mu: float) -> np.ndarray:
        """``(3, 3)`` ``K(A, mu)`` of spec section 3 for the run ``lo <= j < hi``."""
        s0, s1, s2 = self.sums(lo, hi)
        K: np.ndarray = assemble_stiffness(self.params, np.array([s0]), np.array([s1]), np.array([s2]), np.array([mu]))[
            0
        ]
        return K

    def compression(self, z: np.ndarray) -> np.ndarray:
        """``(m,)`` compressions ``delta_j`` of the spring columns for state (or ``q``) ``z``."""
        out: np.ndarray = z[0] - z[1] - self.x * z[2]
        return out

    def tables(self, mu: float, u: float) -> _Tables:
        """The (cached) pieces of the hold ``mu``, ``u``."""
        key = (mu, u)
        found = self._tables.get(key)
        if found is None:
            if len(self._tables) >= 16:  # the oldest hold's tables are reused, emptied (no fresh memory per hold)
                found = self._tables.pop(next(iter(self._tables)))
                found.have[:] = False
            else:
                found = _Tables(self.m)
            self._tables[key] = found
        return found

    def hold(
        self,
        state: TransientState,
        t_end: float,
        mu: float,
        u: float,
        buffers: _Buffers | None = None,
        *,
        last: bool = False,
        y_eq: float = 0.0,
        stop_at_first_peak: bool = False,
    ) -> tuple[TransientState, bool]:
        """Propagate ``state`` to ``t_end`` with ``mu`` and ``u`` held; ``(state, stopped at the first peak)``."""
        kernel = _kernel()
        tab = self.tables(mu, u)
        z = np.array(state.z, dtype=float)
        run = np.array([state.lo, state.hi], dtype=np.int64)
        clock = np.array([state.t_s])
        while True:
            if buffers is None:
                status = kernel.run_hold(
                    self.x, self._c0, self._c1, self._c2, self._sysv, mu, u, t_end, z, run, clock,
                    tab.have, tab.lam, tab.V, tab.Vinv, tab.zp, tab.s,
                    False, _NO_TIMES, _NO_Z, _NO_TIMES, _NO_INT, _NO_INT.copy(), False,
                    _NO_TIMES, _NO_TIMES, _NO_INT.copy(), np.full(kernel.N_STATS, math.inf), 0.0, False,
                )  # fmt: skip
            else:
                b = buffers
                status = kernel.run_hold(
                    self.x, self._c0, self._c1, self._c2, self._sysv, mu, u, t_end, z, run, clock,
                    tab.have, tab.lam, tab.V, tab.Vinv, tab.zp, tab.s,
                    True, b.t, b.z, b.force, b.cols, b.next, last,
                    b.ext_t, b.ext_y, b.ext_n, b.stats, y_eq, stop_at_first_peak,
                )  # fmt: skip
            if status == kernel.FULL:
                assert buffers is not None
                buffers.grow()
                continue
            break
        lo, hi = int(run[0]), int(run[1])
        if status == kernel.SINGULAR:
            raise SingularSystemError(
                f"the linear piece with spring columns {lo}..{hi} of {self.m} in contact is singular or defective "
                f"at mu = {mu:g} (t = {clock[0]:g} s): a transient needs both supports stiff where the pad may "
                "separate, and no two modes exactly at their exceptional point (move mu or a damping ratio a little)"
            )
        if status == kernel.STUCK:
            raise SingularSystemError(f"the transient is stuck at t = {clock[0]:g} s: a column cannot settle")
        return TransientState(float(clock[0]), z, lo, hi), status == kernel.STOPPED

    # -- equilibria ----------------------------------------------------------------------
    def _with_displacement(self, u: float) -> ModelParams:
        if u != self._params_u.support_displacement_m:
            p = self.params
            self._params_u = p if u == p.support_displacement_m else p.with_displacement(u)
        return self._params_u

    def static_equilibrium(self, mu: float, u: float, near: EquilibriumBatch | None = None) -> EquilibriumBatch:
        """The static equilibrium at ``mu`` and ``u``: :func:`squeal_model.solve_equilibrium_batch`'s, one sample.

        ``near`` is an equilibrium found before (at a nearby ``mu`` or ``u``): the active-set
        iteration starts from its run of columns instead of the mean field's (an FMU master's
        next step). The run sums, matrix and solve are those of the batch solver, and the
        iteration ends at the same consistent run, so the result is the same number for
        number; when it does not settle within a few iterations the cold solve runs.

        Raises
        ------
        NoContactError, SingularSystemError
            As :func:`squeal_model.solve_equilibrium_batch`.
        """
        p = self._with_displacement(u)
        if near is not None:
            found = self._settle(p, mu, int(near.start[0]), int(near.stop[0]))
            if found is not None:
                return found
        return solve_equilibrium_batch(p, self.k_full[None, :], mu)

    def _settle(self, p: ModelParams, mu: float, start: int, stop: int) -> EquilibriumBatch | None:
        """The batch solver's active-set iteration of one sample from the run ``start..stop``; None if unsettled."""
        if self._run_sums is None:
            k = self.k_full[None, :]
            self._run_sums = _RunSums(k * p.spring_columns if p.has_removed_columns else k, p.column_x_m)
        x = self._x_all
        f = load_vector(p)
        rows = np.zeros(1, dtype=np.int64)
        mu_a = np.array([float(mu)])
        run = (np.array([start]), np.array([stop]))
        for _ in range(_NEAR_ITERATIONS):
            key = (int(run[0][0]), int(run[1][0]))
            S = self._run_sum_cache.get(key)
            if S is None:  # a run's sums do not depend on mu or u
                if len(self._run_sum_cache) >= 64:
                    self._run_sum_cache.pop(next(iter(self._run_sum_cache)))
                S = self._run_sum_cache[key] = self._run_sums.between(rows, *run)
            K = assemble_stiffness(p, S[:, 0], S[:, 1], S[:, 2], mu_a)
            q, singular = _solve(K, f)
            if singular[0]:
                return None
            new = _active_runs(q, x)
            if new[0][0] == run[0][0] and new[1][0] == run[1][0]:
                if not _consistent(q, x, *run)[0]:
                    return None
                normal = S[:, 0] * (q[:, 0] - q[:, 1]) - S[:, 1] * q[:, 2]
                return EquilibriumBatch(q=q, start=run[0], stop=run[1], stiffness=K, normal_force_n=normal, mu=mu_a)
            run = new
        return None

    def equilibrium(self, mu: float, u: float) -> tuple[np.ndarray, int, int]:
        """The static equilibrium ``q`` at ``mu`` and ``u`` and its run ``(lo, hi)`` of spring columns.

        Raises
        ------
        NoContactError, SingularSystemError
            As :func:`squeal_model.solve_equilibrium_batch`.
        """
        eq = self.static_equilibrium(mu, u)
        q = eq.q[0]
        active = np.zeros(self.params.nx, dtype=bool)
        active[int(eq.start[0]) : int(eq.stop[0])] = True
        closed = np.flatnonzero(active[self.columns])
        if closed.size == 0:
            return q, 0, 0
        return q, int(closed[0]), int(closed[-1]) + 1

    def initial_state(
        self, mu: float, u: float, perturbation_m: float, q_eq: np.ndarray | None = None
    ) -> TransientState:
        """The static equilibrium at ``mu``, ``u`` plus a disc displacement, at rest, at ``t = 0``.

        ``q_eq`` is that equilibrium when the caller has it already (a study's batch).

        Raises
        ------
        InvalidParameterError
            When the perturbation opens every spring column.
        """
        q = self.equilibrium(mu, u)[0] if q_eq is None else np.asarray(q_eq, dtype=float)
        z = np.concatenate([q, np.zeros(3)])
        z[0] += perturbation_m
        delta = self.compression(z)
        closed = np.flatnonzero(delta > 0)
        if closed.size == 0:
            raise InvalidParameterError(
                "perturbation_m",
                f"{perturbation_m:g} m opens every column at t = 0 (the largest compression at equilibrium is "
                f"{float(self.compression(q).max()):.3g} m); use a smaller disc perturbation",
            )
        return TransientState(0.0, z, int(closed[0]), int(closed[-1]) + 1)


# --------------------------------------------------------------------------------------
# propagation
# --------------------------------------------------------------------------------------
def advance_transient(
    system: TransientSystem, state: TransientState, dt_s: float, *, mu: float, support_displacement_m: float
) -> TransientState:
    """The state ``dt_s`` seconds after ``state`` with ``mu`` and ``u`` held over the interval.

    Exact (kink to kink, spec section 15): advancing by ``dt`` once or in several steps gives
    the same state up to round-off. An FMU's ``doStep`` is one call.
    """
    dt = real("dt_s", dt_s, minimum=0.0, what="time step")
    mu_ = real("mu", mu, minimum=0.0, maximum=MAX_MU, what="friction coefficient")
    u = real("support_displacement_m", support_displacement_m, what="support displacement")
    return system.hold(state, state.t_s + dt, mu_, u)[0]


@dataclass(frozen=True, slots=True)
class Saturation:
    """How far one transient grows before its first peak (spec section 15, the Monte-Carlo use).

    Attributes
    ----------
    peak_disc_velocity_m_per_s
        Largest ``|y_d'|`` until the first peak (or the maximum duration).
    first_peak_disc_displacement_m, first_peak_time_s
        The first envelope peak of ``|y_d - y_d,eq|`` and its time.
    saturated
        Whether the first peak came within the maximum duration (else the numbers are what the
        response had reached by then, lower bounds of its saturation).
    """

    peak_disc_velocity_m_per_s: float
    first_peak_disc_displacement_m: float
    first_peak_time_s: float
    saturated: bool


def saturation(
    system: TransientSystem,
    *,
    mu: float,
    max_duration_s: float,
    perturbation_m: float = DEFAULT_PERTURBATION_M,
    q_eq: np.ndarray | None = None,
) -> Saturation:
    """Run a transient of ``system`` at ``mu`` (``u`` of its parameters) until its first peak or ``max_duration_s``.

    No output series: only the extrema and the velocity peak are kept (the study's per-sample run).
    """
    duration = real("max_duration_s", max_duration_s, positive=True, maximum=MAX_DURATION_S, what="duration")
    u = system.params.support_displacement_m
    state = system.initial_state(mu, u, perturbation_m, q_eq)
    y_eq = float(state.z[0]) - perturbation_m
    buffers = _Buffers(_NO_TIMES, max(1024, int(4 * duration * 20_000)), system.m)
    buffers.extremum(0.0, float(state.z[0]), y_eq)
    state, stopped = system.hold(state, duration, mu, u, buffers, last=True, y_eq=y_eq, stop_at_first_peak=True)
    n = int(buffers.ext_n[0])
    env = np.abs(buffers.ext_y[:n] - y_eq)
    i, _ = first_peak(buffers.ext_t[:n], env)
    return Saturation(
        peak_disc_velocity_m_per_s=float(buffers.stats[_kernel().S_PEAK_V]),
        first_peak_disc_displacement_m=float(env[i]),
        first_peak_time_s=float(buffers.ext_t[i]),
        saturated=stopped,
    )


# --------------------------------------------------------------------------------------
# the transient and its summary
# --------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True, eq=False)
class TransientResult:
    """A transient response and its summary (spec section 15).

    Attributes
    ----------
    t_s
        ``(n,)`` output times (s).
    q, q_dot
        ``(n, 3)`` ``(y_d, y_p, phi)`` and their rates (m, m, rad; m/s, m/s, rad/s).
    normal_force_n
        ``(n,)`` total contact force (N).
    contact_columns
        ``(n,)`` number of spring columns in contact.
    contact_length_m
        ``(n,)`` contact length (spring columns in contact times ``dx``).
    extreme_t_s, extreme_y_d_m
        Times and values of every extremum of ``y_d`` (``t = 0`` first): the envelope's points.
    y_d_eq_m
        Disc displacement of the static equilibrium at ``t = 0`` (m).
    envelope_m
        ``|y_d - y_d,eq|`` at those extrema (the equilibrium of ``mu(t)``, ``u(t)`` when ramped).
    duration_s
        Length of the run (s); shorter than asked when it stopped at its first peak.
    growth_rate_fit_per_s
        Slope of ``log(envelope)`` while it lies between 10 times the perturbation and a tenth of
        the first peak (spec section 15); ``None`` with fewer than 3 points there.
    linear_growth_rate_fit_per_s
        The same fit restricted to the linear phase, before any column changes state
        (``first_kink_time_s``): the rate to compare with the modes' (``None`` when a column
        changes state at once, as it does when the perturbation exceeds the last column's
        compression).
    cea_growth_rate_per_s, cea_frequency_hz
        Largest growth rate and the frequencies of the complex modes at ``t = 0``.
    first_peak_disc_displacement_m, first_peak_time_s
        The largest envelope point before the envelope first falls below half of its running
        maximum (or of the whole run), and its time.
    peak_disc_velocity_m_per_s, rms_disc_velocity_m_per_s
        Largest ``|y_d'|`` of the run (located exactly) and the RMS of the output series of
        ``y_d'`` over the last half of the run.
    min_contact_columns, equilibrium_contact_columns, separated
        Fewest spring columns in contact during the run, at equilibrium, and whether none was.
    dominant_frequency_hz, dominant_branch
        Peak of the spectrum of ``y_d'`` and the branch (spec section 14) of the mode nearest it.
    """

    t_s: np.ndarray
    q: np.ndarray
    q_dot: np.ndarray
    normal_force_n: np.ndarray
    contact_columns: np.ndarray
    contact_length_m: np.ndarray
    extreme_t_s: np.ndarray
    extreme_y_d_m: np.ndarray
    envelope_m: np.ndarray
    y_d_eq_m: float
    perturbation_m: float
    mu0: float
    duration_s: float
    stopped_at_first_peak: bool
    growth_rate_fit_per_s: float | None
    linear_growth_rate_fit_per_s: float | None
    first_kink_time_s: float | None
    cea_growth_rate_per_s: float
    cea_frequency_hz: tuple[float, ...]
    first_peak_disc_displacement_m: float
    first_peak_time_s: float
    peak_disc_velocity_m_per_s: float
    peak_disc_velocity_time_s: float
    rms_disc_velocity_m_per_s: float
    min_contact_columns: int
    equilibrium_contact_columns: int
    separated: bool
    dominant_frequency_hz: float | None
    dominant_branch: str | None = None

    def summary(self) -> dict[str, Any]:
        """JSON-ready summary, the ``squeal transient --json`` contract."""
        return {
            "growth_rate_fit_per_s": self.growth_rate_fit_per_s,
            "linear_growth_rate_fit_per_s": self.linear_growth_rate_fit_per_s,
            "first_kink_time_s": self.first_kink_time_s,
            "cea_growth_rate_per_s": self.cea_growth_rate_per_s,
            "first_peak_disc_displacement_m": self.first_peak_disc_displacement_m,
            "first_peak_time_s": self.first_peak_time_s,
            "peak_disc_velocity_m_per_s": self.peak_disc_velocity_m_per_s,
            "rms_disc_velocity_m_per_s": self.rms_disc_velocity_m_per_s,
            "min_contact_columns": self.min_contact_columns,
            "equilibrium_contact_columns": self.equilibrium_contact_columns,
            "separated": self.separated,
            "dominant_frequency_hz": self.dominant_frequency_hz,
            "dominant_branch": self.dominant_branch,
            "duration_s": self.duration_s,
            "stopped_at_first_peak": self.stopped_at_first_peak,
            "mu": self.mu0,
            "perturbation_m": self.perturbation_m,
            "equilibrium_disc_displacement_m": self.y_d_eq_m,
        }


def first_peak(times: np.ndarray, envelope: np.ndarray) -> tuple[int, bool]:
    """Index of the first peak of an envelope and whether the envelope fell below half of it after.

    The first peak is the largest point before the envelope first falls below half of its
    running maximum (spec section 15), or the largest of all when it never does.
    """
    running = -1.0
    best = 0
    for i, e in enumerate(envelope.tolist()):
        if e > running:
            running, best = e, i
        elif e < 0.5 * running:
            return best, True
    return best, False


def fit_growth_rate(times: np.ndarray, envelope: np.ndarray, low: float, high: float) -> float | None:
    """Least-squares slope of ``log(envelope)`` over the points in ``[low, high]`` (1/s), ``None`` below 3 points."""
    use = (envelope >= low) & (envelope <= high)
    if np.count_nonzero(use) < 3:
        return None
    slope = np.polyfit(times[use], np.log(envelope[use]), 1)[0]
    return float(slope)


def dominant_frequency(t_s: np.ndarray, v: np.ndarray) -> float | None:
    """Frequency (Hz) of the largest peak of the Hann-windowed spectrum of ``v`` (parabolic interpolation)."""
    n = v.size
    if n < 16:
        return None
    dt = float(t_s[1] - t_s[0])
    w = np.hanning(n)
    size = 1 << max(math.ceil(math.log2(n)) + 2, 4)
    spec = np.abs(np.fft.rfft((v - v.mean()) * w, size))
    k = int(np.argmax(spec[1:])) + 1
    if spec[k] == 0.0:
        return None
    shift = 0.0
    if 0 < k < spec.size - 1:
        a, b, c = np.log(spec[k - 1 : k + 2] + 1e-300)
        den = a - 2 * b + c
        shift = 0.5 * (a - c) / den if den != 0 else 0.0
    return float((k + shift) / (size * dt))


def _validate_duration(duration_s: float, output_rate_hz: float) -> tuple[float, float]:
    d = real("duration_s", duration_s, positive=True, maximum=MAX_DURATION_S, what="duration")
    r = real("output_rate_hz", output_rate_hz, positive=True, what="output rate")
    if d * r > MAX_OUTPUT_SAMPLES:
        raise InvalidParameterError(
            "output_rate_hz",
            f"{d:g} s at {r:g} Hz is {d * r:.3g} output samples, more than {MAX_OUTPUT_SAMPLES:g}; lower the rate",
        )
    return d, r


def transient(
    params: ModelParams,
    *,
    mu: float,
    duration_s: float,
    modulus_pa: np.ndarray | None = None,
    column_stiffness: np.ndarray | None = None,
    perturbation_m: float = DEFAULT_PERTURBATION_M,
    mu_ramp: Sequence[tuple[float, float]] | None = None,
    support_displacement_ramp: Sequence[tuple[float, float]] | None = None,
    output_rate_hz: float = DEFAULT_OUTPUT_RATE_HZ,
    stop_at_first_peak: bool = False,
    ramp_step_s: float = DEFAULT_RAMP_STEP_S,
    name_branch: bool = True,
    tolerance: float = DEFAULT_INSTABILITY_TOLERANCE,
    system: TransientSystem | None = None,
) -> TransientResult:
    """The nonlinear transient of spec section 15 from the perturbed static equilibrium.

    Parameters
    ----------
    params
        Model parameters (damping and pad geometry included).
    mu
        Friction coefficient at ``t = 0`` (``0 <= mu <=`` :data:`MAX_MU`).
    duration_s
        Length of the run (``0 < duration_s <=`` :data:`MAX_DURATION_S`).
    modulus_pa
        ``(nz, nx)`` cell Young moduli (Pa); homogeneous ``E0`` when ``None``.
    column_stiffness
        ``(nx,)`` column stiffnesses instead of ``modulus_pa`` (a Monte-Carlo sample's).
    perturbation_m
        Disc displacement added to the equilibrium at ``t = 0`` (m).
    mu_ramp, support_displacement_ramp
        Points ``(t_s, value)`` of piecewise-linear tables after the value at ``t = 0``
        (``mu``, ``params.support_displacement_m``); constant after the last point.
    output_rate_hz
        Rate of the output series (Hz).
    stop_at_first_peak
        End the run at its first peak (the envelope fell below half its running maximum).
    ramp_step_s
        Longest interval over which a ramped value is held at its midpoint.
    name_branch
        Name the branch of spec section 14 of the dominant frequency (a friction sweep of the modes).
    tolerance
        Instability tolerance of the modes.
    system
        A prepared :class:`TransientSystem` of the same pad (reuses its cached pieces).

    Raises
    ------
    InvalidParameterError
        Bad duration, rate, perturbation or ramps (not increasing in time, outside ``[0, MAX_MU]``,
        non-finite), or a perturbation that opens every column at ``t = 0``.
    NoContactError, SingularSystemError, FieldError
        No static equilibrium at ``t = 0``, or a singular piece.
    """
    duration, rate = _validate_duration(duration_s, output_rate_hz)
    pert = real("perturbation_m", perturbation_m, what="disc perturbation")
    step = real("ramp_step_s", ramp_step_s, positive=True, what="ramp hold interval")
    mu_table = PiecewiseLinear.make("mu", mu, mu_ramp, minimum=0.0, maximum=MAX_MU, what="friction coefficient")
    u_table = PiecewiseLinear.make(
        "support_displacement_m", params.support_displacement_m, support_displacement_ramp, what="support displacement"
    )
    if system is None:
        if column_stiffness is None:
            E = homogeneous_field(params) if modulus_pa is None else validate_field(modulus_pa, params)
            column_stiffness = _column_stiffness(params, E)
        system = TransientSystem(params, column_stiffness)
    mu0, u0 = mu_table(0.0), u_table(0.0)
    state = system.initial_state(mu0, u0, pert)
    q_eq = state.z[:3].copy()
    q_eq[0] -= pert
    y_eq0 = float(q_eq[0])
    ramped = not (mu_table.constant and u_table.constant)
    n_out = math.floor(duration * rate * (1 + 1e-12)) + 1
    times = np.arange(n_out) / rate
    buffers = _Buffers(times, max(1024, int(4 * duration * 20_000)), system.m)
    buffers.extremum(0.0, float(state.z[0]), y_eq0)
    eq_columns = int(np.count_nonzero(system.compression(q_eq) > 0))
    holds = _holds([mu_table, u_table], duration, step)
    stopped = False
    y_refs = _HoldEquilibria(system, holds) if ramped and stop_at_first_peak else None
    for k, (_, t1, (mu_h, u_h)) in enumerate(holds):
        y_ref = y_eq0 if y_refs is None else y_refs[k]
        state, stopped = system.hold(
            state, t1, mu_h, u_h, buffers, last=k == len(holds) - 1, y_eq=y_ref, stop_at_first_peak=stop_at_first_peak
        )
        if stopped:
            break
    end = state.t_s
    n = int(buffers.next[0])
    z = buffers.z[:n]
    t_out = times[:n]
    n_ext = int(buffers.ext_n[0])
    ext_t = buffers.ext_t[:n_ext].copy()
    ext_y = buffers.ext_y[:n_ext].copy()
    if ramped:
        y_ref_ext = _equilibrium_disc(system, [mu_table(t) for t in ext_t], [u_table(t) for t in ext_t])
    else:
        y_ref_ext = np.full(n_ext, y_eq0)
    env = np.abs(ext_y - y_ref_ext)
    i_peak, _ = first_peak(ext_t, env)
    peak, t_peak = float(env[i_peak]), float(ext_t[i_peak])
    before = ext_t <= t_peak
    fit = fit_growth_rate(ext_t[before], env[before], 10 * abs(pert), 0.1 * peak)
    first_kink = float(buffers.stats[_kernel().S_FIRST_KINK_T])
    linear = before & (ext_t < first_kink)
    linear_fit = fit_growth_rate(ext_t[linear], env[linear], 10 * abs(pert), 0.1 * peak)
    last_half = t_out >= 0.5 * end
    v_d = z[:, 3]
    rms = float(np.sqrt(np.mean(v_d[last_half] ** 2))) if last_half.any() else 0.0
    dom = dominant_frequency(t_out, v_d)
    # the modes at t = 0 (spec sections 4 and 10)
    K0 = system.stiffness(*_run_of(system, q_eq), mu0)
    modes = complex_modes_batch(params, K0[None], tolerance=tolerance, vectors=False)
    growth = float(modes.growth_rate_per_s[0].max())
    freqs = tuple(float(f) for f in modes.frequency_hz[0])
    branch = None
    if name_branch and dom is not None:
        branch = _branch_of(params, system, mu0, dom, modes.frequency_hz[0], modes.growth_rate_per_s[0], tolerance)
    cols = buffers.cols[:n]
    stats = buffers.stats
    return TransientResult(
        t_s=t_out,
        q=z[:, :3].copy(),
        q_dot=z[:, 3:].copy(),
        normal_force_n=buffers.force[:n].copy(),
        contact_columns=cols.copy(),
        contact_length_m=cols * params.dx_m,
        extreme_t_s=ext_t,
        extreme_y_d_m=ext_y,
        envelope_m=env,
        y_d_eq_m=y_eq0,
        perturbation_m=pert,
        mu0=mu0,
        duration_s=end,
        stopped_at_first_peak=stopped,
        growth_rate_fit_per_s=fit,
        linear_growth_rate_fit_per_s=linear_fit,
        first_kink_time_s=first_kink if math.isfinite(first_kink) else None,
        cea_growth_rate_per_s=growth,
        cea_frequency_hz=freqs,
        first_peak_disc_displacement_m=peak,
        first_peak_time_s=t_peak,
        peak_disc_velocity_m_per_s=float(stats[_kernel().S_PEAK_V]),
        peak_disc_velocity_time_s=float(stats[_kernel().S_PEAK_V_T]),
        rms_disc_velocity_m_per_s=rms,
        min_contact_columns=min(int(stats[_kernel().S_MIN_COLS]), state.hi - state.lo, int(cols.min())),
        equilibrium_contact_columns=eq_columns,
        separated=bool(stats[_kernel().S_SEPARATED]) or state.hi == state.lo,
        dominant_frequency_hz=dom,
        dominant_branch=branch,
    )


class _HoldEquilibria:
    """``y_d`` of the static equilibrium of each hold, solved a chunk of holds at a time as the run reaches them.

    A batch gives each sample the numbers it gets alone (:func:`squeal_model.solve_equilibrium_batch`).
    A chunk that fails (a hold without contact ahead of where the run may stop) is solved hold
    by hold, so that the error comes, as before, only when the run reaches that hold.
    """

    def __init__(self, system: TransientSystem, holds: Sequence[tuple[float, float, list[float]]]) -> None:
        self.system, self.holds = system, holds
        self.values: list[float] = []
        self.chunk = _EQUILIBRIUM_CHUNK

    def __getitem__(self, k: int) -> float:
        while k >= len(self.values):
            chunk = self.holds[len(self.values) : len(self.values) + self.chunk]
            try:
                y = _equilibrium_disc(self.system, [h[2][0] for h in chunk], [h[2][1] for h in chunk])
            except SquealError:
                if self.chunk == 1:
                    raise
                self.chunk = 1
                continue
            self.values.extend(y.tolist())
        return self.values[k]


def _equilibrium_disc(system: TransientSystem, mus: Sequence[float], us: Sequence[float]) -> np.ndarray:
    """``y_d`` of the static equilibria at ``(mu_i, u_i)`` (0 where the pad does not touch the disc).

    The equilibrium is linear in ``u`` with its active set unchanged (``K(A, mu) q = u f_1``), so
    one batch at the reference displacement, scaled, gives every ``u > 0``.
    """
    mu_a = np.asarray(mus, dtype=float)
    u_a = np.asarray(us, dtype=float)
    out = np.zeros(mu_a.size)
    touch = u_a > 0
    if not touch.any():
        return out
    p = system.params
    u_ref = p.support_displacement_m if p.support_displacement_m > 0 else 1e-3
    p_ref = p if u_ref == p.support_displacement_m else p.with_displacement(u_ref)
    k = np.broadcast_to(system.k_full[None, :], (int(touch.sum()), p.nx))
    eq = solve_equilibrium_batch(p_ref, k, mu_a[touch])
    out[touch] = eq.q[:, 0] * (u_a[touch] / u_ref)
    return out


def _run_of(system: TransientSystem, q: np.ndarray) -> tuple[int, int]:
    closed = np.flatnonzero(system.compression(q) > 0)
    return (0, 0) if closed.size == 0 else (int(closed[0]), int(closed[-1]) + 1)


def _branch_of(
    params: ModelParams,
    system: TransientSystem,
    mu: float,
    frequency_hz: float,
    mode_frequency_hz: np.ndarray,
    mode_growth: np.ndarray,
    tolerance: float,
) -> str | None:
    """The branch (spec section 14) of the mode nearest the dominant frequency (the fastest-growing on a tie)."""
    gap = np.abs(mode_frequency_hz - frequency_hz)
    near = np.flatnonzero(gap <= gap.min() * (1 + 1e-9) + 1e-9 * frequency_hz)
    k = int(near[np.argmax(mode_growth[near])])
    E = np.broadcast_to(system.k_full[None, :], (params.nz, params.nx)) * (
        params.pad_thickness_m / (params.dx_m * params.pad_width_m)
    )
    mus = np.linspace(0.0, mu, max(2, math.ceil(mu / 0.005) + 1)) if mu > 0 else np.array([0.0])
    try:
        result = sweep(params, mus, modulus_pa=np.ascontiguousarray(E), tolerance=tolerance)
    except (ArithmeticError, ValueError):
        return None
    point = result.point(len(result) - 1)
    return point.branches[k]
