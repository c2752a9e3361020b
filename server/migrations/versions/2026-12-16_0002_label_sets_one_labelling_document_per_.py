"""Label sets: one labelling document per image (with its suggestion, version, lease and reviewer) in place of the
per-object annotations table, the label set's source and generating job, and label-set generation as a job kind.

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-16 13:17:14.064988
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

import server.db.base

revision: str = '0002'
down_revision: str | None = '0001'
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

OLD_KINDS = ('sim_trial', 'robot_trial')
NEW_KINDS = ('sim_trial', 'robot_trial', 'label_set')


def _job_kinds(kinds: tuple[str, ...]) -> None:
    with op.batch_alter_table('jobs', schema=None) as batch_op:
        batch_op.drop_constraint(batch_op.f('ck_jobs_job_kind'), type_='check')
        batch_op.create_check_constraint(batch_op.f('ck_jobs_job_kind'), sa.column('kind').in_(kinds))


def upgrade() -> None:
    with op.batch_alter_table('annotations', schema=None) as batch_op:
        batch_op.drop_index(batch_op.f('ix_annotations_image_id'))
    op.drop_table('annotations')
    with op.batch_alter_table('images', schema=None) as batch_op:
        batch_op.add_column(sa.Column('status', sa.Enum('unlabelled', 'labelled', 'reviewed', name='image_status', native_enum=False, create_constraint=True, length=16), nullable=False, server_default='unlabelled'))
        batch_op.add_column(sa.Column('annotation', sa.JSON(), nullable=True))
        batch_op.add_column(sa.Column('suggestion', sa.JSON(), nullable=True))
        batch_op.add_column(sa.Column('suggestion_source', sa.Enum('sim', 'model', name='suggestion_source', native_enum=False, create_constraint=True, length=16), nullable=True))
        batch_op.add_column(sa.Column('version', sa.Integer(), nullable=False, server_default='1'))
        batch_op.add_column(sa.Column('labelled_by', sa.Integer(), nullable=True))
        batch_op.add_column(sa.Column('reviewed_by', sa.Integer(), nullable=True))
        batch_op.add_column(sa.Column('leased_by', sa.Integer(), nullable=True))
        batch_op.add_column(sa.Column('lease_until', server.db.base.UTCDateTime(timezone=True), nullable=True))
        batch_op.add_column(sa.Column('updated_at', server.db.base.UTCDateTime(timezone=True), nullable=False, server_default=sa.func.current_timestamp()))
        batch_op.create_index('ix_images_set_status', ['label_set_id', 'status'], unique=False)
        batch_op.create_foreign_key(batch_op.f('fk_images_labelled_by_users'), 'users', ['labelled_by'], ['id'], ondelete='SET NULL')
        batch_op.create_foreign_key(batch_op.f('fk_images_reviewed_by_users'), 'users', ['reviewed_by'], ['id'], ondelete='SET NULL')
        batch_op.create_foreign_key(batch_op.f('fk_images_leased_by_users'), 'users', ['leased_by'], ['id'], ondelete='SET NULL')
    with op.batch_alter_table('label_sets', schema=None) as batch_op:
        batch_op.add_column(sa.Column('source', sa.JSON(), nullable=False, server_default='{}'))
        batch_op.add_column(sa.Column('job_id', sa.Integer(), nullable=True))
        batch_op.create_foreign_key(batch_op.f('fk_label_sets_job_id_jobs'), 'jobs', ['job_id'], ['id'], ondelete='SET NULL')
    # the defaults only filled existing rows; the application sets every value
    for table, cols in (('images', ('status', 'version', 'updated_at')), ('label_sets', ('source',))):
        with op.batch_alter_table(table, schema=None) as batch_op:
            for col in cols:
                batch_op.alter_column(col, server_default=None)
    _job_kinds(NEW_KINDS)


def downgrade() -> None:
    op.execute("DELETE FROM jobs WHERE kind = 'label_set'")
    _job_kinds(OLD_KINDS)
    with op.batch_alter_table('label_sets', schema=None) as batch_op:
        batch_op.drop_constraint(batch_op.f('fk_label_sets_job_id_jobs'), type_='foreignkey')
        batch_op.drop_column('job_id')
        batch_op.drop_column('source')
    with op.batch_alter_table('images', schema=None) as batch_op:
        batch_op.drop_constraint(batch_op.f('fk_images_leased_by_users'), type_='foreignkey')
        batch_op.drop_constraint(batch_op.f('fk_images_reviewed_by_users'), type_='foreignkey')
        batch_op.drop_constraint(batch_op.f('fk_images_labelled_by_users'), type_='foreignkey')
        batch_op.drop_index('ix_images_set_status')
        batch_op.drop_constraint(batch_op.f('ck_images_image_status'), type_='check')
        batch_op.drop_constraint(batch_op.f('ck_images_suggestion_source'), type_='check')
        for col in ('updated_at', 'lease_until', 'leased_by', 'reviewed_by', 'labelled_by', 'version',
                    'suggestion_source', 'suggestion', 'annotation', 'status'):
            batch_op.drop_column(col)
    op.create_table('annotations',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('image_id', sa.Integer(), nullable=False),
    sa.Column('kind', sa.Enum('endpoint', 'knot', 'pull_pair', name='annotation_kind', native_enum=False, create_constraint=True, length=16), nullable=False),
    sa.Column('cls', sa.String(length=32), nullable=True),
    sa.Column('data', sa.JSON(), nullable=False),
    sa.Column('author_id', sa.Integer(), nullable=True),
    sa.Column('model_version', sa.String(length=64), nullable=True),
    sa.Column('score', sa.Float(), nullable=True),
    sa.Column('version', sa.Integer(), nullable=False),
    sa.Column('created_at', server.db.base.UTCDateTime(timezone=True), nullable=False),
    sa.Column('updated_at', server.db.base.UTCDateTime(timezone=True), nullable=False),
    sa.ForeignKeyConstraint(['author_id'], ['users.id'], name=op.f('fk_annotations_author_id_users'), ondelete='SET NULL'),
    sa.ForeignKeyConstraint(['image_id'], ['images.id'], name=op.f('fk_annotations_image_id_images'), ondelete='CASCADE'),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_annotations'))
    )
    with op.batch_alter_table('annotations', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_annotations_image_id'), ['image_id'], unique=False)
