"""Usernames are unique without regard to case ("Admin" next to "admin" is refused).

Revision ID: 0006
Revises: 0005
Create Date: 2026-12-17 06:30:00
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = '0006'
down_revision: str | None = '0005'
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    clashes = op.get_bind().execute(
        sa.text("SELECT lower(username) FROM users GROUP BY lower(username) HAVING count(*) > 1")
    ).scalars().all()
    if clashes:
        raise RuntimeError(
            "usernames that differ only in case must be renamed in the users table before this upgrade: "
            + ", ".join(sorted(clashes))
        )
    op.create_index('uq_users_username_lower', 'users', [sa.text('lower(username)')], unique=True)


def downgrade() -> None:
    op.drop_index('uq_users_username_lower', table_name='users')
