"""The study database: `database.open_database(url)`, its ORM models and its enrollment methods."""
