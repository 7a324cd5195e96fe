"""Worker tasks of the nonlinear transient (spec section 15): one run, and a transient study's chunks.

Plain picklable functions, like :mod:`.tasks`: ``transient_task`` runs
:func:`squeal_model.transient` and decimates its series on the worker (the service only passes
the JSON bytes on); ``transient_sample_chunk`` runs samples ``start..stop`` of a transient study
point (:func:`squeal_model.montecarlo.transient_sample_range`) and encodes them for storage, and
``summarise_transient_chunks`` turns a point's stored chunks into the ``squeal study
--transient-max-ms --json`` object.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from squeal_model import ModelParams, StudyPoint
from squeal_model.montecarlo import SampleBatch, TransientSampleBatch, summarise_transient, transient_sample_range
from squeal_model.transient import TransientResult, transient

from .tasks import check_stop_token, encode_batch

__all__ = [
    "TransientAnswer",
    "decimate",
    "decode_transient_batch",
    "encode_transient_batch",
    "summarise_transient_chunk_file",
    "summarise_transient_chunks",
    "transient_sample_chunk",
    "transient_task",
]


def decimate(y: np.ndarray, max_points: int) -> np.ndarray:
    """Indices of at most ``max_points`` samples of ``y`` that keep its envelope.

    All of them when there are few enough; else ``y`` is cut into ``max_points // 2``
    consecutive blocks and the indices of the smallest and the largest value of each are kept,
    in increasing order.
    """
    n = y.size
    if n <= max_points:
        return np.arange(n)
    blocks = max(1, max_points // 2)
    edges = np.linspace(0, n, blocks + 1).round().astype(np.int64)
    lo = np.minimum.reduceat(y, edges[:-1])  # blocks are never empty: n > max_points >= 2 blocks
    hi = np.maximum.reduceat(y, edges[:-1])
    out = np.empty(2 * blocks, dtype=np.int64)
    for b in range(blocks):
        seg = y[edges[b] : edges[b + 1]]
        i, j = int(np.flatnonzero(seg == lo[b])[0]), int(np.flatnonzero(seg == hi[b])[0])
        out[2 * b], out[2 * b + 1] = edges[b] + min(i, j), edges[b] + max(i, j)
    return np.unique(out)


def _block_maxima(t: np.ndarray, e: np.ndarray, max_points: int) -> tuple[np.ndarray, np.ndarray]:
    if e.size <= max_points:
        return t, e
    edges = np.linspace(0, e.size, max_points + 1).round().astype(np.int64)
    idx = np.array([edges[b] + int(np.argmax(e[edges[b] : edges[b + 1]])) for b in range(max_points)])
    return t[idx], e[idx]


@dataclass(frozen=True, slots=True)
class TransientAnswer:
    """The answer of ``POST /v1/transients``: a transient's summary and its decimated series."""

    result: TransientResult
    series_points: int

    def to_dict(self) -> dict[str, Any]:
        """``{"summary": ..., "series": ..., "envelope": ...}`` (see :mod:`service.transient_schemas`)."""
        r = self.result
        keep = decimate(r.q[:, 0], self.series_points)
        t_env, env = _block_maxima(r.extreme_t_s, r.envelope_m, self.series_points)
        return {
            "summary": r.summary(),
            "series": {
                "computed_samples": int(r.t_s.size),
                "t_s": r.t_s[keep].tolist(),
                "disc_displacement_m": r.q[keep, 0].tolist(),
                "disc_velocity_m_per_s": r.q_dot[keep, 0].tolist(),
                "pad_displacement_m": r.q[keep, 1].tolist(),
                "pad_tilt_rad": r.q[keep, 2].tolist(),
                "normal_force_n": r.normal_force_n[keep].tolist(),
                "contact_columns": r.contact_columns[keep].tolist(),
                "contact_length_m": r.contact_length_m[keep].tolist(),
            },
            "envelope": {"extrema": int(r.envelope_m.size), "t_s": t_env.tolist(), "envelope_m": env.tolist()},
        }


def transient_task(
    params: ModelParams, *, series_points: int, stop_token: str | None = None, **kwargs: Any
) -> TransientAnswer:
    """``squeal_model.transient(params, **kwargs)`` with its series decimated to ``series_points``."""
    check_stop_token(stop_token)
    return TransientAnswer(transient(params, **kwargs), series_points)


# -- transient studies -----------------------------------------------------------------------
def encode_transient_batch(batch: TransientSampleBatch) -> bytes:
    """A transient chunk as bytes: the modal batch's three ``.npy`` records, then four of the transient."""
    buf = io.BytesIO()
    buf.write(encode_batch(batch.modal))
    for arr in (batch.peak_velocity_m_per_s, batch.first_peak_m, batch.first_peak_time_s, batch.saturated):
        np.save(buf, np.ascontiguousarray(arr), allow_pickle=False)
    return buf.getvalue()


def decode_transient_batch(start: int, stop: int, data: bytes) -> TransientSampleBatch:
    """Inverse of :func:`encode_transient_batch`."""
    buf = io.BytesIO(data)
    unstable, freq, growth, peak_v, peak_y, peak_t, saturated = (np.load(buf, allow_pickle=False) for _ in range(7))
    modal = SampleBatch(start=start, stop=stop, unstable=unstable, frequency_hz=freq, growth_rate_per_s=growth)
    return TransientSampleBatch(modal, peak_v, peak_y, peak_t, saturated)


def transient_sample_chunk(
    params: ModelParams,
    point: StudyPoint,
    start: int,
    stop: int,
    *,
    tolerance: float,
    max_duration_s: float,
    perturbation_m: float,
) -> bytes:
    """Samples ``start <= i < stop`` of a transient study point, encoded for storage."""
    batch = transient_sample_range(
        params, point, start, stop, max_duration_s=max_duration_s, perturbation_m=perturbation_m, tolerance=tolerance
    )
    return encode_transient_batch(batch)


def summarise_transient_chunks(
    chunks: Sequence[tuple[int, int, bytes]], *, max_duration_s: float, audible_velocity_m_per_s: float,
    perturbation_m: float,
) -> dict[str, Any]:  # fmt: skip
    """The ``squeal study --transient-max-ms --json`` object of a point from its encoded chunks."""
    batches = [decode_transient_batch(a, b, d) for a, b, d in chunks]
    return summarise_transient(
        batches,
        max_duration_s=max_duration_s,
        audible_velocity_m_per_s=audible_velocity_m_per_s,
        perturbation_m=perturbation_m,
    ).to_dict()


def summarise_transient_chunk_file(path: str, layout: Sequence[tuple[int, int, int]], **kw: Any) -> dict[str, Any]:
    """:func:`summarise_transient_chunks` of the chunks :func:`.tasks.write_chunk_file` wrote to ``path``."""
    with open(path, "rb") as f:
        return summarise_transient_chunks([(a, b, f.read(size)) for a, b, size in layout], **kw)
