"""nightly reports

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-13 04:45:00
"""
import sqlalchemy as sa
from alembic import op

revision = '0002'
down_revision = '0001'
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table('reports',
    sa.Column('date', sa.String(length=10), nullable=False),
    sa.Column('created_at', sa.DateTime(timezone=True), nullable=False),
    sa.Column('spec_version', sa.String(length=32), nullable=False),
    sa.Column('spec_digest', sa.String(length=64), nullable=False),
    sa.Column('n_runs', sa.Integer(), nullable=False),
    sa.Column('n_validated', sa.Integer(), nullable=False),
    sa.Column('n_pass', sa.Integer(), nullable=False),
    sa.Column('n_fail', sa.Integer(), nullable=False),
    sa.Column('n_inconclusive', sa.Integer(), nullable=False),
    sa.Column('n_errors', sa.Integer(), nullable=False),
    sa.Column('n_regressions', sa.Integer(), nullable=False),
    sa.Column('regression', sa.Boolean(), nullable=False),
    sa.Column('formats', sa.String(length=64), nullable=False),
    sa.Column('failing_json', sa.Text(), nullable=False),
    sa.PrimaryKeyConstraint('date')
    )
    with op.batch_alter_table('reports', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_reports_created_at'), ['created_at'], unique=False)


def downgrade() -> None:
    with op.batch_alter_table('reports', schema=None) as batch_op:
        batch_op.drop_index(batch_op.f('ix_reports_created_at'))
    op.drop_table('reports')
