"""validations count not_applicable verdicts and say why the overall status is what it is

Revision ID: 0003
Revises: 0002
Create Date: 2026-12-17 08:40:00
"""
import sqlalchemy as sa
from alembic import op

revision = '0003'
down_revision = '0002'
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table('validations') as batch:
        batch.add_column(sa.Column('n_not_applicable', sa.Integer(), nullable=False, server_default='0'))
        batch.add_column(sa.Column('status_reason', sa.Text(), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table('validations') as batch:
        batch.drop_column('status_reason')
        batch.drop_column('n_not_applicable')
