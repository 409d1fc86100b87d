"""run metadata audit trail; validations keyed by the metadata they saw

Revision ID: 0005_run_audit
Revises: 0004_durability
Create Date: 2026-12-17 08:35:00
"""
import sqlalchemy as sa
from alembic import op

revision = '0005_run_audit'
down_revision = '0004_durability'
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table('run_audit',
    sa.Column('id', sa.Integer(), autoincrement=True, nullable=False),
    sa.Column('run_id', sa.String(length=32), nullable=False),
    sa.Column('at', sa.DateTime(timezone=True), nullable=False),
    sa.Column('who', sa.String(length=128), nullable=False),
    sa.Column('token_id', sa.String(length=16), nullable=True),
    sa.Column('field', sa.String(length=64), nullable=False),
    sa.Column('old_value', sa.Text(), nullable=True),
    sa.Column('new_value', sa.Text(), nullable=True),
    sa.ForeignKeyConstraint(['run_id'], ['runs.id'], ondelete='CASCADE'),
    sa.PrimaryKeyConstraint('id')
    )
    with op.batch_alter_table('run_audit', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_run_audit_run_id'), ['run_id'], unique=False)
    # validations made before this revision have no digest: each is re-run once when asked
    with op.batch_alter_table('validations', schema=None) as batch_op:
        batch_op.add_column(sa.Column('meta_digest', sa.String(length=64), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table('validations', schema=None) as batch_op:
        batch_op.drop_column('meta_digest')
    with op.batch_alter_table('run_audit', schema=None) as batch_op:
        batch_op.drop_index(batch_op.f('ix_run_audit_run_id'))
    op.drop_table('run_audit')
