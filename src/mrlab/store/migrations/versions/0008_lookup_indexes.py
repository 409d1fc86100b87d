"""indexes for the repository lookups: a rig's and kind's newest run (the baseline
lookup) and the jobs of an upload (the clean-up of a failed ingest's upload)

Revision ID: 0008_lookup_indexes
Revises: 0007_twin_link
Create Date: 2026-12-17 16:00:00
"""
from alembic import op

revision = '0008_lookup_indexes'
down_revision = '0007_twin_link'
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table('runs', schema=None) as batch_op:
        batch_op.create_index('ix_runs_rig_kind_start', ['rig', 'kind', 'start_ns'], unique=False)
    with op.batch_alter_table('jobs', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_jobs_upload_id'), ['upload_id'], unique=False)


def downgrade() -> None:
    with op.batch_alter_table('jobs', schema=None) as batch_op:
        batch_op.drop_index(batch_op.f('ix_jobs_upload_id'))
    with op.batch_alter_table('runs', schema=None) as batch_op:
        batch_op.drop_index('ix_runs_rig_kind_start')
