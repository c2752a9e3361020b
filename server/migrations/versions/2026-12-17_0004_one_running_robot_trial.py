"""At most one running robot trial across every worker, enforced by a partial unique index on jobs.

Revision ID: 0004
Revises: 0003
Create Date: 2026-12-17 03:10:00
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = '0004'
down_revision: str | None = '0003'
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

WHERE = "kind = 'robot_trial' AND status = 'running'"


def upgrade() -> None:
    op.create_index(
        'uq_jobs_one_running_robot',
        'jobs',
        ['kind'],
        unique=True,
        sqlite_where=sa.text(WHERE),
        postgresql_where=sa.text(WHERE),
    )


def downgrade() -> None:
    op.drop_index('uq_jobs_one_running_robot', table_name='jobs')
