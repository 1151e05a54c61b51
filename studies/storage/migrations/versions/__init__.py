"""One Alembic revision a file, oldest first: `<rev>_<what>.py`; `SCHEMA_VERSION` of each is in schema_info."""
