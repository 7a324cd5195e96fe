"""Transient Monte-Carlo studies (spec section 15): ``studies.transient``.

The options of a study whose samples also run the nonlinear transient
(``{"max_duration_s", "audible_velocity_m_per_s", "perturbation_m"}``), null for a modal study.
Its points' results keep their JSON column: they gain a ``transient`` key, no column.

Revision ID: 0003
Revises: 0002
Create Date: 2026-12-18
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0003"
down_revision = "0002"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("studies") as batch:
        batch.add_column(sa.Column("transient", sa.JSON(), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("studies") as batch:
        batch.drop_column("transient")
