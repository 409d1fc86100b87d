"""digital twin link: a twin run names the real run it was fitted to

Revision ID: 0007_twin_link
Revises: 0006_run_session_id
Create Date: 2026-12-17 12:45:00
"""
import sqlalchemy as sa
from alembic import op

revision = '0007_twin_link'
down_revision = '0006_run_session_id'
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table('runs', schema=None) as batch_op:
        batch_op.add_column(sa.Column('twin_of', sa.String(length=32), nullable=True))
        batch_op.create_index(batch_op.f('ix_runs_twin_of'), ['twin_of'], unique=False)


def downgrade() -> None:
    with op.batch_alter_table('runs', schema=None) as batch_op:
        batch_op.drop_index(batch_op.f('ix_runs_twin_of'))
        batch_op.drop_column('twin_of')
