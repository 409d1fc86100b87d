"""index uploads.path: the bucket sweep asks, per unnamed upload object, whether a row
names its key (store.catalog.uploads.upload_named)

Revision ID: 0010_upload_path_index
Revises: 0009_run_audit_outlives_run
Create Date: 2026-12-17 19:05:00
"""
from alembic import op

revision = '0010_upload_path_index'
down_revision = '0009_run_audit_outlives_run'
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table('uploads', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_uploads_path'), ['path'], unique=False)


def downgrade() -> None:
    with op.batch_alter_table('uploads', schema=None) as batch_op:
        batch_op.drop_index(batch_op.f('ix_uploads_path'))
