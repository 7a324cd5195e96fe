"""The ORM models of uncertainty-propagation jobs (``POST /v1/uq``), tables of their own next to the studies'."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import (
    JSON,
    BigInteger,
    DateTime,
    ForeignKey,
    Integer,
    LargeBinary,
    String,
    Text,
    UniqueConstraint,
)
from sqlalchemy.orm import Mapped, mapped_column

from .models import Base, utcnow

__all__ = ["RUN_BLOCK_ROWS", "UQJob", "UQRunBlock"]

#: Model runs (CSV rows) in one stored block of a job's runs.
RUN_BLOCK_ROWS = 20_000


class UQJob(Base):
    """One run of :func:`squeal_model.uq.run_uq` (one worker task), its progress and its result.

    ``result`` is ``UQResult.to_dict`` (no per-run data); the runs are :class:`UQRunBlock` rows,
    ``run_blocks`` of them (``None``: the method keeps no runs).
    """

    __tablename__ = "uq_jobs"
    __table_args__ = (UniqueConstraint("key_id", "idempotency_key", name="uq_uq_jobs_key_idempotency"),)

    seq: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    id: Mapped[str] = mapped_column(String(32), unique=True)
    key_id: Mapped[int] = mapped_column(ForeignKey("api_keys.id"), index=True)
    status: Mapped[str] = mapped_column(String(16), index=True)
    method: Mapped[str] = mapped_column(String(16))
    samples: Mapped[int] = mapped_column(BigInteger)
    seed: Mapped[int] = mapped_column(BigInteger)
    spec: Mapped[dict[str, Any]] = mapped_column(JSON)
    evaluations: Mapped[int] = mapped_column(BigInteger)
    done_evaluations: Mapped[int] = mapped_column(BigInteger, default=0)
    idempotency_key: Mapped[str | None] = mapped_column(String(255), nullable=True)
    request_hash: Mapped[str] = mapped_column(String(64))
    error: Mapped[str | None] = mapped_column(Text, nullable=True)
    result: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True)
    run_blocks: Mapped[int | None] = mapped_column(Integer, nullable=True)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    started_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    finished_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)


class UQRunBlock(Base):
    """A block of a job's model runs: zlib-compressed CSV lines (block 0 starts with the header).

    At most :data:`RUN_BLOCK_ROWS` runs each, so that no process holds all runs of a job at once:
    the worker writes them block by block, the API process stores and serves them one at a time.
    """

    __tablename__ = "uq_run_blocks"

    job_id: Mapped[str] = mapped_column(String(32), primary_key=True)  # its job's; deleted with it
    block: Mapped[int] = mapped_column(Integer, primary_key=True)
    data: Mapped[bytes] = mapped_column(LargeBinary)
