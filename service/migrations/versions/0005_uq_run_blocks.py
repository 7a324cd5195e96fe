"""The runs of an uncertainty job in bounded blocks: the ``uq_run_blocks`` table.

A job's per-run CSV was one text value (``uq_jobs.samples_csv``, up to a gigabyte at ten million
runs) that the API process loaded whole. Its runs are now zlib-compressed blocks of at most
20 000 CSV lines; ``uq_jobs.run_blocks`` counts them. The CSV of an existing job is split into
blocks here (one job at a time) and the old column dropped. The blocks have no foreign key to
their job (its rows are deleted with it by the service): SQLite drops a column by copying the
table, and the drop of the old table would cascade to a foreign key's blocks.

Revision ID: 0005
Revises: 0004
Create Date: 2026-12-18
"""

from __future__ import annotations

import zlib

import sqlalchemy as sa
from alembic import op

revision = "0005"
down_revision = "0004"
branch_labels = None
depends_on = None

_ROWS = 20_000


def _blocks(text: str) -> list[bytes]:
    lines = text.splitlines(keepends=True)
    if not lines:
        return []
    header, rows = lines[0], lines[1:]
    out = []
    for i in range(0, max(len(rows), 1), _ROWS):
        part = "".join(rows[i : i + _ROWS])
        out.append(zlib.compress(((header if i == 0 else "") + part).encode("utf-8"), 6))
    return out


def upgrade() -> None:
    op.create_table(
        "uq_run_blocks",
        sa.Column("job_id", sa.String(32), primary_key=True),  # no foreign key (see above)
        sa.Column("block", sa.Integer(), primary_key=True),
        sa.Column("data", sa.LargeBinary(), nullable=False),
    )
    op.add_column("uq_jobs", sa.Column("run_blocks", sa.Integer(), nullable=True))
    bind = op.get_bind()
    jobs = sa.table("uq_jobs", sa.column("id", sa.String), sa.column("samples_csv", sa.Text), sa.column("run_blocks"))
    blocks = sa.table("uq_run_blocks", sa.column("job_id"), sa.column("block"), sa.column("data"))
    ids = list(bind.execute(sa.select(jobs.c.id).where(jobs.c.samples_csv.is_not(None))).scalars())
    for job_id in ids:
        text = bind.execute(sa.select(jobs.c.samples_csv).where(jobs.c.id == job_id)).scalar_one()
        parts = _blocks(text)
        for i, data in enumerate(parts):
            bind.execute(sa.insert(blocks).values(job_id=job_id, block=i, data=data))
        bind.execute(sa.update(jobs).where(jobs.c.id == job_id).values(run_blocks=len(parts)))
    with op.batch_alter_table("uq_jobs") as batch:
        batch.drop_column("samples_csv")


def downgrade() -> None:
    op.add_column("uq_jobs", sa.Column("samples_csv", sa.Text(), nullable=True))
    bind = op.get_bind()
    jobs = sa.table("uq_jobs", sa.column("id", sa.String), sa.column("samples_csv", sa.Text), sa.column("run_blocks"))
    blocks = sa.table("uq_run_blocks", sa.column("job_id"), sa.column("block"), sa.column("data"))
    ids = list(bind.execute(sa.select(jobs.c.id).where(jobs.c.run_blocks.is_not(None))).scalars())
    for job_id in ids:
        rows = bind.execute(sa.select(blocks.c.data).where(blocks.c.job_id == job_id).order_by(blocks.c.block))
        text = "".join(zlib.decompress(data).decode("utf-8") for (data,) in rows)
        bind.execute(sa.update(jobs).where(jobs.c.id == job_id).values(samples_csv=text))
    with op.batch_alter_table("uq_jobs") as batch:
        batch.drop_column("run_blocks")
    op.drop_table("uq_run_blocks")
