"""a session's run found by column: runs.session_id (indexed), filled from the metadata of
the session runs catalogued before

Revision ID: 0006_run_session_id
Revises: 0005_run_audit
Create Date: 2026-12-17 13:10:00
"""
import json

import sqlalchemy as sa
from alembic import op

revision = '0006_run_session_id'
down_revision = '0005_run_audit'
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table('runs', schema=None) as batch_op:
        batch_op.add_column(sa.Column('session_id', sa.String(length=64), nullable=True))
        batch_op.create_index(batch_op.f('ix_runs_session_id'), ['session_id'], unique=False)
    conn = op.get_bind()
    runs = sa.table('runs', sa.column('id', sa.String), sa.column('source', sa.String),
                    sa.column('metadata_json', sa.Text), sa.column('session_id', sa.String))
    for run_id, meta in conn.execute(sa.select(runs.c.id, runs.c.metadata_json).where(runs.c.source == 'session')):
        sid = json.loads(meta or '{}').get('session_id')
        if sid:
            conn.execute(runs.update().where(runs.c.id == run_id).values(session_id=sid))


def downgrade() -> None:
    with op.batch_alter_table('runs', schema=None) as batch_op:
        batch_op.drop_index(batch_op.f('ix_runs_session_id'))
        batch_op.drop_column('session_id')
