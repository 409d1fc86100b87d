"""run audit rows outlive their run: no foreign key from run_audit to runs, so deleting a
run (DELETE /api/v1/runs/{id}) keeps its metadata trail and the deletion row itself

Revision ID: 0009_run_audit_outlives_run
Revises: 0008_lookup_indexes
Create Date: 2026-12-17 15:10:00
"""
import sqlalchemy as sa
from alembic import op

revision = '0009_run_audit_outlives_run'
down_revision = '0008_lookup_indexes'
branch_labels = None
depends_on = None


def _run_audit(with_fk: bool) -> sa.Table:
    """run_audit as 0005 made it, with or without its foreign key (SQLite rebuilds the table)."""
    run_id = (sa.Column('run_id', sa.String(length=32), sa.ForeignKey('runs.id', ondelete='CASCADE'), nullable=False)
              if with_fk else sa.Column('run_id', sa.String(length=32), nullable=False))
    return sa.Table('run_audit', sa.MetaData(),
                    sa.Column('id', sa.Integer(), primary_key=True, autoincrement=True, nullable=False),
                    run_id,
                    sa.Column('at', sa.DateTime(timezone=True), nullable=False),
                    sa.Column('who', sa.String(length=128), nullable=False),
                    sa.Column('token_id', sa.String(length=16), nullable=True),
                    sa.Column('field', sa.String(length=64), nullable=False),
                    sa.Column('old_value', sa.Text(), nullable=True),
                    sa.Column('new_value', sa.Text(), nullable=True),
                    sa.Index('ix_run_audit_run_id', 'run_id'))


def upgrade() -> None:
    if op.get_bind().dialect.name == 'sqlite':  # no ALTER ... DROP CONSTRAINT: copy into a table without it
        with op.batch_alter_table('run_audit', recreate='always', copy_from=_run_audit(with_fk=False)):
            pass
        return
    for fk in sa.inspect(op.get_bind()).get_foreign_keys('run_audit'):
        if fk['referred_table'] == 'runs' and fk['name']:  # PostgreSQL names every constraint
            op.drop_constraint(fk['name'], 'run_audit', type_='foreignkey')


def downgrade() -> None:
    # rows of deleted runs have no run to point at any more: they go with the constraint
    op.execute("DELETE FROM run_audit WHERE run_id NOT IN (SELECT id FROM runs)")
    if op.get_bind().dialect.name == 'sqlite':
        with op.batch_alter_table('run_audit', recreate='always', copy_from=_run_audit(with_fk=True)):
            pass
        return
    op.create_foreign_key('run_audit_run_id_fkey', 'run_audit', 'runs', ['run_id'], ['id'], ondelete='CASCADE')
