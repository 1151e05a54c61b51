"""The study database's schema history as Alembic migrations, run by `open_database` (`upgrade`)."""
