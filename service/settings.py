"""Service configuration from ``SQUEAL_*`` environment variables (pydantic-settings)."""

from __future__ import annotations

import os
from typing import Literal

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict

__all__ = ["Settings"]


def _cpus() -> int:
    return max(1, os.cpu_count() or 1)


class Settings(BaseSettings):
    """Configuration of the service; every field is read from ``SQUEAL_<NAME>``.

    Attributes
    ----------
    database_url
        SQLAlchemy URL (SQLite file by default, ``postgresql+psycopg://...`` for PostgreSQL).
    dask_scheduler
        Address of a Dask scheduler (``tcp://host:8786``); selects the Dask runner.
    runner
        ``auto`` (Dask when a scheduler is configured, else the process pool), ``process``,
        ``dask`` or ``inline`` (one thread inside the service, for tests).
    workers
        Processes of the process pool.
    chunk_samples
        Samples per worker task, a multiple of the core's batch of 1024 samples so that every
        point is bitwise what ``squeal study`` computes.
    max_sweep_cost
        Friction coefficients x cells (nx * nz) of one sweep: every point solves the contact of
        every cell, so this bounds its computing time (25 million: 416 points at the paper's
        300 x 200 cells). The core keeps only per-point summaries of a sweep.
    max_study_cost
        Samples x cells of one study (its computing time; memory is bounded per chunk).
    max_transient_samples
        Output samples (duration x output rate) of one ``POST /v1/transients``: the series held
        by its worker (12 numbers a sample: 96 MB at the default million).
    max_transient_duration_ms
        Longest ``POST /v1/transients`` (ms of simulated time; the core's limit is 10 s, which
        takes about 15 s at the paper's 300 columns).
    max_transient_ramp_holds
        Intervals over which a ramped ``mu`` or support displacement is held (the core's 2 us
        each) in one ``POST /v1/transients``: each needs its own modes, about 0.26 ms (measured
        2026-12-18), so the default 50 000 (100 ms of ramp) is about 13 s of computing.
    worker_memory_mb
        Address space (``RLIMIT_AS``) of every process-pool worker, MB; a task that needs more
        fails with a message naming this setting, the worker and the server live on. ``0``: no
        limit. An idle worker with the model loaded maps about 400 MB.
    shutdown_timeout_s
        On ``SIGTERM`` the server exits within this time: requests still running are cut, the
        workers are killed, and unfinished studies resume at the next start.
    log_format
        ``text`` (time, level, logger, message) or ``json`` (one object a line).
    """

    model_config = SettingsConfigDict(env_prefix="SQUEAL_", extra="ignore")

    database_url: str = "sqlite:///squeal-service.db"
    dask_scheduler: str | None = None
    runner: Literal["auto", "process", "dask", "inline"] = "auto"
    workers: int = Field(default_factory=_cpus, ge=1, le=1024)
    host: str = "127.0.0.1"
    port: int = Field(default=8000, ge=0, le=65535)
    log_level: Literal["critical", "error", "warning", "info", "debug", "trace"] = "info"
    chunk_samples: int = Field(default=1024, ge=1024, le=1_048_576, multiple_of=1024)
    max_samples_per_point: int = Field(default=1_000_000, ge=1)
    max_grid_points: int = Field(default=1000, ge=1)
    max_total_samples: int = Field(default=10_000_000, ge=1)
    max_body_bytes: int = Field(default=8 * 1024 * 1024, ge=1024)
    max_running_per_key: int = Field(default=4, ge=1)
    retry_after_s: int = Field(default=30, ge=1)
    max_sweep_points: int = Field(default=2001, ge=1)
    max_cells: int = Field(default=1_000_000, ge=4)
    # Work of one request by its real cost (issue 10): the limits above bound each factor alone.
    max_sweep_cost: int = Field(default=25_000_000, ge=1)  # friction coefficients x cells of a sweep
    max_study_cost: int = Field(default=600_000_000_000, ge=1)  # samples x cells of a study
    max_transient_samples: int = Field(default=1_000_000, ge=2)  # duration x output rate of a transient
    max_transient_duration_ms: float = Field(default=10_000.0, gt=0, le=10_000.0)
    max_transient_ramp_holds: int = Field(default=50_000, ge=1)
    max_sync_requests: int | None = Field(default=None, ge=1)  # default: half the workers (at least 1)
    sync_timeout_s: float = Field(default=120.0, gt=0, le=86400)
    shutdown_timeout_s: int = Field(default=10, ge=1, le=3600)
    worker_memory_mb: int = Field(default=2048, ge=0, le=2**30)
    log_format: Literal["text", "json"] = "text"

    def sync_limit(self) -> int:
        """Synchronous requests computing at once: ``max_sync_requests``, else half the workers (at least 1)."""
        return self.max_sync_requests or max(1, self.workers // 2)

    def runner_kind(self) -> Literal["process", "dask", "inline"]:
        """The runner actually used (``auto`` resolved)."""
        if self.runner == "auto":
            return "dask" if self.dask_scheduler else "process"
        return self.runner
