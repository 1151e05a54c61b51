"""Alembic's environment: the migrations run on the connection `open_database` hands over (never a URL)."""

from alembic import context

from studies.storage.models import Base

connection = context.config.attributes.get("connection")
if connection is None:
    raise RuntimeError("the study database's migrations run through studies.storage.migrate.upgrade(), on a connection")
context.configure(connection=connection, target_metadata=Base.metadata, render_as_batch=True)
with context.begin_transaction():
    context.run_migrations()
